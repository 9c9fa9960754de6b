// The capture page and label editor: marker-count plot, 3-D playback, the chosen marker's x/y/z
// graphs, corrections, the timeline, the revision history and the review.
import { download, get } from "./api.js";
import { h } from "./dom.js";
import { bindKeys, editTools, historyList, KEYS, reviewTools } from "./editor.js";
import { drawGraphs, frameAt } from "./graphs.js";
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
  const page = new CapturePage(view, capture, await get(`/marker-sets/${session.marker_set_id}`));
  await page.load();
  page.seek(page.data.report.sections.map((s) => s.seed).find((seed) => seed != null) ?? 0);
}

/**
 * The page's state: `data` is the shown revision (`capture`, `report`, `trajectories`,
 * `revisions`), `marker` the chosen label (or `*N` point), `range` the chosen `[start, stop)`
 * frames, `frame` the shown one. The parts read it and call `select`, `seek`, `setRange`, `load`.
 */
class CapturePage {
  constructor(view, capture, set) {
    const id = capture.id;
    Object.assign(this, { id, set, marker: null, range: null, frame: 0, data: null, busy: false });
    this.message = h("p", { id: "message", role: "alert" });
    this.plot = h("canvas", { id: "plot", role: "img" });
    this.scene = h("canvas", { id: "scene", role: "img", "aria-label": "3-D playback of the markers: click a point to choose it" });
    this.tag = h("span", { class: "tag", id: "scene-tag", hidden: true });
    this.graphs = h("canvas", { id: "graphs", role: "img", "aria-label": "x, y and z of the chosen marker against the frame" });
    this.timeline = h("div", { class: "timeline", id: "timeline" });
    this.unlabelled = h("div", { class: "timeline", id: "unlabelled" });
    this.frameInput = h("input", { id: "frame", type: "range", min: 0, value: 0 });
    this.frameText = h("output", { for: "frame", id: "frame-text" }, "frame 0");
    this.chosen = h("output", { id: "chosen" }, "none");
    this.summary = h("p", { id: "revision" });
    this.review = h("div");
    this.history = h("div", { id: "history" });
    const play = h("button", { type: "button", id: "play" }, "Play");
    const speed = h("select", { id: "speed" }, SPEEDS.map((s) => h("option", { value: s, selected: s === 1 }, `${s}×`)));
    this.tools = editTools(this);
    const stem = capture.file_name.replace(/\.[^.]*$/, "");
    view.append(this.summary, this.review,
      h("p", {}, h("button", { type: "button", id: "download",
        onclick: () => download(`/captures/${id}/labelled.c3d`, `${stem}.labelled.c3d`) }, "Download labelled C3D")),
      h("h2", {}, "Marker count"), this.plot,
      h("div", { class: "panels" },
        h("section", {}, h("h2", {}, "Playback"), h("div", { class: "scene" }, this.scene, this.tag),
          h("p", { class: "muted" }, "Blue: measured; orange: filled; grey: unlabelled. Click a point to choose its marker."),
          h("div", { class: "controls" }, play, h("label", { for: "frame" }, "Frame"), this.frameInput, this.frameText,
            h("label", { for: "speed" }, "Speed"), speed)),
        h("section", { "aria-labelledby": "edit-heading" },
          h("h2", { id: "edit-heading" }, "Chosen marker: ", this.chosen), this.graphs, this.tools, this.message)),
      h("details", { class: "keys", open: true }, h("summary", {}, "Keyboard shortcuts"),
        h("dl", {}, KEYS.flatMap(([keys, what]) => [h("dt", {}, keys), h("dd", {}, what)]))),
      h("h2", {}, "Timeline"), legend(), this.timeline,
      h("h3", {}, "Unlabelled points"), this.unlabelled,
      h("h2", {}, "Revisions"), this.history);

    this.playback = new Playback(this.scene, this.tag, set.links, set.vertical_axis, {
      onFrame: (f) => this.showFrame(f), onPick: (label) => this.select(label) });
    this.frameInput.addEventListener("input", () => this.seek(Number(this.frameInput.value)));
    play.addEventListener("click", () => { play.textContent = this.playback.toggle() ? "Pause" : "Play"; });
    this.togglePlay = () => play.click();
    speed.addEventListener("change", () => { this.playback.speed = Number(speed.value); });
    for (const line of [this.timeline, this.unlabelled]) line.addEventListener("click", (event) => this.timelineClick(event));
    this.dragGraphs();
    bindKeys(this, this.graphs);
  }

  /** Fetch the latest revision and show it, keeping the chosen marker, range and frame. */
  async load() {
    const capture = await get(`/captures/${this.id}`);
    const at = `?revision=${capture.revision}`; // the report and positions of the same revision
    const [report, trajectories, revisions] = await Promise.all([get(`/captures/${this.id}/report${at}`),
      get(`/captures/${this.id}/trajectories${at}`), get(`/captures/${this.id}/revisions`)]);
    this.data = { capture, report, trajectories, revisions };
    if (this.marker !== null && !trajectories.labels.includes(this.marker)) this.marker = null;
    this.frameInput.max = trajectories.frames - 1;
    const latest = revisions[revisions.length - 1];
    this.summary.replaceChildren(`Revision ${latest.number} by ${latest.author}`,
      latest.reason ? `: ${latest.reason}` : "", `. ${revisions.length} revisions in the history.`);
    this.review.replaceChildren(reviewTools(this));
    this.history.replaceChildren(historyList(this));
    const seeds = report.sections.map((s) => s.seed).filter((seed) => seed !== null);
    this.plot.setAttribute("aria-label", `Visible points per frame, ${report.sections.length} sections; seed frames ${seeds.join(", ")}`);
    this.drawTimelines();
    this.playback.setData(trajectories);
    this.select(this.marker);
  }

  /** Choose a marker (a label or `*N`; null: none). */
  select(label) {
    this.marker = label;
    this.chosen.textContent = label ?? "none";
    for (const track of document.querySelectorAll(".track[data-marker]")) {
      track.classList.toggle("chosen", track.dataset.marker === label);
    }
    this.tools.update();
    this.playback.select(label);
  }

  seek(frame) {
    this.playback.seek(frame);
  }

  /** Choose frames `[start, stop)` (null: none); `typed`: as the frame fields say already. */
  setRange(range, { typed = false } = {}) {
    this.range = range;
    if (!typed) this.tools.update();
    this.redraw();
  }

  /** Step to the next (`+1`) or previous (`-1`) review range and choose its frames. */
  stepReview(direction) {
    const ranges = this.data.report.doubtful_frames;
    const found = direction > 0 ? ranges.find(([a]) => a > this.frame) : ranges.findLast(([a]) => a < this.frame);
    if (!found) {
      this.say(`No ${direction > 0 ? "later" : "earlier"} range worth a look.`);
      return;
    }
    this.say(`Range ${ranges.indexOf(found) + 1} of ${ranges.length} worth a look: frames ${found[0]}–${found[1] - 1}.`, "ok");
    this.setRange([found[0], found[1]]);
    this.seek(found[0]);
  }

  say(text, kind = "error") {
    this.message.className = kind;
    this.message.textContent = text;
  }

  showFrame(f) {
    this.frame = f;
    this.frameInput.value = f;
    this.frameText.textContent = `frame ${f} (${(f / this.data.trajectories.rate).toFixed(2)} s)`;
    for (const cursor of document.querySelectorAll(".timeline .cursor")) {
      cursor.style.left = `${(100 * f) / this.data.trajectories.frames}%`;
    }
    this.redraw();
  }

  redraw() {
    const { report, trajectories } = this.data;
    drawPlot(this.plot, report, this.frame);
    const column = trajectories.labels.indexOf(this.marker);
    drawGraphs(this.graphs, { label: this.marker, values: column < 0 ? null : trajectories.positions.map((p) => p[column]),
      filled: trajectories.filled[this.marker] || [], review: report.doubtful_frames, range: this.range, frame: this.frame });
  }

  drawTimelines() {
    const { report, trajectories } = this.data;
    const frames = trajectories.frames;
    const span = (cls, start, stop, title) => h("span", {
      class: cls, "data-start": start, "data-stop": stop, title,
      style: `left:${(100 * start) / frames}%;width:${Math.max(0.2, (100 * (stop - start)) / frames)}%`,
    });
    const row = (name, spans, summary) => h("div", { class: "track", "data-marker": name },
      name === "review" ? h("span", {}, name) : h("button", { type: "button", class: "name", title: `choose ${name}` }, name),
      h("div", { class: "bar", role: "img", "aria-label": `${name}: ${summary}` }, spans, h("span", { class: "cursor" })));
    const doubtful = report.doubtful_frames;
    this.timeline.replaceChildren(row("review", doubtful.map(([a, b]) => span("doubtful", a, b, `frames ${a}–${b - 1}: worth a look`)),
      `${doubtful.length} ranges worth a look`));
    for (const name of this.set.labels) {
      const marker = report.markers[name];
      this.timeline.append(row(name, [
        ...marker.gaps_filled.map(([a, b, how]) => span("filled", a, b, `${name} frames ${a}–${b - 1}: filled (${how})`)),
        ...marker.gaps_left.map(([a, b]) => span("gap", a, b, `${name} frames ${a}–${b - 1}: no value`)),
      ], `${marker.gaps_left.length} gaps left, ${marker.gaps_filled.length} filled, ${(100 * marker.labelled).toFixed(1)}% labelled`));
    }
    const points = trajectories.labels.slice(this.set.labels.length);
    this.unlabelled.replaceChildren(...points.map((name) => {
      const column = trajectories.labels.indexOf(name);
      const runs = seen(trajectories.positions.map((p) => p[column] !== null));
      return row(name, runs.map(([a, b]) => span("present", a, b, `${name} frames ${a}–${b - 1}`)),
        `seen in ${runs.length} stretches`);
    }));
    if (!points.length) this.unlabelled.append(h("p", { class: "muted" }, "Every point has a label."));
  }

  /** A name chooses its marker; a click on a bar chooses the marker and the frame (the review row: its range). */
  timelineClick(event) {
    const track = event.target.closest(".track");
    if (!track) return;
    const bar = event.target.closest(".bar");
    const doubtful = event.target.closest(".doubtful");
    if (doubtful) this.setRange([Number(doubtful.dataset.start), Number(doubtful.dataset.stop)]);
    if (track.dataset.marker !== "review") this.select(track.dataset.marker);
    if (bar) {
      const box = bar.getBoundingClientRect();
      this.seek(Math.floor(((event.clientX - box.left) / box.width) * this.data.trajectories.frames));
    }
  }

  /** A click on the graphs shows that frame; a drag chooses the frames it spans. */
  dragGraphs() {
    let from = null;
    const at = (event) => frameAt(this.graphs, event.clientX, this.data.trajectories.frames);
    this.graphs.addEventListener("pointerdown", (event) => {
      from = at(event);
      this.graphs.setPointerCapture(event.pointerId);
    });
    this.graphs.addEventListener("pointermove", (event) => {
      if (from === null) return;
      const to = at(event);
      if (to !== from) this.setRange([Math.min(from, to), Math.max(from, to) + 1]);
    });
    this.graphs.addEventListener("pointerup", (event) => {
      if (from !== null && at(event) === from) this.seek(from);
      from = null;
    });
  }
}

/** The `[start, stop)` runs where `present` is true. */
function seen(present) {
  const runs = [];
  present.forEach((here, f) => {
    if (here && (f === 0 || !present[f - 1])) runs.push([f, f + 1]);
    else if (here) runs[runs.length - 1][1] = f + 1;
  });
  return runs;
}

function legend() {
  return h("p", { class: "legend" },
    h("span", { style: "background:#b3261e" }), "gap left",
    h("span", { style: "background:#e37400" }), "gap filled",
    h("span", { style: "background:#7b1fa2" }), "worth a look (low confidence or far from the estimate)",
    h("span", { style: "background:#8a8a8a" }), "an unlabelled point is seen");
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
