// The capture page: marker-count plot, 3-D playback, timeline of gaps, download.
import { download, get } from "./api.js";
import { h } from "./dom.js";
import { Playback } from "./playback.js";

const SPEEDS = [0.1, 0.25, 0.5, 1, 2];

export async function capturePage(view, id) {
  const capture = await get(`/captures/${id}`);
  view.append(h("h1", {}, `Capture ${capture.file_name}`),
    h("p", {}, `${capture.frames} frames at ${capture.rate} Hz, ${capture.state}`,
      capture.result ? `, labelled by model version ${capture.result.version}. ` : ". ",
      h("a", { href: `#/sessions/${capture.session_id}` }, "Back to the session")));
  if (capture.state !== "labelled") return;
  const session = await get(`/sessions/${capture.session_id}`);
  const [report, trajectories, set] = await Promise.all([get(`/captures/${id}/report`),
    get(`/captures/${id}/trajectories`), get(`/marker-sets/${session.marker_set_id}`)]);
  const stem = capture.file_name.replace(/\.[^.]*$/, "");

  // A section without a seed (too few points for the network) has seed null.
  const seeds = report.sections.map((s) => s.seed).filter((seed) => seed !== null);
  const plot = h("canvas", { id: "plot", role: "img", "aria-label":
    `Visible points per frame, ${report.sections.length} sections; seed frames ${seeds.join(", ")}` });
  const scene = h("canvas", { id: "scene", role: "img", "aria-label": "3-D playback of the labelled markers" });
  const timeline = h("div", { class: "timeline", id: "timeline" });
  const frame = h("input", { id: "frame", type: "range", min: 0, max: report.frames - 1, value: 0 });
  const frameText = h("output", { for: "frame", id: "frame-text" }, "frame 0");
  const play = h("button", { type: "button", id: "play" }, "Play");
  const speed = h("select", { id: "speed" }, SPEEDS.map((s) => h("option", { value: s, selected: s === 1 }, `${s}×`)));
  view.append(
    h("p", {}, h("button", { type: "button", id: "download",
      onclick: () => download(`/captures/${id}/labelled.c3d`, `${stem}.labelled.c3d`) }, "Download labelled C3D")),
    h("h2", {}, "Marker count"), plot,
    h("h2", {}, "Playback"), scene,
    h("p", { class: "muted" }, "Blue: measured samples; orange: filled ones. The view follows the subject."),
    h("div", { class: "controls" }, play,
      h("label", { for: "frame" }, "Frame"), frame, frameText,
      h("label", { for: "speed" }, "Speed"), speed),
    h("h2", {}, "Timeline"), legend(), timeline);

  const cursors = drawTimeline(timeline, report, set.labels);
  const show = (f) => {
    frame.value = f;
    frameText.textContent = `frame ${f} (${(f / report.rate).toFixed(2)} s)`;
    drawPlot(plot, report, f);
    cursors.forEach((c) => { c.style.left = `${(100 * f) / report.frames}%`; });
  };
  const playback = new Playback(scene, trajectories, set.links, report, show);
  frame.addEventListener("input", () => playback.seek(Number(frame.value)));
  play.addEventListener("click", () => { play.textContent = playback.toggle() ? "Pause" : "Play"; });
  speed.addEventListener("change", () => { playback.speed = Number(speed.value); });
  timeline.addEventListener("click", (event) => {
    const bar = event.target.closest(".bar");
    if (bar) {
      const box = bar.getBoundingClientRect();
      playback.seek(Math.floor(((event.clientX - box.left) / box.width) * report.frames));
    }
  });
  playback.seek(seeds[0] ?? 0);
}

function legend() {
  return h("p", { class: "legend" },
    h("span", { style: "background:#b3261e" }), "gap left",
    h("span", { style: "background:#e37400" }), "gap filled",
    h("span", { style: "background:#7b1fa2" }), "worth a look (low confidence or far from the estimate)");
}

/** One bar per marker with its gaps left and filled, and a first bar of doubtful frames. */
function drawTimeline(timeline, report, labels) {
  const span = (cls, start, stop, title) => h("span", {
    class: cls, "data-start": start, "data-stop": stop, title,
    style: `left:${(100 * start) / report.frames}%;width:${Math.max(0.2, (100 * (stop - start)) / report.frames)}%`,
  });
  const row = (name, spans, summary) => h("div", { class: "track", "data-marker": name },
    h("span", {}, name), h("div", { class: "bar", role: "img", "aria-label": `${name}: ${summary}` },
      spans, h("span", { class: "cursor" })));
  const doubtful = report.doubtful_frames;
  timeline.append(row("review", doubtful.map(([a, b]) => span("doubtful", a, b, `frames ${a}–${b - 1}: worth a look`)),
    `${doubtful.length} ranges worth a look`));
  for (const name of labels) {
    const marker = report.markers[name];
    timeline.append(row(name, [
      ...marker.gaps_filled.map(([a, b, how]) => span("filled", a, b, `${name} frames ${a}–${b - 1}: filled (${how})`)),
      ...marker.gaps_left.map(([a, b]) => span("gap", a, b, `${name} frames ${a}–${b - 1}: no value`)),
    ], `${marker.gaps_left.length} gaps left, ${marker.gaps_filled.length} filled, ${(100 * marker.labelled).toFixed(1)}% labelled`));
  }
  return [...timeline.querySelectorAll(".cursor")];
}

/** The visible points per frame, the sections shaded in turn, the seed frames in red, the cursor. */
function drawPlot(canvas, report, current) {
  const ratio = window.devicePixelRatio || 1;
  const width = (canvas.width = canvas.clientWidth * ratio);
  const height = (canvas.height = canvas.clientHeight * ratio);
  const g = canvas.getContext("2d");
  const counts = report.point_counts;
  const top = Math.max(...counts, 1);
  const bottom = Math.max(0, Math.min(...counts) - 2);
  const pad = { left: 40 * ratio, right: 10 * ratio, top: 10 * ratio, bottom: 24 * ratio };
  const x = (f) => pad.left + (f / Math.max(1, counts.length - 1)) * (width - pad.left - pad.right);
  const y = (n) => height - pad.bottom - ((n - bottom) / (top - bottom)) * (height - pad.top - pad.bottom);
  g.fillStyle = "#fff";
  g.fillRect(0, 0, width, height);
  report.sections.forEach((s, i) => {
    g.fillStyle = i % 2 ? "#e6e6e6" : "#f7f7f7";
    g.fillRect(x(s.start), pad.top, x(s.stop) - x(s.start), height - pad.top - pad.bottom);
  });
  g.lineWidth = ratio;
  g.strokeStyle = "#c62828";
  for (const s of report.sections.filter((section) => section.seed !== null)) {
    g.beginPath();
    g.moveTo(x(s.seed), pad.top);
    g.lineTo(x(s.seed), height - pad.bottom);
    g.stroke();
  }
  g.strokeStyle = "#111";
  g.beginPath();
  counts.forEach((n, f) => (f ? g.lineTo(x(f), y(n)) : g.moveTo(x(f), y(n))));
  g.stroke();
  g.strokeStyle = "#0b57d0";
  g.lineWidth = 2 * ratio;
  g.beginPath();
  g.moveTo(x(current), pad.top);
  g.lineTo(x(current), height - pad.bottom);
  g.stroke();
  g.fillStyle = "#111";
  g.font = `${11 * ratio}px system-ui, sans-serif`;
  g.fillText(String(top), 4 * ratio, y(top) + 10 * ratio);
  g.fillText(String(bottom), 4 * ratio, y(bottom));
  g.fillText("frame 0", pad.left, height - 6 * ratio);
  g.textAlign = "right";
  g.fillText(`${counts.length - 1}   (red: seed frames, shading: sections)`, width - pad.right, height - 6 * ratio);
}
