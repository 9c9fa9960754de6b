// Upload a session: drop or pick files, one request, per-file progress and per-file errors.
import { upload } from "./api.js";
import { h } from "./dom.js";

const ACCEPTED = /\.(c3d|trc)$/i;

/** The upload form of marker set `set`; on success it opens the new session's page. */
export function uploadForm(set) {
  let files = [];
  const list = h("ul", { class: "files", "aria-label": "files to upload" });
  const message = h("p", { role: "alert" });
  const picker = h("input", { id: "files", type: "file", multiple: true, accept: ".c3d,.trc" });
  const zone = h("div", { class: "drop", id: "drop-zone" },
    h("p", {}, "Drop C3D or TRC captures here, or "), h("label", { for: "files" }, "choose files"), picker);

  function add(chosen) {
    for (const file of chosen) {
      const item = { file, bar: h("progress", { max: 1, value: 0, "aria-label": `${file.name} upload progress` }),
        note: h("span") };
      if (!ACCEPTED.test(file.name)) item.refused = "not a C3D or TRC file";
      item.note.textContent = item.refused || `${(file.size / 1024).toFixed(0)} KiB`;
      item.note.className = item.refused ? "error" : "muted";
      files.push(item);
      list.append(h("li", { "data-file": file.name }, file.name, " ", item.bar, " ", item.note));
    }
  }
  picker.addEventListener("change", () => { add(picker.files); picker.value = ""; });
  zone.addEventListener("dragover", (event) => { event.preventDefault(); zone.classList.add("over"); });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (event) => {
    event.preventDefault();
    zone.classList.remove("over");
    add(event.dataTransfer.files);
  });

  const name = h("input", { id: "session-name", type: "text", required: true });
  const subject = h("input", { id: "session-subject", type: "text" });
  const date = h("input", { id: "session-date", type: "date" });

  async function submit(event) {
    event.preventDefault();
    const sending = files.filter((f) => !f.refused);
    if (!sending.length) {
      message.className = "error";
      message.textContent = "Add at least one C3D or TRC file.";
      return;
    }
    const form = new FormData();
    form.append("name", name.value);
    if (subject.value) form.append("subject", subject.value);
    if (date.value) form.append("date", date.value);
    sending.forEach((f) => form.append("files", f.file, f.file.name));
    // The parts go in order, so each file's share of the bytes sent is its progress.
    const bytes = sending.reduce((sum, f) => sum + f.file.size, 0);
    const onProgress = (loaded, total) => {
      let offset = 0;
      for (const f of sending) {
        f.bar.value = Math.min(1, Math.max(0, (loaded / total * bytes - offset) / f.file.size));
        offset += f.file.size;
      }
    };
    message.className = "muted";
    message.textContent = "Uploading…";
    try {
      const session = await upload(`/marker-sets/${set.id}/sessions`, form, onProgress);
      location.hash = `#/sessions/${session.id}`;
    } catch (error) {
      const byFile = Object.fromEntries((error.problem.errors || []).filter((e) => e.file)
        .map((e) => [e.file, e.message]));
      for (const f of sending) {
        f.bar.value = 0;
        if (byFile[f.file.name]) Object.assign(f.note, { textContent: byFile[f.file.name], className: "error" });
      }
      message.className = "error";
      message.textContent = `Refused, nothing was stored: ${error.message}`;
    }
  }

  return h("form", { onsubmit: submit, "aria-label": "upload a session" },
    h("label", { for: "session-name" }, "Session name"), name,
    h("label", { for: "session-subject" }, "Subject"), subject,
    h("label", { for: "session-date" }, "Date"), date,
    zone, list,
    h("button", { type: "submit" }, "Upload"), " ",
    h("button", { type: "button", class: "secondary", onclick: () => { files = []; list.replaceChildren(); } }, "Clear"),
    message);
}
