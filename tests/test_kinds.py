"""Movement kinds in the model registry, over HTTP (a real server and worker, both databases):
training trials keep their kind, a version lists the kinds it was trained on and its
cross-validation scores each kind."""
from __future__ import annotations

import pytest

from autolabel import read_trial


@pytest.fixture(scope="module")
def running(data):
    return data / "hamner2013-running"


def trc(path, name):
    return ("files", (name, path.read_bytes(), "text/plain"))


def test_a_version_lists_the_movement_kinds_it_was_trained_on(database_url, api, worker_pool, wait_for,
                                                               running):
    admin, operator = api("admin"), api("operator")
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    ms = admin.post("/marker-sets", json={"name": "running", "labels": labels, "vertical_axis": "y"}).json()
    trials = f"/marker-sets/{ms['id']}/trials"
    files = [trc(running / "subject01" / "Run_3.trc", "s01_Run_3.trc"),
             trc(running / "subject01" / "static.trc", "s01_static.trc"),
             trc(running / "subject02" / "static.trc", "s02_pose.trc"),
             trc(running / "subject02" / "Run_3.trc", "s02_Run_3.trc")]
    subjects = ["subject01", "subject01", "subject02", "subject02"]

    bad = operator.post(trials, files=files, data={"subjects": subjects, "kinds": ["", "", "skipping"]})
    assert bad.status_code == 422, bad.text
    assert "s02_pose.trc: unknown movement kind 'skipping'" in bad.json()["detail"]
    assert bad.json()["errors"] == [{"file": "s02_pose.trc", "field": "kinds", "value": "skipping"}]
    too_many = operator.post(trials, files=files[:1], data={"kinds": ["running", "static"]})
    assert too_many.status_code == 422 and "2 kinds for 1 files" in too_many.json()["detail"]
    assert operator.get(trials).json()["total"] == 0, "nothing stored"

    response = operator.post(trials, files=files, data={"subjects": subjects, "kinds": ["", "", "static"]})
    assert response.status_code == 201, response.text
    assert [t["kind"] for t in response.json()] == ["running", "static", "static", "running"]

    training = operator.post(f"/marker-sets/{ms['id']}/models", json={"params": {"epochs": 1, "seed": 1},
                                                                       "cross_validate": True})
    assert training.status_code == 202, training.text
    worker_pool(database_url, 1)
    job = wait_for(lambda: (j := operator.get(f"/jobs/{training.json()['id']}").json())["state"]
                   in ("succeeded", "failed") and j, 600, interval=1, what="training")
    assert job["state"] == "succeeded", job["errors"]
    version = operator.get(f"/marker-sets/{ms['id']}/models/1").json()
    assert {d["file_name"]: d["kind"] for d in version["dataset"]} == {
        "s01_Run_3.trc": "running", "s01_static.trc": "static", "s02_pose.trc": "static",
        "s02_Run_3.trc": "running"}
    assert version["kinds"] == {"running": 2, "static": 2}, "and no squat: it never saw one"
    assert operator.get(f"/marker-sets/{ms['id']}/models").json()["items"][0]["kinds"] == version["kinds"]
    per_kind = version["metrics"]["cross_validation"]["kinds"]
    assert set(per_kind) == {"running", "static"}, "s02_pose.trc is scored as the static trial it was uploaded as"
    assert all(0 <= scores["correct"] <= 1 and scores["samples"] > 0 for scores in per_kind.values())
