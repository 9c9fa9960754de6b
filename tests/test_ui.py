"""The web UI: served by the app, and driven end to end in headless Chromium (playwright-core
from npm, run by node) against a real server and a real worker."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import httpx
import pytest

from autolabel import read_trial, write_trial
from autolabel.simulate import simulate_capture

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("AUTOLABEL_TEST_CHROMIUM", "/usr/bin/chromium")
LINKS = [["LASI", "RASI"], ["RASI", "RPSI"], ["RPSI", "LPSI"], ["LPSI", "LASI"], ["C7", "CLAV"],
         ["LACR", "RACR"], ["RASI", "RTH1"], ["RTH1", "RTB1"], ["RTB1", "RCAL"], ["RCAL", "RTOE"],
         ["LASI", "LTH1"], ["LTH1", "LTB1"], ["LTB1", "LCAL"], ["LCAL", "LTOE"], ["RACR", "RLEL"],
         ["RLEL", "RFAradius"], ["LACR", "LLEL"], ["LLEL", "LFAradius"], ["C7", "RPSI"],
         ["C7", "LPSI"], ["CLAV", "LACR"], ["CLAV", "RACR"], ["LACR", "LASI"], ["RACR", "RASI"]]

# Sign in, upload a broken file (refused, with its message) and then the capture by drag and
# drop, follow the job to the end, open the capture page, read back what it drew.
BROWSER_SCRIPT = r"""
const { chromium } = require("playwright-core");
const fs = require("fs");
const env = process.env;
const step = (what) => console.error(`[browser] ${what}`);

async function drop(page, name, base64) {
  await page.evaluate(([name, base64]) => {
    const bytes = Uint8Array.from(atob(base64), (c) => c.charCodeAt(0));
    const transfer = new DataTransfer();
    transfer.items.add(new File([bytes], name));
    const zone = document.getElementById("drop-zone");
    for (const type of ["dragover", "drop"]) {
      zone.dispatchEvent(new DragEvent(type, { dataTransfer: transfer, bubbles: true, cancelable: true }));
    }
  }, [name, base64]);
}

(async () => {
  const context = await chromium.launchPersistentContext(env.PROFILE, {
    executablePath: env.CHROMIUM, headless: true, viewport: { width: 1280, height: 1000 },
    args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"],
  });
  const page = context.pages()[0] || await context.newPage();
  const problems = [];
  page.on("pageerror", (error) => problems.push(String(error)));
  page.setDefaultTimeout(30000);
  try {
    step("1. sign in");
    await page.goto(env.BASE_URL);
    await page.getByLabel("API key").fill("al_not-a-key");
    await page.getByRole("button", { name: "Sign in" }).click();
    const wrongKey = await page.locator("[role=alert]:not(:empty)").textContent();
    await page.getByLabel("API key").fill(env.API_KEY);
    await page.getByRole("button", { name: "Sign in" }).click();
    await page.getByRole("heading", { name: "Marker sets" }).waitFor();

    step("2. upload a session");
    await page.getByRole("link", { name: env.MARKER_SET }).click();
    await page.getByLabel("Session name").fill("browser session");
    await drop(page, "broken.c3d", Buffer.alloc(600).toString("base64"));
    await page.getByRole("button", { name: "Upload" }).click();
    const refusal = await page.locator('li[data-file="broken.c3d"] .error').textContent();
    await page.getByRole("button", { name: "Clear" }).click();
    await drop(page, "capture.c3d", fs.readFileSync(env.CAPTURE).toString("base64"));
    await page.getByRole("button", { name: "Upload" }).click();
    await page.waitForURL(/#\/sessions\/\d+$/);

    step("3. watch the job finish");
    const open = page.getByRole("link", { name: "Open capture.c3d" });
    await open.waitFor({ timeout: 150000 });
    const progress = await page.locator("progress").first().getAttribute("value");

    step("4. open the capture page");
    await open.click();
    await page.locator("#timeline .track").first().waitFor();
    await page.waitForTimeout(300);

    step("5. read back the plot and the timeline");
    const result = await page.evaluate(() => {
      const plot = document.getElementById("plot");
      const pixels = plot.getContext("2d").getImageData(0, 0, plot.width, plot.height).data;
      let drawn = 0;
      for (let i = 0; i < pixels.length; i += 4) if (pixels[i] + pixels[i + 1] + pixels[i + 2] < 600) drawn += 1;
      const spans = (track, cls) => [...track.querySelectorAll(`.${cls}`)].map((s) => [Number(s.dataset.start), Number(s.dataset.stop)]);
      const tracks = {};
      for (const track of document.querySelectorAll("#timeline .track")) {
        tracks[track.dataset.marker] = { gaps: spans(track, "gap"), filled: spans(track, "filled"), doubtful: spans(track, "doubtful") };
      }
      return { drawn, plotPixels: plot.width * plot.height, tracks, webgl: !!document.getElementById("scene"),
               capture: location.hash.split("/").pop() };
    });
    await page.getByRole("button", { name: "Play" }).click();
    await page.waitForTimeout(500);
    await page.getByRole("button", { name: "Pause" }).click();
    result.frameAfterPlay = await page.locator("#frame").inputValue();
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true });

    step("the model page, as an operator");
    await page.goto(`${env.BASE_URL}/#/marker-sets/${env.MARKER_SET_ID}/models`);
    await page.getByRole("heading", { name: "Alias history" }).waitFor();
    const versions = await page.locator("table").first().innerText();
    const moves = await page.getByRole("button", { name: /Make v|Roll back/ }).count();
    console.log(JSON.stringify({ ...result, wrongKey, refusal, progress, versions, moves, problems }));
  } catch (error) {
    await page.screenshot({ path: env.SCREENSHOT, fullPage: true }).catch(() => {});
    console.error(`[browser] failed: ${error.stack}\npage errors: ${problems.join("\n")}`);
    process.exitCode = 1;
  } finally {
    await context.close();
  }
})();
"""


def _finished(client: httpx.Client, job_id: int):
    job = client.get(f"/jobs/{job_id}").json()
    return job if job["state"] in ("succeeded", "failed", "cancelled") else None


def _need_npm() -> None:
    """Fail, not skip, without node and the npm packages: `make test` installs them."""
    if shutil.which("node") is None or not (ROOT / "node_modules" / "playwright-core").is_dir():
        pytest.fail("node or the npm packages are absent: run `npm ci` in the repository root")


def _need_browser() -> None:
    """Fail, not skip, without Debian's chromium: `make test` installs it."""
    if not Path(CHROMIUM).is_file():
        pytest.fail(f"Debian's chromium is absent at {CHROMIUM}: `apt-get install -y chromium` "
                    "(or set AUTOLABEL_TEST_CHROMIUM)")
    _need_npm()


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_page_and_its_modules_are_served(api_server):
    page = httpx.get(f"{api_server.url}/", timeout=10)
    assert page.status_code == 200 and 'src="/static/app.js"' in page.text
    static = ROOT / "service" / "static"
    for path in static.rglob("*.js"):
        response = httpx.get(f"{api_server.url}/static/{path.relative_to(static).as_posix()}", timeout=10)
        assert response.status_code == 200 and "javascript" in response.headers["content-type"], path
        if path.parent.name != "vendor":
            assert "http://" not in path.read_text() and "https://" not in path.read_text(), path
    assert httpx.get(f"{api_server.url}/static/nothing.js", timeout=10).status_code == 404


@pytest.mark.parametrize("database_url", ["sqlite"], indirect=True)
def test_the_capture_page_in_a_browser(database_url, start_api_server, worker_pool, api_keys,
                                       wait_for, data, tmp_path):
    _need_browser()
    running = data / "hamner2013-running"
    server = start_api_server(database_url)
    worker_pool(database_url, 1)
    admin = httpx.Client(base_url=f"{server.url}/api/v1", timeout=60,
                         headers={"Authorization": f"Bearer {api_keys['admin']}"})
    labels = read_trial(running / "subject01" / "Run_3.trc").labels
    response = admin.post("/marker-sets", json={"name": "running", "labels": labels,
                                                "vertical_axis": "y", "links": LINKS})
    assert response.status_code == 201, response.text
    marker_set = response.json()
    files = [("files", (f"{s}.trc", (running / s / "Run_3.trc").read_bytes(), "text/plain"))
             for s in ("subject01", "subject02")]
    assert admin.post(f"/marker-sets/{marker_set['id']}/trials", files=files).status_code == 201
    training = admin.post(f"/marker-sets/{marker_set['id']}/models",
                          json={"params": {"epochs": 3, "seed": 1}, "cross_validate": False})
    assert training.status_code == 202, training.text
    trained = wait_for(lambda: _finished(admin, training.json()["id"]), 150, interval=0.5,
                       what="training")
    assert trained["state"] == "succeeded", trained["errors"]

    capture, _ = simulate_capture(read_trial(running / "subject08" / "Run_3.trc"), labels,
                                  occlusion_rate=0.6, occlusion_max=0.4, seed=3)
    write_trial(tmp_path / "capture.c3d", capture)
    screenshot = tmp_path / "capture-page.png"
    env = {**os.environ, "NODE_PATH": str(ROOT / "node_modules"), "CHROMIUM": CHROMIUM,
           "PROFILE": str(tmp_path / "chromium-profile"), "BASE_URL": server.url,
           "API_KEY": api_keys["operator"], "MARKER_SET": marker_set["name"],
           "MARKER_SET_ID": str(marker_set["id"]),
           "CAPTURE": str(tmp_path / "capture.c3d"), "SCREENSHOT": str(screenshot)}
    (tmp_path / "browser.cjs").write_text(BROWSER_SCRIPT)
    browser = subprocess.run(["node", str(tmp_path / "browser.cjs")], env=env, capture_output=True,
                             text=True, timeout=240)
    print(f"screenshot of the capture page: {screenshot}")
    assert browser.returncode == 0, browser.stderr
    shown = json.loads(browser.stdout)

    assert shown["problems"] == [], "no script errors on the pages"
    assert "unknown or revoked API key" in shown["wrongKey"]
    assert "broken.c3d" in shown["refusal"], "a refused file shows the server's message"
    assert shown["progress"] == "100"
    assert shown["drawn"] > 0.01 * shown["plotPixels"], "the marker-count plot is drawn"
    assert shown["webgl"], "the 3-D view got a WebGL context"
    assert int(shown["frameAfterPlay"]) > 0, "playing moves the frame"
    assert "v1" in shown["versions"] and "production" in shown["versions"]
    assert shown["moves"] == 0, "only admins get promote and rollback buttons"

    report = admin.get(f"/captures/{shown['capture']}/report").json()
    tracks = shown["tracks"]
    assert tracks.pop("review")["doubtful"] == report["doubtful_frames"]
    assert list(tracks) == labels
    for name, track in tracks.items():
        marker = report["markers"][name]
        assert track["gaps"] == marker["gaps_left"], name
        assert track["filled"] == [[a, b] for a, b, _ in marker["gaps_filled"]], name
    assert sum(len(t["gaps"]) + len(t["filled"]) for t in tracks.values()) >= 5, "the capture has gaps"

    trajectories = admin.get(f"/captures/{shown['capture']}/trajectories").json()
    assert (trajectories["labels"], trajectories["frames"]) == (labels, report["frames"])
    positions = trajectories["positions"]
    for m, name in enumerate(labels):
        for start, stop in report["markers"][name]["gaps_left"]:
            assert all(positions[f][m] is None for f in range(start, stop)), name
        for start, stop, _ in report["markers"][name]["gaps_filled"]:
            assert all(len(positions[f][m]) == 3 for f in range(start, stop)), name
    assert all(math.isfinite(v) for frame in positions for p in frame if p for v in p)


def test_the_shipped_three_is_the_locked_npm_one():
    _need_npm()
    locked = json.loads((ROOT / "package-lock.json").read_text())["packages"]["node_modules/three"]
    installed = ROOT / "node_modules" / "three"
    assert json.loads((installed / "package.json").read_text())["version"] == locked["version"]
    for name in ("three.module.js", "three.core.js"):
        shipped = ROOT / "service" / "static" / "vendor" / name
        assert shipped.read_bytes() == (installed / "build" / name).read_bytes(), \
            f"copy node_modules/three/build/{name} to {shipped}"
