"""Simulated captures do what their profiles say; scoring and leave-one-subject-out are honest."""
from __future__ import annotations

import numpy as np
import pytest

from autolabel import Trial, read_trial
from autolabel.evaluation import by_subject, leave_one_subject_out, read_dataset, training_subjects
from autolabel.normalise import centroids
from autolabel.simulate import (CLUSTER_REACH, MERGE_DISTANCE, PROFILES, clusters, occlude, profile_names, score,
                                simulate)


@pytest.fixture(scope="module")
def run(data) -> Trial:
    return read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc")


def markers_of(trial: Trial) -> list[str]:
    return trial.labels[:40]


def spurious(capture: Trial, truth: np.ndarray, frame: int) -> np.ndarray:
    """The points of one frame of the capture that are none of the truth's markers."""
    points = capture.points[frame]
    points = points[~np.isnan(points[:, 0])]
    known = truth[frame][~np.isnan(truth[frame, :, 0])]
    if not len(known):
        return points
    distance = np.linalg.norm(points[:, None] - known[None], axis=-1)
    return points[distance.min(axis=1) > 1e-9]


def test_harsh_is_every_profile_and_unknown_names_are_refused():
    assert profile_names("harsh") == PROFILES
    assert profile_names("reflections, short-ghosts") == ("short-ghosts", "reflections")
    with pytest.raises(ValueError, match="unknown capture profile 'ghost'"):
        profile_names("ghost")


def test_reflections_are_stationary_1_to_5_m_from_the_subject_and_flicker_all_trial(run):
    markers = markers_of(run)
    simulated = simulate(run, markers, profiles="reflections", seed=4)
    truth, capture = simulated.truth, simulated.capture
    assert np.allclose(truth, run.marker_points(markers))  # reflections touch no marker
    centre = centroids(truth)
    seen: dict[tuple, list[int]] = {}
    for frame in range(run.n_frames):
        for point in spurious(capture, truth, frame):
            assert np.nanmin(np.linalg.norm(truth[frame] - point, axis=-1)) >= 1000.0
            assert np.linalg.norm(point - centre[frame]) <= 5000.0
            seen.setdefault(tuple(point), []).append(frame)
    assert len(seen) == 3  # three positions, each exactly the same in every frame it is seen
    for frames in seen.values():
        assert frames[0] < 0.1 * run.n_frames and frames[-1] > 0.9 * run.n_frames
        assert 0.2 * run.n_frames < len(frames) < 0.8 * run.n_frames


def test_markers_closer_than_10_mm_merge_into_one_point_midway():
    frames = np.arange(100)
    a = np.zeros((100, 3))
    b = np.stack([frames * 2.0 - 100.0, np.full(100, 3.0), np.zeros(100)], axis=1)  # passes a at frame 50
    c = np.tile([500.0, 0.0, 900.0], (100, 1))
    trial = Trial(["A", "B", "C"], np.stack([a, b, c], axis=1), 100.0, vertical=2, name="pass")
    simulated = simulate(trial, ["A", "B", "C"], profiles="merges")
    close = np.linalg.norm(a - b, axis=1) < MERGE_DISTANCE
    assert close.sum() == 9  # |2f - 100| < sqrt(10^2 - 3^2): frames 46-54
    truth = simulated.truth
    assert np.isnan(truth[close, :2]).all() and not np.isnan(truth[~close]).any()
    assert not np.isnan(truth[:, 2]).any()
    for frame in range(100):
        extra = spurious(simulated.capture, truth, frame)
        if close[frame]:
            assert len(extra) == 1 and np.allclose(extra[0], (a[frame] + b[frame]) / 2)
        else:
            assert len(extra) == 0


def test_clusters_are_close_rigid_groups_and_a_cluster_occlusion_hides_all_of_it(run):
    points = run.marker_points(markers_of(run))
    groups = clusters(points)
    names = [{markers_of(run)[i] for i in g} for g in groups]
    assert {"RUA1", "RUA2", "RUA3"} <= next(n for n in names if "RUA1" in n)
    assert {"LTB1", "LTB2", "LTB3"} in names
    for group in groups:
        for i in group:
            distances = [np.linalg.norm(points[:, i] - points[:, j], axis=-1) for j in group if j != i]
            assert min(np.median(d) for d in distances) < CLUSTER_REACH
    hidden = points.copy()
    occlude(hidden, groups, 2.0, 100, np.random.default_rng(1), run.rate, log_uniform=True)
    gone = np.isnan(hidden[..., 0])
    assert gone.any()
    for group in groups:
        assert (gone[:, group].all(axis=1) == gone[:, group].any(axis=1)).all()


def test_occlusions_last_up_to_1_s(run):
    simulated = simulate(run, markers_of(run), profiles="occlusions", seed=2)
    gone = np.isnan(simulated.truth[..., 0])
    assert 0.01 < gone.mean() < 0.3
    for column in gone.T:
        edges = np.flatnonzero(np.diff(np.concatenate([[0], column.astype(int), [0]])))
        lengths = edges[1::2] - edges[::2]
        assert lengths.max(initial=0) <= 2 * run.rate  # two overlapping occlusions at most


def test_short_ghosts_live_1_to_5_frames_and_long_ones_up_to_half_a_second_near_the_body(run):
    markers = markers_of(run)
    for profile, (shortest, longest), reach in (("short-ghosts", (1, 5), 300.0), ("long-ghosts", (10, 50), 400.0)):
        simulated = simulate(run, markers, profiles=profile, seed=3)
        assert np.allclose(simulated.truth, run.marker_points(markers))
        counts = [len(spurious(simulated.capture, simulated.truth, f)) for f in range(run.n_frames)]
        assert sum(counts) > 0
        for frame in range(run.n_frames):
            for point in spurious(simulated.capture, simulated.truth, frame):
                assert np.nanmin(np.linalg.norm(simulated.truth[frame] - point, axis=-1)) < reach
    # Lifetimes, from the uncombined ghost columns of the two generators.
    from autolabel.simulate import _ghosts, drifting_ghosts

    points = run.marker_points(markers)
    for ghosts, (shortest, longest) in ((_ghosts(points, 0.3, np.random.default_rng(0)), (1, 5)),
                                        (drifting_ghosts(points, 0.01, run.rate, np.random.default_rng(0)), (10, 50))):
        for column in np.isnan(ghosts[..., 0]).T:
            edges = np.flatnonzero(np.diff(np.concatenate([[1], column.astype(int), [1]])))
            lengths = (edges[1::2] - edges[::2])[edges[1::2] < len(column)]  # not cut by the trial's end
            assert len(lengths) and lengths.min() >= shortest
            # Back-to-back ghosts may share a column: every run is a sum of lifetimes.
            assert (lengths <= longest).mean() > 0.5


def test_noise_is_1_to_2_mm_and_a_heading_turns_the_subject_rigidly(run):
    markers = markers_of(run)
    original = run.marker_points(markers)
    noisy = simulate(run, markers, profiles="noise", seed=5).truth
    assert 1.0 <= np.std(noisy - original) <= 2.0
    turned = simulate(run, markers, profiles="heading", seed=5).truth
    assert np.abs(turned - original).max() > 100
    assert np.allclose(turned[..., 1], original[..., 1])  # Y is up in the running trials
    assert np.allclose(np.linalg.norm(turned[:, 0] - turned[:, 1], axis=-1),
                       np.linalg.norm(original[:, 0] - original[:, 1], axis=-1))


def test_profiles_draw_from_their_own_streams(run):
    markers = markers_of(run)
    base = simulate(run, markers, profiles="occlusions,short-ghosts", seed=7)
    more = simulate(run, markers, profiles="occlusions,short-ghosts,reflections", seed=7)
    assert np.array_equal(base.truth, more.truth, equal_nan=True)


def test_as_recorded_keeps_every_point_of_the_trial(run):
    markers = markers_of(run)
    simulated = simulate(run, markers, as_recorded=True, seed=1)
    assert simulated.capture.points.shape == run.points.shape
    assert np.allclose(simulated.extras, run.marker_points(run.labels[40:]))
    for frame in (0, 100):
        assert len(spurious(simulated.capture, simulated.truth, frame)) == 2
    again = simulate(run, markers, seed=1)
    assert again.capture.points.shape[1] == 40 and again.extras.shape == (run.n_frames, 0, 3)


@pytest.mark.parametrize("file_format", ["trc", "c3d"])
def test_a_capture_survives_a_round_trip_through_a_file_in_metres(run, file_format):
    markers = markers_of(run)
    plain = simulate(run, markers, profiles="harsh", seed=6).capture.points
    stored = simulate(run, markers, profiles="harsh", seed=6, file_format=file_format).capture.points
    assert np.array_equal(np.isnan(plain), np.isnan(stored))
    assert np.nanmax(np.abs(plain - stored)) < 0.001  # mm


def test_score_counts_review_recall_flagged_frames_and_labelled_extra_points(run):
    markers = markers_of(run)[:3]
    truth = run.marker_points(markers)
    extras = run.marker_points(run.labels[40:41])
    labelled = truth.copy()
    labelled[10:20, 0] = truth[10:20, 1] + 5.0  # wrong for 10 frames
    labelled[30:34, 2] = extras[30:34, 0]  # an extra point carries a label for 4 frames
    labelled[40:50, 1] = np.nan  # missing
    trial = Trial(markers, labelled, run.rate)
    result = score(trial, truth, markers, {"doubtful_frames": [[15, 25], [30, 31]]}, extras)
    assert result["wrong_samples"] == 14 and result["extra_labelled"] == 4
    assert result["review_recall"] == pytest.approx(6 / 14)
    assert result["flagged"] == pytest.approx(11 / run.n_frames)
    assert result["missing"] == pytest.approx(10 / truth[..., 0].size)


def test_training_subjects_are_at_most_five_others():
    subjects = [f"s{i}" for i in range(7)]
    for held_out in subjects:
        chosen = training_subjects(subjects, held_out)
        assert held_out not in chosen and len(chosen) == len(set(chosen)) == 5


def test_leave_one_subject_out_never_trains_on_the_held_out_subject(data):
    groups = read_dataset(data / "hamner2013-running", ["Run_3.trc"])
    groups = {s: groups[s] for s in ("subject01", "subject02", "subject08")}
    frames = {s: sum(t.n_frames for t in trials) for s, trials in groups.items()}
    markers = [m for m in groups["subject01"][0].labels if all(m in t.labels for t in groups["subject08"])][:40]
    result = leave_one_subject_out(groups, {"epochs": 1, "markers": markers}, {"clean": {}}, at_most=1)["clean"]
    assert [row["subject"] for row in result.rows] == list(groups)
    for row in result.rows:
        assert row["trained_on"] and row["subject"] not in row["trained_on"]
        assert row["training_frames"] == sum(frames[s] for s in row["trained_on"])
        assert row["samples"] == frames[row["subject"]] * 40
    assert result.worst in result.rows and result.total["samples"] == sum(r["samples"] for r in result.rows)


def test_subjects_come_from_the_trial_or_else_its_folder(run, data):
    path = data / "hamner2013-running" / "subject01" / "Run_3.trc"
    assert list(by_subject([run], [path])) == ["subject01"]
    named = Trial(run.labels, run.points, run.rate, subject="Ann")
    assert list(by_subject([named, run], [path, path])) == ["Ann", "subject01"]
    walking = read_dataset(data / "schreiber2019-walking")
    assert len(walking) == 6 and all(len(t) == 2 for t in walking.values())  # static trials left out


def test_evaluate_loso_prints_every_held_out_subject_and_the_worst(data, tmp_path):
    import subprocess
    import sys

    for subject in ("subject01", "subject08"):
        (tmp_path / subject).mkdir()
        for name in ("Run_3.trc", "static.trc"):
            (tmp_path / subject / name).symlink_to(data / "hamner2013-running" / subject / name)
    command = [sys.executable, "-c", "import sys; from console import main; sys.exit(main())", "evaluate",
               "--epochs", "1", "--loso", str(tmp_path), "--profile", "reflections,heading", "--as-recorded"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == f"{tmp_path}: leave one subject out, 2 subjects"
    assert lines[1].split()[-2:] == ["extra", "labelled"]
    rows = {line.split()[0]: line.split() for line in lines[2:5]}
    assert set(rows) == {"subject01", "subject08", "all"}
    held_out, other = (read_trial(data / "hamner2013-running" / s / "Run_3.trc") for s in ("subject01", "subject08"))
    assert int(rows["subject01"][1]) == held_out.n_frames * len(set(held_out.labels) & set(other.labels))
    assert lines[6].startswith("worst subject: subject")
    unknown = subprocess.run(command[:-3] + ["--profile", "glare"], capture_output=True, text=True, timeout=60)
    assert unknown.returncode == 2 and "unknown capture profile 'glare'" in unknown.stderr
