"""Beyond gait: the heading of a standing subject, static trials as the subject's calibration,
training trials that lack a marker, and the movement kinds of trials."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autolabel import Labeller, TrialError, read_trial
from autolabel.evaluation import leave_one_subject_out
from autolabel.kinds import movement_kind
from autolabel.model import _mean_shape_angle
from autolabel.normalise import centroids, rotation
from autolabel.simulate import score, simulate

RUNNING = "hamner2013-running"


@pytest.fixture(scope="module")
def running(data):
    return lambda subject, name: read_trial(data / RUNNING / subject / name)


@pytest.fixture(scope="module")
def model(running):
    """Trained on two running subjects' runs, and the static trial of a third (which lacks C7)."""
    trials = [running(s, f"Run_{r}.trc") for s in ("subject01", "subject03") for r in (3, 4)]
    markers = [m for m in trials[0].labels if all(m in t.labels for t in trials) and m != "RTH2"]
    return Labeller(markers=markers, epochs=40, seed=1).fit(trials + [running("subject08", "static.trc")])


def test_a_training_trial_may_lack_a_marker_but_every_marker_needs_one(running):
    static = running("subject08", "static.trc")
    assert "C7" not in static.labels
    with pytest.raises(TrialError, match="no training trial labels C7"):
        Labeller(markers=["LASI", "RASI", "C7"], epochs=1).fit([static])


def test_the_heading_of_a_standing_subject_faces_forward(model, running):
    """A standing pose looks much the same from behind; the rigid distances tell the front."""
    static = running("subject02", "static.trc")
    capture = simulate(static, model.markers_, seed=0, profiles=()).capture
    _, report = model.label(capture)
    points = static.marker_points(model.markers_)
    shape = np.nanmean(points - centroids(points)[:, None], axis=0) @ rotation(1, 0.0)
    truth = np.degrees(-_mean_shape_angle(shape, model.reference_shape_)) % 360
    turned = (report["heading_degrees"] - truth + 180) % 360 - 180
    assert abs(turned) < 20, (report["heading_degrees"], truth)


def test_a_static_trial_calibrates_the_subject_and_the_report_says_so(model, running):
    """A static trial labelled right (here as the lab labelled it) calibrates the subject; one
    whose labels break the training distances (here its labels given one marker along) is not
    used, and the report says why."""
    static = running("subject02", "static.trc")
    _, static_report = model.label(simulate(static, model.markers_, seed=1, profiles=()).capture)
    assert static_report["calibration"] == {"source": "own frames", "file": None, "checks": None, "note": ""}
    mislabelled = dataclasses.replace(static, labels=static.labels[1:] + static.labels[:1])
    run = running("subject02", "Run_4.trc")
    simulated = simulate(run, model.markers_, seed=2, profiles=("occlusions", "short-ghosts"))
    scores, reports = {}, {}
    for name, given in (("own", None), ("static", static), ("mislabelled", mislabelled)):
        labelled, reports[name] = model.label(simulated.capture, static=given)
        scores[name] = score(labelled, simulated.truth, model.markers_, reports[name])
    assert reports["static"]["calibration"]["source"] == "static trial"
    assert reports["static"]["calibration"]["file"] == "static.trc" and reports["static"]["calibration"]["checks"] > 10
    assert reports["mislabelled"]["calibration"]["source"] == "own frames"
    assert "not used" in reports["mislabelled"]["calibration"]["note"]
    assert scores["mislabelled"] == scores["own"]
    assert set(reports["own"]["found"]) == {"vertical", "heading", "sections", "seeds"}
    assert scores["static"]["correct"] >= scores["own"]["correct"] - 0.002, scores
    assert scores["static"]["wrong"] <= scores["own"]["wrong"] + 0.002, scores


def test_movement_kinds_come_from_the_file_names(data):
    names = {path.name: movement_kind(path.name) for path in (data / "opencap-lab-activities").glob("*/*.trc")}
    assert {names[n] for n in ("DJ1.trc", "DJAsym2.trc")} == {"drop jump"}
    assert {names[n] for n in ("STS1.trc", "STSweakLegs1.trc")} == {"sit-to-stand"}
    assert names["squatsAsym1.trc"] == "squat" and names["static1.trc"] == "static"
    assert {names[n] for n in ("walking1.trc", "walkingTS2.trc", "walkingTO4.trc")} == {"walking"}
    assert movement_kind("subject01/Run_3.trc") == "running"
    assert movement_kind("2014001_ST.c3d") == "static" and movement_kind("2014001_C4_01.c3d") == "unknown"


def test_leave_one_subject_out_trains_and_labels_the_kinds_asked_for(running):
    groups = {s: [running(s, "Run_3.trc"), running(s, "static.trc")] for s in ("subject01", "subject03")}
    markers = [m for m in groups["subject01"][0].labels[:40] if all(m in t.labels for g in groups.values() for t in g)]
    scores = leave_one_subject_out(groups, {"markers": markers, "epochs": 2}, {
        "runs": {"kinds": {"running"}}, "runs, static first": {"kinds": {"running"}, "with_static": True},
        "statics": {"kinds": {"static"}}}, train_kinds={"running"})
    for row in scores["runs"].rows:  # trained on the other subject's run alone
        other = next(s for s in groups if s != row["subject"])
        assert row["trained_on"] == [other] and row["training_frames"] == groups[other][0].n_frames
    assert set(scores["runs"].kinds) == {"running"} and set(scores["statics"].kinds) == {"static"}
    assert scores["runs, static first"].total["samples"] == scores["runs"].total["samples"]


def test_a_walking_model_labels_a_drop_jump_of_a_new_subject(data):
    """A drop jump's raised arms and deep landing stretch the capture's extent a tenth beyond
    walking's: in a sensor box of the capture's own extent, a model of one subject's walking
    labelled both legs of another subject's drop jump one marker along."""
    folder = data / "opencap-lab-activities"
    walks = [read_trial(p) for p in sorted((folder / "subjectA").glob("walking*.trc"))]
    jump = read_trial(folder / "subjectB" / "DJ1.trc")
    computed = ("R_HJC", "L_HJC", "R_HJC_reg", "L_HJC_reg")  # hip joint centres, not markers
    markers = [m for m in walks[0].labels if m not in computed and all(m in t.labels for t in walks + [jump])]
    model = Labeller(markers=markers, seed=1).fit(walks)
    simulated = simulate(jump, markers, seed=0, profiles=())
    labelled, report = model.label(simulated.capture)
    result = score(labelled, simulated.truth, markers, report)
    assert result["correct"] >= 0.95 and result["wrong"] <= 0.02, result
