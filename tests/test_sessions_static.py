"""Sessions with a static trial, over HTTP (a real server and worker, both databases): the
static trial is labelled first and calibrates the subject for the session's other captures;
each report names the calibration it used."""
from __future__ import annotations

import io

import pytest

from autolabel import Labeller, read_trial, trial_bytes
from autolabel.simulate import score, simulate_capture
from service.blobs import service as blobs
from service.registry import service as registry

TRAINING, HELD_OUT, RUNS = ("subject01", "subject03"), "subject02", (2, 3, 4)
TOLERANCE = 0.002  # of the samples: with the static trial at least as right as without, within this


@pytest.fixture(scope="module")
def running(data):
    return data / "hamner2013-running"


@pytest.fixture(scope="module")
def model(running) -> Labeller:
    """A small model of two other subjects' runs and static trials (5 epochs: after 3, it labelled
    the held-out subject's runs 86 % right and its static trial so badly that the calibration
    from it cost 1.3 points)."""
    trials = [read_trial(running / s / name) for s in TRAINING for name in ("Run_3.trc", "static.trc")]
    return Labeller(markers=trials[0].labels, vertical=1, epochs=5, seed=1).fit(trials)


@pytest.fixture(scope="module")
def captures(running, model) -> dict[str, tuple[bytes, object]]:
    """The held-out subject's static trial and three runs as unlabelled C3D captures, by file
    name, with their truth."""
    static = read_trial(running / HELD_OUT / "static.trc")
    made = {"static.c3d": simulate_capture(static, model.markers_, seed=1)}
    for run in RUNS:
        trial = read_trial(running / HELD_OUT / f"Run_{run}.trc")
        made[f"run{run}.c3d"] = simulate_capture(trial, model.markers_, seed=run, occlusion_rate=0.5,
                                                 ghost_rate=0.5)
    return {name: (trial_bytes(capture, "c3d"), truth) for name, (capture, truth) in made.items()}


def files(captures, names):
    return [("files", (name, captures[name][0], "application/octet-stream")) for name in names]


def finished(client, job_id):
    job = client.get(f"/jobs/{job_id}").json()
    return job if job["state"] in ("succeeded", "failed", "cancelled") else None


def labelled(client, wait_for, capture_id, model, captures) -> tuple[dict, dict]:
    """The capture's report and score, once its label job has finished."""
    capture = client.get(f"/captures/{capture_id}").json()
    job = wait_for(lambda: finished(client, capture["job"]["id"]), 180, interval=0.3, what="labelling")
    assert job["state"] == "succeeded", job["errors"]
    report = client.get(f"/captures/{capture_id}/report").json()
    trial = read_trial("labelled.c3d", client.get(f"/captures/{capture_id}/labelled.c3d").content)
    return report, score(trial, captures[capture["file_name"]][1], model.markers_)


def test_a_session_with_a_static_trial(database_url, db, api, worker_pool, wait_for, model, captures):
    admin, operator = api("admin"), api("operator")
    ms = admin.post("/marker-sets", json={"name": "running", "labels": model.markers_,
                                          "vertical_axis": "y"}).json()
    artifact = io.BytesIO()
    model.save(artifact)
    with db.transaction() as session:
        registry.create_version(session, ms["id"], artifact_sha256=blobs.store(session, artifact).sha256,
                                params=model.get_params(), library_versions=model.versions_, dataset=[],
                                metrics=model.metrics_)
    runs = [f"run{run}.c3d" for run in RUNS]
    uploads = f"/marker-sets/{ms['id']}/sessions"

    bad = operator.post(uploads, files=files(captures, ["static.c3d", *runs]),
                        data={"name": "monday", "static": "Static.c3d"})
    assert bad.status_code == 422 and bad.headers["content-type"] == "application/problem+json"
    assert "static" in bad.json()["detail"] and "'run2.c3d'" in bad.json()["detail"], bad.json()
    assert bad.json()["errors"] == [{"field": "static", "value": "Static.c3d",
                                     "files": ["static.c3d", *runs]}]
    assert operator.get(uploads).json()["total"] == 0, "a bad static field stores nothing"

    response = operator.post(uploads, files=files(captures, [runs[0], "static.c3d", *runs[1:]]),
                             data={"name": "monday", "subject": HELD_OUT, "static": "static.c3d"})
    assert response.status_code == 201, response.text
    with_static = response.json()
    by_name = {c["file_name"]: c for c in with_static["captures"]}
    assert with_static["static_capture_id"] == by_name["static.c3d"]["id"]
    assert [c["file_name"] for c in with_static["captures"] if c["static"]] == ["static.c3d"]
    assert min(c["job"]["id"] for c in with_static["captures"]) == by_name["static.c3d"]["job"]["id"], \
        "the static trial's label job comes first"
    # The same three runs without a static trial: pending, then labelled one by one.
    response = operator.post(f"{uploads}?when=nightly", files=files(captures, ["static.c3d", *runs]),
                             data={"name": "monday again", "subject": HELD_OUT})
    without_static = response.json()
    assert without_static["static_capture_id"] is None
    others = {c["file_name"]: c for c in without_static["captures"]}
    for name in runs:
        assert operator.post(f"/captures/{others[name]['id']}/relabel", json={}).status_code == 202
    worker_pool(database_url, 1)  # one at a time: the static trial's labelling is stored first

    report, _ = labelled(operator, wait_for, by_name["static.c3d"]["id"], model, captures)
    assert report["calibration"]["source"] == "own frames"
    scores = {}
    for name in runs:
        report, scores[name, "with"] = labelled(operator, wait_for, by_name[name]["id"], model, captures)
        assert report["calibration"]["source"] == "static trial", report["calibration"]
        assert report["calibration"]["file"] == "static.c3d" and report["calibration"]["checks"] > 0
        report, scores[name, "without"] = labelled(operator, wait_for, others[name]["id"], model, captures)
        assert report["calibration"]["source"] == "own frames"
    total = {way: sum(scores[name, way]["correct"] * scores[name, way]["samples"] for name in runs)
             / sum(scores[name, way]["samples"] for name in runs) for way in ("with", "without")}
    print(f"\nright with the static trial {total['with']:.4f}, without {total['without']:.4f}: "
          + ", ".join(f"{name} {scores[name, 'with']['correct']:.4f}/{scores[name, 'without']['correct']:.4f}"
                      for name in runs))
    assert total["with"] >= total["without"] - TOLERANCE, (total, scores)

    # Chosen later: the static trial has no labelling yet, so the worker labels it first itself.
    session_url = f"/sessions/{without_static['id']}"
    wrong = operator.patch(session_url, json={"static_capture_id": by_name["static.c3d"]["id"]})
    assert wrong.status_code == 422 and "static_capture_id" in wrong.json()["detail"]
    changed = operator.patch(session_url, json={"static_capture_id": others["static.c3d"]["id"]})
    assert changed.status_code == 200 and changed.json()["static_capture_id"] == others["static.c3d"]["id"]
    assert operator.get(f"/captures/{others['static.c3d']['id']}").json()["static"]
    assert operator.get(f"/captures/{others['static.c3d']['id']}").json()["state"] == "pending"
    assert operator.post(f"/captures/{others['run2.c3d']['id']}/relabel", json={}).status_code == 202
    report, again = labelled(operator, wait_for, others["run2.c3d"]["id"], model, captures)
    assert report["calibration"]["source"] == "static trial" and report["calibration"]["file"] == "static.c3d"
    assert again == scores["run2.c3d", "with"], "the same static trial, labelled here or by its own job"
    cleared = operator.patch(session_url, json={"static_capture_id": None})
    assert cleared.json()["static_capture_id"] is None
    assert not any(c["static"] for c in cleared.json()["captures"])
    assert api("reader").patch(session_url, json={"static_capture_id": None}).status_code == 403
