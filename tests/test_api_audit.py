"""The training audit over HTTP, on SQLite and PostgreSQL: training audits its trials, a trial
with an unresolved finding trains only with force, the manifest records the findings, and a
dismissed finding is resolved."""
from __future__ import annotations

from autolabel import read_trial, trial_bytes
from tests.test_api import finished
from tests.test_audit import WALKING, swapped

SWAP = ("R_FAL", "R_TAM", 40, 110)
QUICK = {"params": {"epochs": 1, "seed": 0}, "cross_validate": False}


def test_findings_refuse_training_until_forced_or_dismissed(database_url, api, worker_pool, wait_for, data):
    admin, operator, reader = api("admin"), api("operator"), api("reader")
    folder = data / "schreiber2019-walking"
    trials = [read_trial(folder / name) for name in WALKING]
    trials[0] = swapped(trials[0], *SWAP, "2014001_C4_05_swapped.c3d")
    ms = admin.post("/marker-sets", json={"name": "walking", "labels": trials[1].labels, "vertical_axis": "z"}).json()
    base = f"/marker-sets/{ms['id']}"
    files = [("files", (name.split("/")[1] if i else trials[0].name, trial_bytes(t, "c3d"), "application/octet-stream"))
             for i, (name, t) in enumerate(zip(WALKING, trials))]
    uploaded = operator.post(f"{base}/trials", files=files, data={"subjects": [n.split("/")[0] for n in WALKING]})
    assert uploaded.status_code == 201, uploaded.text
    bad = uploaded.json()[0]["id"]
    pool = worker_pool(database_url, 1)

    # training audits its trials first: unknown findings stop it, and are kept
    first = operator.post(f"{base}/models", json=QUICK).json()
    refused = wait_for(lambda: finished(reader, first["id"]), 120, interval=0.5, what="the training's audit")
    assert refused["state"] == "failed" and "R_FAL and R_TAM look swapped in frames 40-110" in refused["error"]
    (finding,) = reader.get(f"{base}/findings").json()["items"]
    assert {k: finding[k] for k in ("trial_id", "file_name", "labels", "start", "stop", "state", "job_id")} == {
        "trial_id": bad, "file_name": "2014001_C4_05_swapped.c3d", "labels": ["R_FAL", "R_TAM"], "start": 40,
        "stop": 110, "state": "unresolved", "job_id": first["id"]}

    conflict = operator.post(f"{base}/models", json=QUICK)
    assert conflict.status_code == 409
    assert f"trial {bad} (2014001_C4_05_swapped.c3d): finding {finding['id']}, R_FAL and R_TAM" in conflict.json()["detail"]
    forced = operator.post(f"{base}/models", json={**QUICK, "force": True})
    assert forced.status_code == 202, forced.text
    trained = wait_for(lambda: finished(reader, forced.json()["id"]), 300, interval=0.5, what="forced training")
    assert trained["state"] == "succeeded", trained["errors"]
    (version,) = reader.get(f"{base}/models").json()["items"]
    recorded = {entry["trial_id"]: entry["findings"] for entry in version["dataset"]}
    assert recorded.pop(bad) == [{"id": finding["id"], "labels": ["R_FAL", "R_TAM"], "start": 40, "stop": 110,
                                  "evidence": finding["evidence"], "state": "unresolved"}]
    assert list(recorded.values()) == [[], [], []]

    # dismissal resolves it; an audit of all the trials finds it again but keeps it dismissed
    assert operator.post(f"{base}/findings/{finding['id']}/dismiss", json={"reason": ""}).status_code == 422
    assert reader.post(f"{base}/findings/{finding['id']}/dismiss", json={"reason": "fine"}).status_code == 403
    dismissed = operator.post(f"{base}/findings/{finding['id']}/dismiss", json={"reason": "checked: right"})
    assert (dismissed.json()["state"], dismissed.json()["dismissed_by"]) == ("dismissed", "test operator")
    assert operator.post(f"{base}/findings/{finding['id']}/dismiss", json={"reason": "again"}).status_code == 409
    assert operator.post(f"{base}/findings/999/dismiss", json={"reason": "x"}).status_code == 404
    audit = operator.post(f"{base}/audit")
    assert audit.status_code == 202, audit.text
    audited = wait_for(lambda: finished(reader, audit.json()["id"]), 120, interval=0.5, what="the audit")
    assert (audited["state"], audited["result"]) == ("succeeded", {"trials": 4, "findings": 1})
    assert reader.get(f"{base}/findings", params={"state": "unresolved"}).json()["total"] == 0
    assert [f["state"] for f in reader.get(f"{base}/findings").json()["items"]] == ["dismissed"]
    again = operator.post(f"{base}/models", json=QUICK)
    assert again.status_code == 202, again.text
    assert operator.post(f"/jobs/{again.json()['id']}/cancel").status_code == 200
    assert pool.stop() == 0
