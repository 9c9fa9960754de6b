"""The audit of training labels (`autolabel.audit`, `autolabel audit`) on real trials."""
from __future__ import annotations

import dataclasses
import json

import pytest

from autolabel import read_trial, write_trial
from autolabel.audit import audit, corrected
from tests.test_cli import autolabel

WALKING = ["2014001/2014001_C4_05.c3d", "2014001/2014001_C5_01.c3d",
           "2014004/2014004_C4_02.c3d", "2014004/2014004_C5_01.c3d"]


@pytest.fixture(scope="module")
def walking(data):
    """Two trials each of two walking subjects, with their subjects."""
    folder = data / "schreiber2019-walking"
    return [dataclasses.replace(read_trial(folder / name), subject=name.split("/")[0]) for name in WALKING]


def swapped(trial, a: str, b: str, start: int, stop: int, name: str):
    """A copy of `trial` with labels a and b swapped over frames start to stop."""
    i, j = trial.labels.index(a), trial.labels.index(b)
    points = trial.points.copy()
    points[start:stop, [i, j]] = trial.points[start:stop, [j, i]]
    return dataclasses.replace(trial, points=points, name=name)


@pytest.mark.parametrize("a, b, start, stop", [("R_FAL", "R_TAM", 40, 110),  # ankle neighbours
                                                ("L_FAL", "R_FAL", 30, 120)])  # left and right
def test_a_swap_over_part_of_a_trial_is_found_with_its_pair_and_range(walking, a, b, start, stop):
    copy = swapped(walking[0], a, b, start, stop, "swapped.c3d")
    findings = audit([copy, *walking[1:]])
    assert [(f["trial"], sorted(f["labels"]), f["start"], f["stop"]) for f in findings] == [
        ("swapped.c3d", sorted([a, b]), start, stop)]
    assert "exchanged" in findings[0]["evidence"] and "mm" in findings[0]["evidence"]


def test_unchanged_trials_give_no_finding(walking):
    assert audit(walking) == []


def test_the_known_whole_trial_swap_of_the_walking_data_is_found(data, walking):
    """Subject 2014007's trial C4_04 has SXS and SJN swapped throughout; its C5_04 is right."""
    folder = data / "schreiber2019-walking" / "2014007"
    own = [dataclasses.replace(read_trial(folder / f"2014007_{t}.c3d"), subject="2014007") for t in ("C4_04", "C5_04")]
    findings = audit(own + walking)
    assert [(f["trial"], sorted(f["labels"]), f["start"], f["stop"]) for f in findings] == [
        ("2014007_C4_04.c3d", ["SJN", "SXS"], 0, own[0].n_frames)]


def test_a_plate_labelled_as_its_mirror_image_is_found(data):
    """The left thigh plate of opencap subjectA is labelled as its mirror image in walking1 and
    walking3 (L_thigh1/L_thigh3 and L_thigh2/L_thigh4: the distances hardly change, the handedness
    does); a copy of walking2 mirrored the same way is found too, and the mended trials agree."""
    folder = data / "opencap-lab-activities" / "subjectA"
    trials = [dataclasses.replace(read_trial(path), subject="subjectA") for path in sorted(folder.glob("walking*.trc"))]
    plain = next(t for t in trials if t.name.endswith("walking2.trc"))
    copy = swapped(swapped(plain, "L_thigh1", "L_thigh3", 0, plain.n_frames, "mirrored.trc"),
                   "L_thigh2", "L_thigh4", 0, plain.n_frames, "mirrored.trc")
    findings = audit([copy, *trials])
    mirrored = {(f["trial"].split("/")[-1], tuple(f["labels"]), f["start"], f["stop"]) for f in findings
                if "handedness" in f["evidence"]}
    expected = {(name, pair, 0, n) for name, n in [("mirrored.trc", plain.n_frames)]
                + [(t.name.split("/")[-1], t.n_frames) for t in trials if t.name.endswith(("walking1.trc", "walking3.trc"))]
                for pair in [("L_thigh1", "L_thigh3"), ("L_thigh2", "L_thigh4")]}
    assert mirrored == expected
    assert audit([corrected(t, findings) for t in [copy, *trials]]) == []  # r_thigh3/r_thigh5 swapped in walkingTO1, 2, 4


def test_two_markers_swapped_over_part_of_a_trial_that_their_distances_cannot_tell_are_found_by_handedness(data):
    """A copy of opencap subjectA's walking2 with its wrist's radial and ulnar styloids swapped
    over frames 30-90: their distances to the elbow and forearm markers differ by 1-2 mm (the
    distance audit does not judge them), but the forearm's tetrahedron turns into its mirror
    image there, which no movement does. (DJAsym2 and STSweakLegs1 of the same subject carry
    such swaps as labelled.)"""
    folder = data / "opencap-lab-activities" / "subjectA"
    trials = [dataclasses.replace(read_trial(path), subject="subjectA") for path in sorted(folder.glob("walking*.trc"))]
    plain = next(t for t in trials if t.name.endswith("walking2.trc"))
    copy = swapped(plain, "R_wrist_radius", "R_wrist_ulna", 30, 90, "swapped.trc")
    found = [(f["trial"], sorted(f["labels"]), f["start"], f["stop"]) for f in audit([copy, *trials])
             if f["trial"] == "swapped.trc"]
    assert found == [("swapped.trc", ["R_wrist_radius", "R_wrist_ulna"], 30, 90)]


def test_the_command_prints_the_findings_per_trial_and_exits_0(data, walking, tmp_path):
    folder = data / "schreiber2019-walking"
    copy = tmp_path / "2014001" / "swapped.c3d"
    copy.parent.mkdir()
    write_trial(copy, swapped(walking[0], "L_FM1", "L_FM2", 20, 90, "swapped.c3d"))
    paths = [copy, *(folder / name for name in WALKING[1:])]
    table = autolabel("audit", *paths)
    assert table.returncode == 0, table.stderr
    rows = table.stdout.splitlines()
    assert rows[0].split()[:4] == ["trial", "labels", "frames", "evidence"]
    assert rows[1].startswith(str(copy)) and rows[1].split()[1:5] == ["L_FM1", "/", "L_FM2", "20-90"]
    assert all(row.split()[1:] == ["none"] for row in rows[2:5])
    assert rows[5].startswith("1 suspected swaps in 1 of 4 trials")
    as_json = autolabel("audit", "--json", *paths)
    assert as_json.returncode == 0, as_json.stderr
    assert [(f["trial"], f["labels"], f["start"], f["stop"]) for f in json.loads(as_json.stdout)] == [
        (str(copy), ["L_FM1", "L_FM2"], 20, 90)]
    broken = tmp_path / "broken.c3d"
    broken.write_bytes(b"not a c3d file")
    refused = autolabel("audit", *paths, broken)
    assert refused.returncode == 2 and refused.stderr.startswith(f"autolabel: error: {broken}: ")  # the file as given
    alone = autolabel("audit", copy)
    assert alone.returncode == 2 and "two trials or more" in alone.stderr
