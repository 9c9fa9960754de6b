// A tiny element builder: text goes in as text nodes, never as HTML.

/** `h("a", {href: "#/"}, "home")`: an element with attributes (on* as listeners) and children. */
export function h(tag, attributes = {}, ...children) {
  const element = document.createElement(tag);
  for (const [name, value] of Object.entries(attributes)) {
    if (value === false || value == null) continue;
    if (name.startsWith("on")) element.addEventListener(name.slice(2), value);
    else element.setAttribute(name, value === true ? "" : value);
  }
  element.append(...children.flat().filter((c) => c != null && c !== false));
  return element;
}

/** A table with a header row and one row per item (`row(item)` gives the cells). */
export function table(caption, headings, items, row, empty = "None yet.") {
  if (!items.length) return h("p", { class: "muted" }, empty);
  return h("table", {},
    h("caption", { class: "muted" }, caption),
    h("thead", {}, h("tr", {}, headings.map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", {}, items.map((item) => h("tr", {}, row(item).map((cell) => h("td", {}, cell))))));
}

export const FINISHED = ["succeeded", "failed", "cancelled"];

/** A job's progress as a labelled <progress> and its message. */
export function progress(job) {
  if (!job) return h("span", { class: "muted" }, "no job");
  const percent = Math.round(job.progress * 100);
  return h("span", {},
    h("progress", { max: 100, value: percent, "aria-label": `job ${job.id} progress` }),
    ` ${percent}% ${FINISHED.includes(job.state) ? job.state : job.progress_message}`,
    job.error ? h("span", { class: "error" }, ` ${job.error}`) : null);
}

export const when = (iso) => (iso ? new Date(iso).toLocaleString() : "");
