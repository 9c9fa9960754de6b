"""Corrections of a labelled capture: every edit on a real trial (autolabel.corrections), and the
corrections, revisions, restore and review API over HTTP on SQLite and PostgreSQL."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError

from autolabel import read_trial, trial_bytes
from autolabel.corrections import Assign, EditError, Fill, RemoveFill, Swap, Unlabel, correct
from autolabel.fill import spline_fill

FRAMES = 200
SWAPPED = ("LCAL", "LTOE", 20, 40)  # the labelling's error: these two labels exchanged over [20, 40)
FILLED = ("LASI", 50, 60)  # a gap the labeller filled with the spline
GAP = ("RASI", 100, 110)  # a gap left
GHOST = ("LMT5", 150, FRAMES)  # the labeller left LMT5's samples of these frames unlabelled, as *0


@dataclasses.dataclass
class Labelled:
    truth: object
    trial: object
    report: dict
    markers: list[str]

    def column(self, trial, label):
        return trial.points[:, trial.labels.index(label)]

    def truth_of(self, label):
        return self.truth.points[:, self.markers.index(label)]


@pytest.fixture(scope="module")
def labelled(data) -> Labelled:
    """A labelled capture as `Labeller.label` returns one, made from the first frames of a real
    trial: one swap, one filled gap, one gap left and one unlabelled stretch (`*0`)."""
    truth = read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc")
    truth = dataclasses.replace(truth, points=truth.points[:FRAMES])
    markers = list(truth.labels)
    points = np.concatenate([truth.points, np.full((FRAMES, 1, 3), np.nan)], axis=1)
    index = markers.index
    a, b, start, stop = SWAPPED
    points[start:stop, [index(a), index(b)]] = points[start:stop, [index(b), index(a)]]
    label, start, stop = GHOST
    points[start:stop, -1], points[start:stop, index(label)] = points[start:stop, index(label)], np.nan
    label, start, stop = GAP
    points[start:stop, index(label)] = np.nan
    label, start, stop = FILLED
    points[start:stop, index(label)] = np.nan
    points[start:stop, index(label)] = spline_fill(points[:, index(label)], start, stop)
    filled = np.zeros(points.shape[:2], bool)
    filled[start:stop, index(label)] = True
    trial = dataclasses.replace(truth, labels=markers + ["*0"], points=points, filled=filled, source=None)
    report = {"file": "capture.c3d", "frames": FRAMES, "first_frame": 1, "rate": truth.rate,
              "vertical_axis": "y", "heading_degrees": 0.0, "point_counts": [], "sections": [],
              "markers": {m: {"labelled": 0.0, "gaps_filled": [], "gaps_left": []} for m in markers},
              "fragments": [], "unlabelled_fragments": 0, "doubtful_frames": [[20, 40]],
              "calibration": {"source": "own frames", "file": None, "checks": None, "note": ""},
              "found": {"vertical": "y", "heading": "the mean shape", "sections": "one", "seeds": "frame 0"}}
    report["markers"][label]["gaps_filled"] = [(start, stop, "spline")]
    trial, report = correct(trial, report, markers, [])  # its report, rebuilt from the samples
    return Labelled(truth, trial, json.loads(json.dumps(report)), markers)


def test_no_edit_keeps_the_labelling_and_rebuilds_its_report(labelled):
    trial, report = correct(labelled.trial, labelled.report, labelled.markers, [])
    assert trial.labels == labelled.trial.labels and np.array_equal(trial.points, labelled.trial.points, equal_nan=True)
    assert json.loads(json.dumps(report)) == labelled.report
    assert report["markers"]["LASI"] == {"labelled": 0.95, "gaps_filled": [(50, 60, "spline")], "gaps_left": []}
    assert report["markers"]["RASI"]["gaps_left"] == [(100, 110)]
    assert report["markers"]["LMT5"]["labelled"] == 0.75 and report["unlabelled_fragments"] == 1
    assert report["doubtful_frames"] == [[20, 40]]
    assert np.flatnonzero(trial.filled.any(axis=0)).tolist() == [labelled.markers.index("LASI")]


def test_swap_exchanges_two_labels_over_the_range(labelled):
    a, b, start, stop = SWAPPED
    trial, report = correct(labelled.trial, labelled.report, labelled.markers,
                            [Swap(labels=(a, b), start=start, stop=stop)])
    for label in (a, b):
        assert np.array_equal(labelled.column(trial, label), labelled.truth_of(label))
    parts = [(f["start"], f["stop"], f["confidence"]) for f in report["fragments"] if f["label"] == a]
    assert parts == [(0, 20, 1.0), (20, 40, 1.0), (40, FRAMES, 1.0)]


def test_assign_gives_an_unlabelled_point_its_label(labelled):
    label, start, stop = GHOST
    trial, report = correct(labelled.trial, labelled.report, labelled.markers, [Assign(point="*0", label=label)])
    assert np.array_equal(labelled.column(trial, label), labelled.truth_of(label))
    assert "*0" not in trial.labels and report["unlabelled_fragments"] == 0
    assert report["markers"][label]["labelled"] == 1.0

    # over a range; the label's own samples there become a new unlabelled point
    trial, report = correct(labelled.trial, labelled.report, labelled.markers,
                            [Assign(point="*0", label="LTOE", start=160, stop=170)])
    assert trial.labels[-2:] == ["*0", "*1"]
    assert np.array_equal(labelled.column(trial, "LTOE")[160:170], labelled.truth_of(label)[160:170])
    assert np.array_equal(labelled.column(trial, "*1")[160:170], labelled.truth_of("LTOE")[160:170])
    assert np.isnan(labelled.column(trial, "*0")[160:170]).all()


def test_unlabel_turns_a_label_back_into_a_point(labelled):
    trial, report = correct(labelled.trial, labelled.report, labelled.markers,
                            [Unlabel(label="LASI", start=40, stop=70)])
    lasi = labelled.truth_of("LASI")
    assert np.isnan(labelled.column(trial, "LASI")[40:70]).all()
    assert np.array_equal(labelled.column(trial, "*1")[40:50], lasi[40:50])
    assert np.isnan(labelled.column(trial, "*1")[50:60]).all(), "the fill is dropped, not a point"
    assert report["markers"]["LASI"] == {"labelled": 0.85, "gaps_filled": [], "gaps_left": [(40, 70)]}
    assert report["unlabelled_fragments"] == 3  # *0, and *1's two stretches


def test_remove_fill_and_fill_with_each_method(labelled):
    label, start, stop = FILLED
    trial, report = correct(labelled.trial, labelled.report, labelled.markers,
                            [RemoveFill(label=label, start=0, stop=FRAMES)])
    assert np.isnan(labelled.column(trial, label)[start:stop]).all() and not trial.filled.any()
    assert report["markers"][label] == {"labelled": 0.95, "gaps_filled": [], "gaps_left": [(start, stop)]}

    label, start, stop = GAP
    truth = labelled.truth_of(label)[start:stop]
    for method, within in (("spline", 10.0), ("regression", 5.0), ("rigid", 10.0)):
        trial, report = correct(labelled.trial, labelled.report, labelled.markers,
                                [Fill(label=label, start=start - 5, stop=stop + 5, method=method)])
        error = np.linalg.norm(labelled.column(trial, label)[start:stop] - truth, axis=1).max()
        assert error < within, (method, error)
        assert report["markers"][label]["gaps_filled"] == [(start, stop, method)]
        assert trial.filled[start:stop, trial.labels.index(label)].all()


def test_edits_apply_in_order_and_round_trip_through_c3d(labelled):
    a, b, start, stop = SWAPPED
    edits = [Swap(labels=(a, b), start=start, stop=stop), Assign(point="*0", label="LMT5"),
             Fill(label="RASI", start=100, stop=110, method="regression"), Unlabel(label="C7", start=0, stop=10),
             Assign(point="*1", label="C7")]
    trial, report = correct(labelled.trial, labelled.report, labelled.markers, edits)
    again = read_trial("corrected.c3d", trial_bytes(trial, "c3d"))
    assert again.labels == labelled.markers
    measured = ~np.isnan(labelled.truth.points) & ~trial.filled[..., None]
    assert np.allclose(again.points[measured], labelled.truth.points[measured], atol=1e-3)
    assert trial.filled.sum() == 20  # LASI's spline and RASI's regression
    assert report["markers"]["C7"]["labelled"] == 1.0


@pytest.mark.parametrize("edit, message", [
    (Swap(labels=("LASI", "XX"), start=0, stop=5), "label 'XX' is not in the marker set"),
    (Swap(labels=("LASI", "LASI"), start=0, stop=5), "swaps 'LASI' with itself"),
    (Swap(labels=("LASI", "RASI"), start=190, stop=201), r"frames \[190, 201\) are not a range within the capture's frames \[0, 200\)"),
    (Unlabel(label="RASI", start=-1, stop=5), r"frames \[-1, 5\)"),
    (Unlabel(label="RASI", start=100, stop=110), r"'RASI' has no samples in frames \[100, 110\)"),
    (Assign(point="*7", label="LASI"), "point '\\*7' does not exist"),
    (Assign(point="*0", label="LASI", start=3), "give both start and stop, or neither"),
    (Assign(point="LTOE", label="LCAL"), "point 'LTOE' has no samples"),
    (Assign(point="*0", label="LASI", start=0, stop=100), r"point '\*0' has no samples in frames \[0, 100\)"),
    (RemoveFill(label="RASI", start=0, stop=200), "'RASI' has no filled samples"),
    (Fill(label="RASI", start=0, stop=100, method="spline"), r"'RASI' has no gap in frames \[0, 100\)"),
    (Fill(label="RASI", start=105, stop=120, method="spline"), r"frames \[105, 120\) cut the gap \[100, 110\)"),
    (Fill(label="LMT5", start=140, stop=200, method="rigid"), r"the gap \[150, 200\) of 'LMT5' reaches the capture's end"),
])
def test_an_edit_that_cannot_apply_names_itself_and_applies_nothing(labelled, edit, message):
    before = labelled.trial.points.copy()
    with pytest.raises(EditError, match=rf"^edit 1 \({edit.op}\): {message}") as raised:
        correct(labelled.trial, labelled.report, labelled.markers, [Unlabel(label="LTOE", start=0, stop=FRAMES), edit])
    assert raised.value.index == 1 and raised.value.op == edit.op
    assert np.array_equal(labelled.trial.points, before, equal_nan=True)


# ------------------------------------------------------------------------------------ the API
def store_labelling(db, capture_id: int, labelled: Labelled) -> None:
    """The labelled capture as a label job's result (the labeller's revision 1), from a stand-in
    model version."""
    from service.blobs import service as blobs
    from service.registry import service as registry
    from service.sessions.models import Capture, LabellingResult
    from service.sessions.service import label_capture

    with db.transaction() as session:
        capture = session.get(Capture, capture_id)
        version = registry.create_version(session, capture.session.marker_set_id, params={},
                                          library_versions={}, dataset=[], metrics={},
                                          artifact_sha256=blobs.store_bytes(session, b"model").sha256)
        job = label_capture(session, capture, version.id)
        session.add(LabellingResult(capture_id=capture.id, model_version_id=version.id, job_id=job.id,
                                    report=labelled.report,
                                    labelled_sha256=blobs.store_bytes(session, trial_bytes(labelled.trial, "c3d")).sha256))


def problem(response, status: int, kind: str) -> dict:
    assert response.status_code == status, response.text
    body = response.json()
    assert body["type"] == f"urn:autolabel:problem:{kind}", body
    return body


def test_corrections_revisions_restore_and_review(db, api, api_server, labelled):
    admin, operator, reader = api("admin"), api("operator"), api("reader")
    ms = admin.post("/marker-sets", json={"name": "running", "labels": labelled.markers}).json()
    capture_file = ("files", ("capture.c3d", trial_bytes(labelled.truth, "c3d"), "application/octet-stream"))
    lab = operator.post(f"/marker-sets/{ms['id']}/sessions?when=nightly", files=[capture_file],
                        data={"name": "monday", "subject": "subject01"}).json()
    capture_id = lab["captures"][0]["id"]
    url = f"/captures/{capture_id}"
    problem(operator.post(f"{url}/corrections", json={"edits": [{"op": "unlabel", "label": "C7", "start": 0, "stop": 1}]}),
            404, "not-labelled")
    store_labelling(db, capture_id, labelled)
    shown = reader.get(url).json()
    assert (shown["revision"], shown["review"], shown["result"]["number"]) == (1, None, 1)
    (first,) = reader.get(f"{url}/revisions").json()
    assert (first["number"], first["parent"], first["author"], first["edits"], first["model_version"]) == \
        (1, None, "labeller", [], 1)

    # validation: the edit, and what is wrong with it; nothing is stored
    swap = {"op": "swap", "labels": ["LCAL", "LTOE"], "start": 20, "stop": 40}
    for bad, message in [
        ({"op": "swap", "labels": ["LASI", "XX"], "start": 0, "stop": 5}, "edit 1 (swap): label 'XX' is not in the marker set"),
        ({"op": "unlabel", "label": "C7", "start": 190, "stop": 201},
         "edit 1 (unlabel): frames [190, 201) are not a range within the capture's frames [0, 200)"),
        ({"op": "assign", "point": "*7", "label": "C7"}, "edit 1 (assign): point '*7' does not exist in this revision"),
    ]:
        body = problem(operator.post(f"{url}/corrections", json={"edits": [swap, bad]}), 422, "invalid-edit")
        assert body["detail"] == message and body["errors"][0]["edit"] == 1, body
    body = problem(operator.post(f"{url}/corrections", json={"edits": [swap, {"op": "rename", "label": "C7"}]}),
                   422, "invalid-request")
    assert body["errors"][0]["location"][:3] == ["body", "edits", 1], body
    assert reader.post(f"{url}/corrections", json={"edits": [swap]}).status_code == 403
    assert len(reader.get(f"{url}/revisions").json()) == 1, "a refused correction stores nothing"

    # every edit, then a second correction on top of it
    edits = [swap, {"op": "assign", "point": "*0", "label": "LMT5"},
             {"op": "fill", "label": "RASI", "start": 95, "stop": 115, "method": "regression"},
             {"op": "unlabel", "label": "C7", "start": 0, "stop": 10},
             {"op": "assign", "point": "*1", "label": "C7", "start": 0, "stop": 10}]
    made = operator.post(f"{url}/corrections", json={"reason": "the left foot", "edits": edits})
    assert made.status_code == 201, made.text
    second = made.json()
    assert (second["number"], second["parent"], second["author"], second["reason"]) == \
        (2, 1, "test operator", "the left foot")
    assert second["edits"][1] == {"op": "assign", "point": "*0", "label": "LMT5", "start": None, "stop": None}
    third = operator.post(f"{url}/corrections", json={"edits": [
        {"op": "remove-fill", "label": "LASI", "start": 45, "stop": 65},
        {"op": "fill", "label": "LASI", "start": 50, "stop": 60, "method": "rigid"}]}).json()
    assert (third["number"], third["parent"]) == (3, 2)

    latest = read_trial("labelled.c3d", reader.get(f"{url}/labelled.c3d").content)
    assert latest.labels == labelled.markers
    report = reader.get(f"{url}/report").json()
    assert report["markers"]["RASI"]["gaps_filled"] == [[100, 110, "regression"]]
    assert report["markers"]["LASI"]["gaps_filled"] == [[50, 60, "rigid"]]
    assert report["markers"]["LMT5"]["labelled"] == 1.0 and report["unlabelled_fragments"] == 0
    measured = ~np.isnan(labelled.truth.points)
    measured[50:60, labelled.markers.index("LASI")] = measured[100:110, labelled.markers.index("RASI")] = False
    assert np.allclose(latest.points[measured], labelled.truth.points[measured], atol=1e-3)
    original = read_trial("labelled.c3d", reader.get(f"{url}/labelled.c3d?revision=1").content)
    assert original.labels == labelled.markers + ["*0"]
    assert reader.get(f"{url}/report?revision=1").json() == labelled.report
    problem(reader.get(f"{url}/report?revision=9"), 404, "not-found")

    now = reader.get(f"{url}/trajectories").json()
    assert (now["labels"], now["revision"], now["frames"]) == (labelled.markers, 3, FRAMES)
    assert now["filled"]["LASI"] == [[50, 60]] and now["filled"]["C7"] == []
    then = reader.get(f"{url}/trajectories?revision=1").json()
    assert then["labels"] == labelled.markers + ["*0"] and then["revision"] == 1
    assert then["positions"][150][-1] == pytest.approx(labelled.truth_of("LMT5")[150].round(1).tolist(), abs=0.06)
    assert then["positions"][150][labelled.markers.index("LMT5")] is None

    # restore: a new revision equal to the one named, the history kept
    restored = operator.post(f"{url}/revisions/1/restore", json={"reason": "start again"})
    assert restored.status_code == 201, restored.text
    assert {k: restored.json()[k] for k in ("number", "parent", "reason", "edits")} == \
        {"number": 4, "parent": 1, "reason": "start again", "edits": []}
    assert reader.get(f"{url}/labelled.c3d").content == reader.get(f"{url}/labelled.c3d?revision=1").content
    assert operator.post(f"{url}/revisions/3/restore").json()["reason"] == "restore revision 3"
    assert [r["number"] for r in reader.get(f"{url}/revisions").json()] == [1, 2, 3, 4, 5]
    problem(operator.post(f"{url}/revisions/8/restore"), 404, "not-found")

    # review, and promotion only of an accepted latest revision
    problem(operator.post(f"{url}/promote-to-training"), 409, "not-accepted")
    review = operator.post(f"{url}/review", json={"state": "needs-work", "revision": 1})
    assert review.status_code == 201 and review.json()["revision"] == 1
    assert "its review is needs-work" in problem(operator.post(f"{url}/promote-to-training"), 409, "not-accepted")["detail"]
    accepted = operator.post(f"{url}/review", json={"state": "accepted"}).json()
    assert (accepted["state"], accepted["revision"], accepted["author"]) == ("accepted", 5, "test operator")
    shown = reader.get(url).json()
    assert shown["revision"] == 5 and shown["review"] == accepted and shown["result"]["job_id"] is None
    problem(operator.post(f"{url}/review", json={"state": "accepted", "revision": 6}), 404, "not-found")
    assert operator.post(f"{url}/review", json={"state": "fine"}).status_code == 422

    (trial,) = operator.post(f"{url}/promote-to-training").json()
    assert (trial["capture_id"], trial["revision"], trial["subject"]) == (capture_id, 5, "subject01")
    assert trial["sha256"] == hashlib.sha256(reader.get(f"{url}/labelled.c3d").content).hexdigest()
    assert [t["id"] for t in operator.post(f"/sessions/{lab['id']}/promote-to-training").json()] == [trial["id"]]
    assert reader.get(f"/marker-sets/{ms['id']}/trials").json()["items"][0]["revision"] == 5

    # the model page, and /metrics: 7 edits in 200 labelled frames; its one review is not unedited
    corrections = reader.get(f"/marker-sets/{ms['id']}/models/1").json()["corrections"]
    assert corrections == {"labelled_frames": FRAMES, "edits": 7, "per_100_frames": 3.5,
                           "reviewed_captures": 1, "accepted_unedited": 0.0}
    metrics = httpx.get(f"{api_server.url}/metrics", headers=reader.headers).text
    assert 'autolabel_model_corrections_per_100_frames{marker_set="1",version="1"} 3.5' in metrics, metrics
    assert 'autolabel_model_accepted_unedited_ratio{marker_set="1",version="1"} 0.0' in metrics
    assert "autolabel_labelled_frames_total 200.0" in metrics, "corrections label no frames"

    # corrections sent at once are made one after the other, each on the one before
    bodies = [{"edits": [{"op": "unlabel", "label": label, "start": 0, "stop": 5}]} for label in ("C7", "CLAV")]
    with ThreadPoolExecutor(2) as pool:
        made = list(pool.map(lambda body: operator.post(f"{url}/corrections", json=body), bodies))
    assert sorted((r.status_code, r.json()["number"], r.json()["parent"]) for r in made) == [(201, 6, 5), (201, 7, 6)]
    assert reader.get(f"{url}/trajectories").json()["labels"] == labelled.markers + ["*0", "*1"]

    for statement in ("UPDATE results SET reason = 'x'", "DELETE FROM results"):  # revisions are immutable
        with pytest.raises(DBAPIError, match="immutable"), db.transaction() as session:
            session.execute(text(statement))
