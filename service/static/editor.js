// The label editor's tools: corrections on the chosen marker and frames, the revision history
// with undo, the review, and the keyboard shortcuts. Each edit is one correction at the API;
// the page then shows the new revision.
import { post } from "./api.js";
import { h, when } from "./dom.js";

export const KEYS = [
  ["N / P", "next / previous range worth a look (chooses its frames)"],
  ["← / →", "previous / next frame (with Shift: 10 frames)"],
  ["Space", "play or pause"],
  ["I / O", "the chosen frames start / end at this frame"],
  ["S", "swap the chosen marker with the marker under “Swap with”"],
  ["A", "assign the chosen marker or point to the label under “Assign to” (no frames chosen: over its whole life)"],
  ["U", "unlabel the chosen marker (it becomes an unlabelled point)"],
  ["R", "remove the chosen marker's fill"],
  ["F", "fill the chosen marker's gaps"],
  ["Z", "undo: restore the revision before the latest"],
  ["Esc", "choose no marker"],
];

const frames = (edit) => (edit.start == null ? "over its whole life" : `frames ${edit.start}–${edit.stop - 1}`);

/** An edit in words. */
function describe(edit) {
  switch (edit.op) {
    case "swap": return `swap ${edit.labels[0]} and ${edit.labels[1]}, ${frames(edit)}`;
    case "assign": return `${edit.point} is ${edit.label}, ${frames(edit)}`;
    case "unlabel": return `unlabel ${edit.label}, ${frames(edit)}`;
    case "remove-fill": return `remove the fill of ${edit.label}, ${frames(edit)}`;
    case "fill": return `fill ${edit.label} by ${edit.method}, ${frames(edit)}`;
    default: return edit.op;
  }
}

/** POST `body` to the capture's `path`, show the new state and say `saying(answer)`. */
async function send(page, path, body, saying) {
  if (page.busy) return;
  page.busy = true;
  page.say("Sending…", "muted");
  try {
    const answer = await post(`/captures/${page.id}${path}`, body);
    await page.load();
    page.say(saying(answer), "ok");
  } catch (error) {
    page.say(error.message);
  } finally {
    page.busy = false;
  }
}

/** The correction tools; `update()` shows the page's chosen frames. `act[name]()` runs a tool. */
export function editTools(page) {
  const number = (id, label) => [h("label", { for: id }, label), h("input", { id, type: "number", min: 0, step: 1 })];
  const [firstLabel, first] = number("range-first", "Frames");
  const [lastLabel, last] = number("range-last", "to");
  const reason = h("input", { id: "reason", type: "text", placeholder: "what was wrong (kept in the history)" });
  const others = (id, label) => h("select", { id, "aria-label": label }, page.set.labels.map((l) => h("option", { value: l }, l)));
  const swapWith = others("swap-with", "Swap with");
  const assignTo = others("assign-to", "Assign to");
  const method = h("select", { id: "fill-method", "aria-label": "Fill method" },
    ["spline", "regression", "rigid"].map((m) => h("option", { value: m }, m)));

  const need = (what) => {
    if (page.marker === null) throw new Error("Choose a marker first: click a point in the 3-D view or a row of the timeline.");
    if (what.label && page.marker.startsWith("*")) throw new Error(`${page.marker} has no label: assign it one instead.`);
    if (what.range && page.range === null) {
      throw new Error("Choose the frames first: drag across the graphs, step to a range worth a look (N), or type them.");
    }
    return page.range === null ? {} : { start: page.range[0], stop: page.range[1] };
  };
  const edits = {
    swap: () => ({ op: "swap", labels: [page.marker, swapWith.value], ...need({ label: true, range: true }) }),
    assign: () => ({ op: "assign", point: page.marker, label: assignTo.value, ...need({}) }),
    unlabel: () => ({ op: "unlabel", label: page.marker, ...need({ label: true, range: true }) }),
    "remove-fill": () => ({ op: "remove-fill", label: page.marker, ...need({ label: true, range: true }) }),
    fill: () => ({ op: "fill", label: page.marker, method: method.value, ...need({ label: true, range: true }) }),
  };
  const act = Object.fromEntries(Object.entries(edits).map(([name, make]) => [name, () => {
    let edit;
    try {
      edit = make();
    } catch (error) {
      return page.say(error.message);
    }
    const text = reason.value.trim() || describe(edit);
    return send(page, "/corrections", { reason: text, edits: [edit] }, (revision) => {
      reason.value = "";
      return `Revision ${revision.number} saved: ${revision.reason}.`;
    });
  }]));
  const button = (name, text, key) => h("button", { type: "button", id: `edit-${name}`, onclick: act[name],
    "aria-keyshortcuts": key }, text, " ", h("kbd", {}, key));

  const readRange = () => {
    const [a, b] = [first.value, last.value].map((v) => (v === "" ? NaN : Number(v)));
    page.setRange(Number.isNaN(a) || Number.isNaN(b) ? null : [a, b + 1], { typed: true });
  };
  first.addEventListener("change", readRange);
  last.addEventListener("change", readRange);
  const tools = h("div", { class: "tools" },
    h("div", { class: "controls" }, firstLabel, first, lastLabel, last,
      h("button", { type: "button", class: "secondary", onclick: () => page.setRange([0, page.data.trajectories.frames]) }, "All frames"),
      h("button", { type: "button", class: "secondary", onclick: () => page.setRange(null) }, "No frames")),
    h("div", { class: "controls" }, h("label", { for: "reason" }, "Reason"), reason),
    h("div", { class: "controls" }, button("swap", "Swap", "S"), swapWith, button("assign", "Assign", "A"), assignTo),
    h("div", { class: "controls" }, button("unlabel", "Unlabel", "U"), button("remove-fill", "Remove fill", "R"),
      button("fill", "Fill", "F"), method));
  tools.act = act;
  tools.update = () => {
    [first.value, last.value] = page.range === null ? ["", ""] : [page.range[0], page.range[1] - 1];
    if (page.marker && swapWith.value === page.marker) {
      swapWith.value = page.set.labels.find((l) => l !== page.marker);
    }
  };
  return tools;
}

/** Make a new revision equal to revision `number`. */
const restore = (page, number) => send(page, `/revisions/${number}/restore`, {},
  (revision) => `Revision ${revision.number} restores revision ${number}.`);

/** The revisions, newest last, each with a button that restores it; and undo. */
export function historyList(page) {
  const revisions = page.data.revisions;
  const latest = revisions[revisions.length - 1];
  return h("div", {},
    latest.number > 1 ? h("p", {}, h("button", { type: "button", id: "undo", "aria-keyshortcuts": "Z",
      onclick: () => restore(page, latest.number - 1) }, `Undo: restore revision ${latest.number - 1}`, " ", h("kbd", {}, "Z"))) : null,
    h("table", { id: "revisions" },
      h("caption", { class: "muted" }, "Every revision is kept: restoring one makes a new revision equal to it."),
      h("thead", {}, h("tr", {}, ["Revision", "Author", "Reason", "Edits", "Made", ""].map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, revisions.map((r) => h("tr", { "data-revision": r.number },
        h("td", {}, String(r.number)), h("td", {}, r.author), h("td", {}, r.reason || ""),
        h("td", {}, r.edits.length || r.parent === null ? r.edits.map(describe).join("; ") : `the labels of revision ${r.parent}`),
        h("td", {}, when(r.created_at)),
        h("td", {}, r === latest ? h("span", { class: "muted" }, "shown")
          : h("button", { type: "button", class: "secondary", onclick: () => restore(page, r.number) }, `Restore revision ${r.number}`)))))));
}

/** The capture's review state, and the buttons that record one. */
export function reviewTools(page) {
  const { review, revision } = page.data.capture;
  const state = review ? `${review.state.replace("-", " ")} by ${review.author}${
    review.revision === revision ? "" : ` (revision ${review.revision}; revision ${revision} is not reviewed yet)`}` : "not reviewed yet";
  const record = (to) => send(page, "/review", { state: to, revision },
    (done) => `Revision ${done.revision} ${done.state === "accepted" ? "accepted" : "needs work"}.`);
  return h("p", { class: "controls" }, h("span", { id: "review-state" }, `Review: ${state}`),
    h("button", { type: "button", id: "accept", onclick: () => record("accepted") }, "Accept"),
    h("button", { type: "button", class: "secondary", id: "needs-work", onclick: () => record("needs-work") }, "Needs work"));
}

/** The keyboard shortcuts of `KEYS`, while the page is shown and no field has the focus. */
export function bindKeys(page, root) {
  const onKey = (event) => {
    if (!root.isConnected) return document.removeEventListener("keydown", onKey);
    const field = event.target.closest("input, select, textarea");
    if (field && field.type !== "range" && event.key !== "Escape") return;
    if (field && event.key.startsWith("Arrow")) return; // the slider moves itself
    if (event.key === " " && event.target.closest("button, summary, input")) return;
    if (event.altKey || event.metaKey || (event.ctrlKey && event.key !== "z")) return;
    const step = event.shiftKey ? 10 : 1;
    const undo = document.getElementById("undo");
    const keys = {
      n: () => page.stepReview(1), p: () => page.stepReview(-1),
      ArrowRight: () => page.seek(page.frame + step), ArrowLeft: () => page.seek(page.frame - step),
      " ": () => page.togglePlay(),
      i: () => page.setRange([page.frame, Math.max(page.frame + 1, page.range?.[1] ?? page.frame + 1)]),
      o: () => page.setRange([Math.min(page.frame, page.range?.[0] ?? page.frame), page.frame + 1]),
      s: page.tools.act.swap, a: page.tools.act.assign, u: page.tools.act.unlabel,
      r: page.tools.act["remove-fill"], f: page.tools.act.fill,
      z: () => undo?.click(), Escape: () => page.select(null),
    };
    const run = keys[event.key.length === 1 ? event.key.toLowerCase() : event.key];
    if (!run) return;
    event.preventDefault();
    run();
  };
  document.addEventListener("keydown", onKey);
}
