"""Corrections feed the registry, end to end over HTTP with real workers: train; label a capture
whose labelling has errors; correct it and accept it; promote it; retrain; the manifest lists the
capture, and the new version labels it without the errors.

The errors are the labeller's own, not planted: a quick model (2 epochs on subjects 01 and 02)
labels a simulated capture of subject 03 (occlusions and ghosts) with some labels carrying other
markers' points or ghosts (on 2026-12-15: 506 of 11,707 samples, 92.6 % correct). The test plays
the person: it unlabels every wrong stretch, then assigns the unlabelled points to their markers,
both through the corrections API, with the simulation's truth as its eyes. Version 2, trained
with the corrected capture, must label none of those samples wrong (it labelled all correctly).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autolabel import read_trial, trial_bytes
from autolabel.intervals import runs
from autolabel.simulate import score, simulate_capture

TRAIN = ("subject01", "subject02")
SUBJECT, FRAMES = "subject03", 300  # the capture: a subject the first model has not seen
PARAMS = {"epochs": 2, "seed": 1}  # a quick model: it gets some labels of the new subject wrong


def finished(client, job_id):
    job = client.get(f"/jobs/{job_id}").json()
    return job if job["state"] in ("succeeded", "failed", "cancelled") else None


def labelled_revision(client, capture_id: int, markers: list[str], revision: int | None = None):
    """The revision's labelled trial, its filled samples marked from the report (as the C3D's
    residuals keep them; the reader does not)."""
    query = f"?revision={revision}" if revision else ""
    trial = read_trial("labelled.c3d", client.get(f"/captures/{capture_id}/labelled.c3d{query}").content)
    report = client.get(f"/captures/{capture_id}/report{query}").json()
    filled = np.zeros(trial.points.shape[:2], bool)
    for label, marker in report["markers"].items():
        for start, stop, _ in marker["gaps_filled"]:
            filled[start:stop, trial.labels.index(label)] = True
    return dataclasses.replace(trial, filled=filled)


def holds(trial, truth: np.ndarray, m: int) -> np.ndarray:
    """Per frame and point of `trial`, whether it carries marker `m`'s measured position."""
    return (np.abs(trial.points - truth[:, m, None]) < 0.01).all(axis=-1)


def wrong_samples(trial, truth: np.ndarray, markers: list[str]) -> np.ndarray:
    """`[F, M]`: where a label carries a measured point that is not its marker's."""
    measured = ~np.isnan(trial.points[:, : len(markers), 0]) & ~trial.filled[:, : len(markers)]
    right = np.stack([holds(trial, truth, m)[:, m] for m in range(len(markers))], axis=1)
    return measured & ~right


def unlabel_wrong(trial, truth, markers) -> list[dict]:
    """What a person sends first: every stretch of a label that carries another point, unlabelled."""
    wrong = wrong_samples(trial, truth, markers)
    return [{"op": "unlabel", "label": label, "start": int(a), "stop": int(b)}
            for m, label in enumerate(markers) for a, b in zip(*runs(wrong[:, m]))]


def assign_missing(trial, truth, markers) -> list[dict]:
    """Then: each unlabelled point's stretches that are a marker, assigned to it."""
    edits = []
    for m, label in enumerate(markers):
        carried = holds(trial, truth, m)
        for c in range(len(markers), len(trial.labels)):
            edits += [{"op": "assign", "point": trial.labels[c], "label": label, "start": int(a), "stop": int(b)}
                      for a, b in zip(*runs(carried[:, c]))]
    return edits


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_a_corrected_capture_trains_the_next_version(database_url, api, worker_pool, wait_for, data):
    operator, reader = api("operator"), api("reader")
    folder = data / "hamner2013-running"
    markers = read_trial(folder / "subject01" / "Run_3.trc").labels
    ms = api("admin").post("/marker-sets", json={"name": "running", "labels": markers, "vertical_axis": "y"}).json()
    files = [("files", (f"{s}.trc", (folder / s / "Run_3.trc").read_bytes(), "text/plain")) for s in TRAIN]
    uploaded = operator.post(f"/marker-sets/{ms['id']}/trials", files=files, data={"subjects": list(TRAIN)}).json()
    worker_pool(database_url, 1)

    def train(version: int) -> dict:
        job = operator.post(f"/marker-sets/{ms['id']}/models", json={"params": PARAMS, "cross_validate": False})
        assert job.status_code == 202, job.text
        done = wait_for(lambda: finished(reader, job.json()["id"]), 600, interval=1, what="training")
        assert done["state"] == "succeeded", done["errors"]
        assert done["result"]["version"] == version
        return reader.get(f"/marker-sets/{ms['id']}/models/{version}").json()

    # 1. train; 2. label a capture of a subject the model has not seen
    first = train(1)
    truth_trial = read_trial(folder / SUBJECT / "Run_3.trc", markers=markers)
    truth_trial = dataclasses.replace(truth_trial, points=truth_trial.points[:FRAMES])
    capture, truth = simulate_capture(truth_trial, markers, seed=3, occlusion_rate=0.5, ghost_rate=0.5)
    upload = ("files", ("run3.c3d", trial_bytes(capture, "c3d"), "application/octet-stream"))
    lab = operator.post(f"/marker-sets/{ms['id']}/sessions", files=[upload],
                        data={"name": "wednesday", "subject": SUBJECT}).json()
    (shown,) = lab["captures"]
    done = wait_for(lambda: finished(reader, shown["job"]["id"]), 300, interval=0.5, what="labelling")
    assert done["state"] == "succeeded", done["errors"]
    url = f"/captures/{shown['id']}"
    labelled = labelled_revision(reader, shown["id"], markers)
    errors = wrong_samples(labelled, truth, markers)
    before = score(labelled, truth, markers)
    # The error: the first model gives some labels points of other markers (or ghosts).
    assert errors.sum() >= 20, f"the first model labels {SUBJECT} too well to need a correction: {before}"

    # 3. correct it as a person would (from the truth here), and accept it
    made = operator.post(f"{url}/corrections", json={"reason": "wrong labels", "edits": unlabel_wrong(labelled, truth, markers)})
    assert made.status_code == 201, made.text
    edits = assign_missing(labelled_revision(reader, shown["id"], markers), truth, markers)
    assert edits, "the wrong labels' points are unlabelled now"
    made = operator.post(f"{url}/corrections", json={"reason": "their points", "edits": edits})
    assert made.status_code == 201, made.text
    corrected = labelled_revision(reader, shown["id"], markers)
    assert not wrong_samples(corrected, truth, markers).any()
    assert score(corrected, truth, markers)["correct"] >= 0.999
    assert operator.post(f"{url}/review", json={"state": "accepted"}).json()["revision"] == 3

    # 4. promote it; 5. retrain
    (trial,) = operator.post(f"/sessions/{lab['id']}/promote-to-training").json()
    assert (trial["capture_id"], trial["revision"], trial["subject"]) == (shown["id"], 3, SUBJECT)
    second = train(2)

    # 6. the manifest lists the capture; the new version labels it without the errors
    listed = {entry["trial_id"]: entry for entry in second["dataset"]}
    assert set(listed) == {t["id"] for t in uploaded} | {trial["id"]}
    assert (listed[trial["id"]]["capture_id"], listed[trial["id"]]["revision"]) == (shown["id"], 3)
    assert all(listed[t["id"]]["capture_id"] is None for t in uploaded)
    assert trial["id"] not in {entry["trial_id"] for entry in first["dataset"]}
    relabel = operator.post(f"{url}/relabel", json={"version": 2}).json()
    done = wait_for(lambda: finished(reader, relabel["id"]), 300, interval=0.5, what="relabelling")
    assert done["state"] == "succeeded", done["errors"]
    history = reader.get(f"{url}/revisions").json()
    assert [(r["number"], r["parent"], r["model_version"]) for r in history] == \
        [(1, None, 1), (2, 1, 1), (3, 2, 1), (4, None, 2)]
    relabelled = labelled_revision(reader, shown["id"], markers)
    after = score(relabelled, truth, markers)
    still = wrong_samples(relabelled, truth, markers)
    print(f"\nfirst version: {errors.sum()} wrong samples ({before['correct']:.2%} correct); "
          f"after the correction trained version 2: {(still & errors).sum()} of them wrong, "
          f"{still.sum()} wrong in all ({after['correct']:.2%} correct)")
    assert not (still & errors).any(), "version 2 repeats errors that were corrected"
    assert after["correct"] >= 0.99, after

    # the model page: what people corrected of version 1's labelling
    page = reader.get(f"/marker-sets/{ms['id']}/models/1").json()["corrections"]
    n_edits = len(history[1]["edits"]) + len(history[2]["edits"])
    assert page == {"labelled_frames": FRAMES, "edits": n_edits, "per_100_frames": pytest.approx(100 * n_edits / FRAMES),
                    "reviewed_captures": 1, "accepted_unedited": 0.0}
    assert reader.get(f"/marker-sets/{ms['id']}/models/2").json()["corrections"]["edits"] == 0
