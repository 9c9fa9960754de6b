"""The training audit over HTTP, on SQLite and PostgreSQL: training audits its trials, a trial
with an unresolved finding trains only with force, the manifest records the findings, and a
dismissed finding is resolved; and the marker set page in headless Chromium."""
from __future__ import annotations

import json
import os
import subprocess

import pytest

from autolabel import read_trial, trial_bytes
from service.blobs import service as blobs
from service.markersets.models import MarkerSet
from service.registry.models import TrialFinding
from service.trials.models import TrainingTrial
from tests.test_api import finished
from tests.test_audit import WALKING, swapped
from tests.test_ui import CHROMIUM, ROOT, _need_browser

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


AUDIT_PAGE = r"""
const { chromium } = require("playwright-core");
const env = process.env;
(async () => {
  const context = await chromium.launchPersistentContext(env.PROFILE, {
    executablePath: env.CHROMIUM, headless: true, args: ["--no-sandbox", "--disable-gpu", "--no-first-run"] });
  const page = context.pages()[0] || await context.newPage();
  const problems = [];
  page.on("pageerror", (error) => problems.push(String(error)));
  page.setDefaultTimeout(30000);
  try {
    await page.goto(env.BASE_URL);
    await page.getByLabel("API key").fill(env.API_KEY);
    await page.getByRole("button", { name: "Sign in" }).click();
    await page.getByRole("link", { name: "walking" }).click();
    await page.getByRole("heading", { name: "Training audit" }).waitFor();
    const before = await page.locator("section table").innerText();
    await page.getByLabel("Reason to dismiss").fill("checked in Nexus");
    await page.getByRole("button", { name: /Dismiss finding/ }).click();
    await page.getByText("dismissed by test operator").waitFor();
    const after = await page.locator("section table").innerText();
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true });
    console.log(JSON.stringify({ before, after, problems }));
  } catch (error) {
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true }).catch(() => {});
    console.error(`failed: ${error.stack}\npage errors: ${problems.join("\n")}`);
    process.exitCode = 1;
  } finally {
    await context.close();
  }
})();
"""


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_marker_set_page_shows_and_dismisses_findings(database_url, start_api_server, api_keys, db, tmp_path):
    _need_browser()
    server = start_api_server(database_url)
    with db.transaction() as session:
        ms = MarkerSet(name="walking", labels=["R_FAL", "R_TAM"])
        session.add(ms)
        session.flush()
        trial = TrainingTrial(marker_set_id=ms.id, blob_sha256=blobs.store_bytes(session, b"t").sha256,
                              file_name="swapped.c3d", subject="2014001", labels=["R_FAL", "R_TAM"], frames=150,
                              rate=100)
        session.add(trial)
        session.flush()
        session.add(TrialFinding(trial_id=trial.id, label_a="R_FAL", label_b="R_TAM", start=40, stop=110,
                                 evidence="R_FAL and R_TAM fit only exchanged"))
    screenshot = tmp_path / "audit.png"
    env = {**os.environ, "NODE_PATH": str(ROOT / "node_modules"), "CHROMIUM": CHROMIUM, "BASE_URL": server.url,
           "PROFILE": str(tmp_path / "profile"), "API_KEY": api_keys["operator"], "SCREENSHOT": str(screenshot)}
    (tmp_path / "audit.cjs").write_text(AUDIT_PAGE)
    browser = subprocess.run(["node", str(tmp_path / "audit.cjs")], env=env, capture_output=True, text=True,
                             timeout=120)
    print(f"screenshot of the marker set page: {screenshot}")
    assert browser.returncode == 0, browser.stderr
    shown = json.loads(browser.stdout)
    assert shown["problems"] == []
    assert all(text in shown["before"] for text in ("swapped.c3d", "R_FAL / R_TAM", "40–110", "unresolved"))
    assert "dismissed by test operator: checked in Nexus" in shown["after"]
