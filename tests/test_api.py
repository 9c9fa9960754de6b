"""The REST API over HTTP: a real uvicorn and real worker processes, on SQLite and PostgreSQL."""
from __future__ import annotations

import httpx
import pytest

from autolabel import read_trial, trial_bytes
from autolabel.simulate import score, simulate_capture

TRAIN_SUBJECTS, RUNS = ("subject01", "subject02", "subject03"), (3, 4)


@pytest.fixture
def running(data):
    return data / "hamner2013-running"


def marker_set(client, labels, name="running") -> dict:
    response = client.post("/marker-sets", json={"name": name, "labels": labels, "vertical_axis": "y"})
    assert response.status_code == 201, response.text
    return response.json()


def trc(path, name=None):
    return ("files", (name or path.name, path.read_bytes(), "text/plain"))


def finished(client, job_id):
    job = client.get(f"/jobs/{job_id}").json()
    return job if job["state"] in ("succeeded", "failed", "cancelled") else None


def test_the_whole_flow(database_url, api, worker_pool, wait_for, running):
    admin, operator, reader = api("admin"), api("operator"), api("reader")
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    ms = marker_set(admin, labels)

    files = [trc(running / s / f"Run_{r}.trc", f"{s}_run{r}.trc") for s in TRAIN_SUBJECTS for r in RUNS]
    subjects = [s for s in TRAIN_SUBJECTS for _ in RUNS]
    response = operator.post(f"/marker-sets/{ms['id']}/trials", files=files, data={"subjects": subjects})
    assert response.status_code == 201, response.text
    trials = response.json()
    assert [t["subject"] for t in trials] == subjects
    assert all(t["labels_missing"] == [] and t["frames"] > 300 for t in trials)
    assert {t["rate"] for t in trials} == {100.0, 120.0}
    again = operator.post(f"/marker-sets/{ms['id']}/trials", files=files[:2]).json()
    assert [t["id"] for t in again] == [t["id"] for t in trials[:2]], "the same file is one trial"
    assert reader.get(f"/marker-sets/{ms['id']}/trials").json()["total"] == 6

    training = operator.post(f"/marker-sets/{ms['id']}/models", json={"params": {"epochs": 40, "seed": 1},
                                                                       "cross_validate": False})
    assert training.status_code == 202, training.text
    pool = worker_pool(database_url, 2)
    trained = wait_for(lambda: finished(reader, training.json()["id"]), 900, interval=1, what="training")
    assert trained["state"] == "succeeded", trained["errors"]
    (version,) = reader.get(f"/marker-sets/{ms['id']}/models").json()["items"]
    assert (version["version"], version["aliases"]) == (1, ["production"])
    assert sorted(d["trial_id"] for d in version["dataset"]) == sorted(t["id"] for t in trials)

    captures, truths = [], {}
    for run in RUNS:
        trial = read_trial(running / "subject08" / f"Run_{run}.trc")
        capture, truths[f"s08_run{run}.c3d"] = simulate_capture(trial, labels, heading=None, seed=run)
        captures.append(("files", (f"s08_run{run}.c3d", trial_bytes(capture, "c3d"), "application/octet-stream")))
    response = operator.post(f"/marker-sets/{ms['id']}/sessions", files=captures,
                             data={"name": "tuesday", "subject": "subject08", "date": "2025-03-04"})
    assert response.status_code == 201, response.text
    session = response.json()
    assert (session["subject"], session["date"], len(session["captures"])) == ("subject08", "2025-03-04", 2)
    assert all(c["job"]["kind"] == "label" and c["state"] in ("queued", "running") for c in session["captures"])

    for capture in session["captures"]:
        job = wait_for(lambda: finished(reader, capture["job"]["id"]), 120, interval=0.5, what="labelling")
        assert job["state"] == "succeeded", job["errors"]
        shown = reader.get(f"/captures/{capture['id']}").json()
        assert shown["state"] == "labelled" and shown["result"]["version"] == 1
        download = reader.get(f"/captures/{capture['id']}/labelled.c3d")
        assert download.status_code == 200
        labelled = read_trial("labelled.c3d", download.content)
        result = score(labelled, truths[capture["file_name"]], labels)
        assert result["correct"] >= 0.999, result
        report = reader.get(f"/captures/{capture['id']}/report").json()
        assert report["frames"] == capture["frames"] and report["sections"]
        plot = reader.get(f"/captures/{capture['id']}/marker-count.png")
        assert plot.headers["content-type"] == "image/png" and plot.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert reader.get("/health").json() | {"free_disk_bytes": None} == {
        "status": "ok", "database": True, "workers": 2, "free_disk_bytes": None, "problem": None}

    # lineage: the labelled capture -> its model version -> the trials and their hashes
    first = reader.get(f"/captures/{session['captures'][0]['id']}").json()
    lineage = reader.get(f"/marker-sets/{ms['id']}/models/{first['result']['version']}").json()
    assert lineage["training_job_id"] == trained["id"]
    assert {(d["trial_id"], d["sha256"]) for d in lineage["dataset"]} == {(t["id"], t["sha256"]) for t in trials}
    relabel = operator.post(f"/captures/{first['id']}/relabel", json={"version": 1})
    assert relabel.status_code == 202 and relabel.json()["payload"]["model_version_id"] == lineage["id"]
    wait_for(lambda: finished(reader, relabel.json()["id"]), 120, interval=0.5, what="relabelling")
    again = reader.get(f"/captures/{first['id']}").json()
    assert again["state"] == "labelled" and again["result"]["id"] != first["result"]["id"]
    assert pool.stop() == 0


def test_bad_uploads_store_nothing(api, running):
    admin, operator = api("admin"), api("operator")
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    ms = marker_set(admin, labels)
    good = trc(running / "subject01" / "Run_3.trc")
    broken = ("files", ("broken.c3d", b"\x00" * 600, "application/octet-stream"))
    response = operator.post(f"/marker-sets/{ms['id']}/trials", files=[good, broken])
    assert response.status_code == 422
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert "broken.c3d" in problem["detail"] and problem["errors"][0]["file"] == "broken.c3d"
    assert operator.get(f"/marker-sets/{ms['id']}/trials").json()["total"] == 0

    other = marker_set(admin, [*labels, "EXTRA1", "EXTRA2"], name="bigger")
    response = operator.post(f"/marker-sets/{other['id']}/trials", files=[good])
    assert response.status_code == 422
    assert response.json()["errors"] == [{"file": "Run_3.trc", "missing": ["EXTRA1", "EXTRA2"]}]
    assert "EXTRA1, EXTRA2" in response.json()["detail"]


def test_sessions_need_a_model_unless_nightly(api, running):
    admin, operator = api("admin"), api("operator")
    ms = marker_set(admin, read_trial(running / "subject01" / "Run_3.trc").labels)
    files = [trc(running / "subject08" / "Run_3.trc")]
    response = operator.post(f"/marker-sets/{ms['id']}/sessions", files=files, data={"name": "s"})
    assert response.status_code == 409 and "no production model" in response.json()["detail"]
    response = operator.post(f"/marker-sets/{ms['id']}/sessions?when=nightly", files=files,
                             data={"name": "s"})
    assert response.status_code == 201, response.text
    (capture,) = response.json()["captures"]
    assert (capture["state"], capture["job"]) == ("pending", None)
    response = operator.get(f"/captures/{capture['id']}/labelled.c3d")
    assert response.status_code == 404 and "pending" in response.json()["detail"]
    assert operator.get("/marker-sets/999999").status_code == 404


def test_jobs_can_be_listed_and_cancelled(api, running):
    admin, operator = api("admin"), api("operator")
    ms = marker_set(admin, read_trial(running / "subject01" / "Run_3.trc").labels)
    operator.post(f"/marker-sets/{ms['id']}/trials", files=[trc(running / "subject01" / "Run_3.trc")])
    job = operator.post(f"/marker-sets/{ms['id']}/models", json={}).json()
    assert operator.get("/jobs", params={"state": "queued", "kind": "train"}).json()["total"] == 1
    assert operator.get("/jobs", params={"state": "running"}).json()["total"] == 0
    cancelled = operator.post(f"/jobs/{job['id']}/cancel")
    assert cancelled.status_code == 200 and cancelled.json()["state"] == "cancelled"
    assert operator.post(f"/jobs/{job['id']}/cancel").status_code == 409
    response = operator.post(f"/marker-sets/{ms['id']}/models", json={"params": {"nonsense": 1}})
    assert response.status_code == 422


def test_every_sample_file_is_accepted_or_gets_a_message(api, data):
    admin, operator = api("admin"), api("operator")
    ms = marker_set(admin, ["A", "B", "C"], name="samples")
    samples = sorted(p for p in (data / "c3d-samples").rglob("*") if p.is_file())
    assert len(samples) > 20
    outcomes = {}
    for path in samples:
        name = path.relative_to(data / "c3d-samples").as_posix().replace("/", "_")
        files = [("files", (name, path.read_bytes(), "application/octet-stream"))]
        response = operator.post(f"/marker-sets/{ms['id']}/sessions?when=nightly", files=files,
                                 data={"name": name})
        outcomes[name] = response.status_code
        assert response.status_code in (201, 422), (name, response.text)
        if response.status_code == 422:
            assert name in response.json()["detail"]
    assert 201 in outcomes.values()


def test_the_upload_limit(database_url, start_api_server, api_keys, running):
    server = start_api_server(database_url, AUTOLABEL_MAX_UPLOAD_BYTES="100000")
    headers = {"Authorization": f"Bearer {api_keys['operator']}"}
    files = [trc(running / "subject01" / "Run_3.trc")]
    response = httpx.post(f"{server.url}/api/v1/marker-sets/1/trials", files=files,
                          headers=headers, timeout=30)
    assert response.status_code == 413 and "100,000 bytes" in response.json()["detail"]


def test_training_parameters_are_the_labellers():
    from autolabel import Labeller
    from service.registry.schemas import TrainParams

    assert set(TrainParams.model_fields) <= set(Labeller().get_params()) - {"markers", "vertical"}
