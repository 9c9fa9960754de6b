"""The label editor in headless Chromium: a capture labelled by a model trained here gets a known
swap (a correction through the API); the browser steps through the review ranges, chooses the
marker, swaps it back, undoes and restores, accepts; the downloaded C3D carries the truth."""
from __future__ import annotations

import json
import os
import subprocess

import httpx
import numpy as np
import pytest

from autolabel import read_trial, write_trial
from autolabel.simulate import simulate_capture
from test_ui import CHROMIUM, LINKS, ROOT, _finished, _need_browser

PAIRS = [("LASI", "RASI"), ("LTH1", "RTH1"), ("LCAL", "RCAL"), ("LTOE", "RTOE"), ("LACR", "RACR")]
SPAN = 40  # frames of the known swap

EDITOR_SCRIPT = r"""
const { chromium } = require("playwright-core");
const env = process.env;
const [A, B, START, STOP] = [env.SWAP_A, env.SWAP_B, Number(env.SWAP_START), Number(env.SWAP_STOP)];
const step = (what) => console.error(`[browser] ${what}`);

(async () => {
  const context = await chromium.launchPersistentContext(env.PROFILE, {
    executablePath: env.CHROMIUM, headless: true, viewport: { width: 1400, height: 1000 },
    args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"],
  });
  const page = context.pages()[0] || await context.newPage();
  const problems = [];
  page.on("pageerror", (error) => problems.push(String(error)));
  page.setDefaultTimeout(30000);
  const shown = {};
  const text = (selector) => page.locator(selector).textContent();
  const value = (selector) => page.locator(selector).inputValue();
  const spans = (marker, cls) => page.locator(`#timeline .track[data-marker="${marker}"] .${cls}`)
    .evaluateAll((found) => found.map((s) => [Number(s.dataset.start), Number(s.dataset.stop)]));
  const revision = (n) => page.locator("#revision", { hasText: `Revision ${n} ` }).waitFor();
  const drawn = () => page.evaluate(() => {
    const canvas = document.getElementById("graphs");
    const pixels = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let coloured = 0; // the x, y and z lines: red, green and blue
    for (let i = 0; i < pixels.length; i += 4) if (Math.max(pixels[i], pixels[i + 1], pixels[i + 2]) - Math.min(pixels[i], pixels[i + 1], pixels[i + 2]) > 80) coloured += 1;
    return coloured;
  });
  try {
    step("1. sign in and open the capture");
    await page.goto(env.BASE_URL);
    await page.getByLabel("API key").fill(env.API_KEY);
    await page.getByRole("button", { name: "Sign in" }).click();
    await page.getByRole("heading", { name: "Marker sets" }).waitFor();
    await page.goto(`${env.BASE_URL}/#/captures/${env.CAPTURE_ID}`);
    await revision(2);
    shown.graphsBefore = await drawn();
    shown.keys = await page.locator(".keys").innerText();

    step("2. step through the ranges worth a look");
    shown.startFrame = Number(await value("#frame"));
    await page.keyboard.press("n");
    await page.keyboard.press("n");
    shown.next = [Number(await value("#frame")), Number(await value("#range-first")), Number(await value("#range-last"))];
    await page.keyboard.press("p");
    shown.previous = [Number(await value("#frame")), Number(await value("#range-first")), Number(await value("#range-last"))];
    await page.keyboard.press("ArrowRight");
    await page.keyboard.press("i");
    await page.keyboard.press("Shift+ArrowRight");
    await page.keyboard.press("o");
    shown.keyed = [Number(await value("#frame")), Number(await value("#range-first")), Number(await value("#range-last"))];

    step("3. choose a marker on the timeline, then another in the 3-D view");
    await page.locator("#frame").fill(String(START + 5));
    await page.locator(`#timeline .track[data-marker="${A}"] .name`).click();
    shown.chosenRow = await text("#chosen");
    shown.tag = await text("#scene-tag");
    shown.graphs = await drawn();
    const spot = await page.evaluate(() => {
      const tag = document.getElementById("scene-tag");
      return { x: parseFloat(tag.style.left), y: parseFloat(tag.style.top) };
    });
    await page.locator(`#timeline .track[data-marker="${B}"] .name`).click();
    shown.chosenSecond = await text("#chosen");
    await page.locator("#scene").scrollIntoViewIfNeeded();
    const box = await page.locator("#scene").boundingBox();
    await page.mouse.click(box.x + spot.x, box.y + spot.y);
    shown.chosenPicked = await text("#chosen");

    step("4. a correction the API refuses shows its message");
    await page.locator(`#timeline .track[data-marker="${A}"] .name`).click();
    await page.getByRole("button", { name: "No frames" }).click();
    await page.getByRole("button", { name: "Unlabel" }).click();
    shown.noFrames = await text("#message");
    await page.locator("#range-first").fill("0");
    await page.locator("#range-last").fill("999999");
    await page.locator("#range-last").press("Tab");
    await page.getByRole("button", { name: "Unlabel" }).click();
    await page.waitForFunction((before) => ![before, "Sending…"].includes(document.getElementById("message").textContent), shown.noFrames);
    shown.refused = await text("#message");
    shown.refusedClass = await page.locator("#message").getAttribute("class");

    step("5. swap the two markers back over the swapped frames");
    await page.locator("#range-first").fill(String(START));
    await page.locator("#range-last").fill(String(STOP - 1));
    await page.locator("#range-last").press("Tab");
    await page.locator("#swap-with").selectOption(B);
    await page.locator("#reason").fill(`${A} and ${B} were swapped`);
    await page.getByRole("button", { name: "Swap" }).click();
    await revision(3);
    shown.saved = await text("#message");
    shown.chosenAfter = await text("#chosen");
    shown.rangeAfter = [Number(await value("#range-first")), Number(await value("#range-last"))];

    step("6. unlabel ten frames of the marker, then assign the new point back to it");
    const points = () => page.locator("#unlabelled .track").evaluateAll((rows) => rows.map((r) => r.dataset.marker));
    const before = await points();
    await page.locator("#range-last").fill(String(START + 9));
    await page.locator("#range-last").press("Tab");
    await page.getByRole("button", { name: "Unlabel" }).click();
    await revision(4);
    shown.gapsUnlabelled = await spans(A, "gap");
    const made = (await points()).filter((name) => !before.includes(name));
    shown.newPoints = made;
    await page.locator(`#unlabelled .track[data-marker="${made[0]}"] .name`).click();
    await page.locator("#assign-to").selectOption(A);
    await page.locator("#edit-assign").focus();
    await page.keyboard.press("a");
    await revision(5);
    shown.gapsAssigned = await spans(A, "gap");
    shown.pointsAssigned = await points();

    step("7. remove a fill, undo it, restore the fix");
    await page.locator(`#timeline .track[data-marker="${env.FILL_LABEL}"] .name`).click();
    await page.locator("#range-first").fill(env.FILL_START);
    await page.locator("#range-last").fill(String(Number(env.FILL_STOP) - 1));
    await page.locator("#range-last").press("Tab");
    await page.keyboard.press("r");
    await revision(6);
    shown.fillRemoved = [await spans(env.FILL_LABEL, "gap"), await spans(env.FILL_LABEL, "filled")];
    await page.keyboard.press("z");
    await revision(7);
    shown.fillBack = [await spans(env.FILL_LABEL, "gap"), await spans(env.FILL_LABEL, "filled")];
    await page.getByRole("button", { name: "Restore revision 3", exact: true }).click();
    await revision(8);

    step("8. accept");
    await page.getByRole("button", { name: "Accept" }).click();
    await page.locator("#review-state", { hasText: "accepted" }).waitFor();
    shown.review = await text("#review-state");
    shown.history = await page.locator("#revisions tbody tr").allInnerTexts();
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true });
    console.log(JSON.stringify({ ...shown, problems }));
  } catch (error) {
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true }).catch(() => {});
    const message = await page.locator("#message").textContent().catch(() => "");
    console.error(`[browser] failed: ${error.stack}\nthe page's message: ${message}\npage errors: ${problems.join("\n")}`);
    process.exitCode = 1;
  } finally {
    await context.close();
  }
})();
"""


def _points(client: httpx.Client, capture_id: int, labels: list[str],
            revision: int | None = None) -> np.ndarray:
    """The `[F, M, 3]` positions of `labels` in the capture's labelled C3D (of `revision`)."""
    query = "" if revision is None else f"?revision={revision}"
    response = client.get(f"/captures/{capture_id}/labelled.c3d{query}")
    assert response.status_code == 200, response.text
    return read_trial("labelled.c3d", response.content, markers=labels).points


def _known_swap(labelled: np.ndarray, truth: np.ndarray, labels: list[str]) -> tuple[str, str, int, int]:
    """A left/right pair and SPAN frames where the labeller put both markers where the truth has
    them, in every frame: the swap made there is the only error."""
    for a, b in PAIRS:
        i, j = labels.index(a), labels.index(b)
        right = np.all(np.abs(labelled[:, [i, j]] - truth[:, [i, j]]) < 0.5, axis=(1, 2))
        for start in range(SPAN, len(right) - 2 * SPAN, SPAN // 2):
            if right[start:start + SPAN].all():
                return a, b, start, start + SPAN
    pytest.fail("the labeller got no left/right pair right over 40 frames: no known swap to make")


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_editor_fixes_a_swap_in_a_browser(database_url, start_api_server, worker_pool, api_keys,
                                              wait_for, data, tmp_path):
    _need_browser()
    running = data / "hamner2013-running"
    server = start_api_server(database_url)
    worker_pool(database_url, 1)
    admin = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                         headers={"Authorization": f"Bearer {api_keys['admin']}"})
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    marker_set = admin.post("/marker-sets", json={"name": "running", "labels": labels,
                                                  "vertical_axis": "y", "links": LINKS}).json()
    files = [("files", (f"{s}.trc", (running / s / "Run_3.trc").read_bytes(), "text/plain"))
             for s in ("subject01", "subject02")]
    assert admin.post(f"/marker-sets/{marker_set['id']}/trials", files=files).status_code == 201
    training = admin.post(f"/marker-sets/{marker_set['id']}/models",
                          json={"params": {"epochs": 3, "seed": 1}, "cross_validate": False})
    trained = wait_for(lambda: _finished(admin, training.json()["id"]), 150, interval=0.5, what="training")
    assert trained["state"] == "succeeded", trained["errors"]

    capture, truth = simulate_capture(read_trial(running / "subject08" / "Run_3.trc"), labels,
                                      occlusion_rate=0.3, occlusion_max=0.2, ghost_rate=0.05, seed=5)
    write_trial(tmp_path / "capture.c3d", capture)
    upload = admin.post(f"/marker-sets/{marker_set['id']}/sessions", data={"name": "editor"},
                        files=[("files", ("capture.c3d", (tmp_path / "capture.c3d").read_bytes()))])
    assert upload.status_code == 201, upload.text
    capture_id = upload.json()["captures"][0]["id"]
    job = wait_for(lambda: _finished(admin, upload.json()["captures"][0]["job"]["id"]), 150,
                   interval=0.5, what="labelling")
    assert job["state"] == "succeeded", job

    labelled = _points(admin, capture_id, labels)
    a, b, start, stop = _known_swap(labelled, truth, labels)
    i, j = labels.index(a), labels.index(b)
    made = admin.post(f"/captures/{capture_id}/corrections", json={
        "reason": "set-up: a known swap", "edits": [{"op": "swap", "labels": [a, b], "start": start, "stop": stop}]})
    assert made.status_code == 201, made.text
    swapped = _points(admin, capture_id, labels)
    assert np.allclose(swapped[start:stop, i], truth[start:stop, j], atol=0.5), "the swap is made"
    report = admin.get(f"/captures/{capture_id}/report").json()
    fill_label, (fill_start, fill_stop, _) = next(
        (name, marker["gaps_filled"][0]) for name, marker in report["markers"].items()
        if marker["gaps_filled"] and name not in (a, b))

    screenshot = tmp_path / "editor.png"
    env = {**os.environ, "NODE_PATH": str(ROOT / "node_modules"), "CHROMIUM": CHROMIUM,
           "PROFILE": str(tmp_path / "chromium-profile"), "BASE_URL": server.url,
           "API_KEY": api_keys["operator"], "CAPTURE_ID": str(capture_id), "SCREENSHOT": str(screenshot),
           "SWAP_A": a, "SWAP_B": b, "SWAP_START": str(start), "SWAP_STOP": str(stop),
           "FILL_LABEL": fill_label, "FILL_START": str(fill_start), "FILL_STOP": str(fill_stop)}
    (tmp_path / "editor.cjs").write_text(EDITOR_SCRIPT)
    browser = subprocess.run(["node", str(tmp_path / "editor.cjs")], env=env, capture_output=True,
                             text=True, timeout=240)
    print(f"screenshot of the editor: {screenshot}")
    assert browser.returncode == 0, browser.stderr
    shown = json.loads(browser.stdout)
    assert shown["problems"] == [], "no script errors on the page"

    assert "next / previous range worth a look" in shown["keys"] and "[object" not in shown["keys"], \
        "the shortcuts are listed"
    # Stepping: N twice, then P, land on the review ranges after the first shown frame.
    later = [r for r in report["doubtful_frames"] if r[0] > shown["startFrame"]]
    assert len(later) >= 2, "the capture has ranges worth a look"
    assert shown["next"] == [later[1][0], later[1][0], later[1][1] - 1]
    assert shown["previous"] == [later[0][0], later[0][0], later[0][1] - 1]
    f = later[0][0]
    assert shown["keyed"] == [f + 11, f + 1, f + 11], "arrows move the frame, I and O set the frames"
    # Choosing: the row and the 3-D point both choose a marker; its label and graphs show.
    assert (shown["chosenRow"], shown["tag"], shown["chosenSecond"], shown["chosenPicked"]) == (a, a, b, a)
    assert shown["graphsBefore"] == 0 and shown["graphs"] > 500, "the x/y/z graphs are drawn once chosen"
    # Errors: the editor's own, and the API's problem, shown as they are.
    assert "Choose the frames first" in shown["noFrames"]
    assert "(unlabel)" in shown["refused"] and "1000000" in shown["refused"], shown["refused"]
    assert shown["refusedClass"] == "error"
    assert shown["saved"] == f"Revision 3 saved: {a} and {b} were swapped."
    assert shown["chosenAfter"] == a and shown["rangeAfter"] == [start, stop - 1], "the view keeps its choice"
    # Unlabel makes a new point, assigning it back leaves no gap and no point; remove-fill and undo.
    def covers(gaps: list[list[int]]) -> bool:
        return any(g0 <= start and start + 10 <= g1 for g0, g1 in gaps)

    assert covers(shown["gapsUnlabelled"]) and not covers(shown["gapsAssigned"])
    assert len(shown["newPoints"]) == 1 and shown["newPoints"][0] not in shown["pointsAssigned"]
    fill = [fill_start, fill_stop]
    assert fill in shown["fillRemoved"][0] and fill not in shown["fillRemoved"][1], "remove-fill leaves a gap"
    assert fill not in shown["fillBack"][0] and fill in shown["fillBack"][1], "undo brings the fill back"
    assert shown["review"] == "Review: accepted by test operator"
    assert len(shown["history"]) == 8 and "Restore revision 1" in shown["history"][0]

    revisions = admin.get(f"/captures/{capture_id}/revisions").json()
    assert [r["number"] for r in revisions] == list(range(1, 9)), "the refused edit made no revision"
    fix = revisions[2]
    assert (fix["author"], fix["reason"]) == ("test operator", f"{a} and {b} were swapped")
    assert [r["edits"] for r in revisions[2:6]] == [
        [{"op": "swap", "labels": [a, b], "start": start, "stop": stop}],
        [{"op": "unlabel", "label": a, "start": start, "stop": start + 10}],
        [{"op": "assign", "point": shown["newPoints"][0], "label": a, "start": start, "stop": start + 10}],
        [{"op": "remove-fill", "label": fill_label, "start": fill_start, "stop": fill_stop}]]
    assert [(r["parent"], r["edits"]) for r in revisions[6:]] == [(5, []), (3, [])], "undo and restore"
    assert admin.get(f"/captures/{capture_id}").json()["review"]["state"] == "accepted"
    assert np.array_equal(_points(admin, capture_id, labels, revision=5),
                          _points(admin, capture_id, labels, revision=3), equal_nan=True), "unlabel, assign back"

    corrected = _points(admin, capture_id, labels)
    assert np.array_equal(corrected, labelled, equal_nan=True), "the swap is undone, nothing else moved"
    assert np.allclose(corrected[start:stop, [i, j]], truth[start:stop, [i, j]], atol=0.5), \
        "the downloaded C3D has the true labels where the swap was"
