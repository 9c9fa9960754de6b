// The model page: versions, cross-validated metrics per subject, alias history, admin moves;
// and the training audit of the marker set page: findings, audits and dismissals.
import { get, post } from "./api.js";
import { FINISHED, h, table, when } from "./dom.js";

const percent = (v) => (typeof v === "number" ? `${(100 * v).toFixed(2)}%` : String(v ?? ""));

async function isAdmin() {
  try {
    await get("/keys?limit=1");
    return true;
  } catch {
    return false;
  }
}

export async function modelsPage(view, id) {
  const [set, versions, aliases, events, admin] = await Promise.all([get(`/marker-sets/${id}`),
    get(`/marker-sets/${id}/models?limit=500`), get(`/marker-sets/${id}/aliases`),
    get(`/marker-sets/${id}/alias-events?limit=500`), isAdmin()]);
  const message = h("p", { role: "alert" });
  const act = async (path, body, what) => {
    try {
      await post(path, body);
      window.dispatchEvent(new HashChangeEvent("hashchange")); // show the new state
    } catch (error) {
      message.className = "error";
      message.textContent = `${what}: ${error.message}`;
    }
  };
  const reason = h("input", { id: "reason", type: "text", placeholder: "why (kept in the history)" });
  const promote = (version, alias) => h("button", { type: "button", class: "secondary",
    onclick: () => act(`/marker-sets/${id}/aliases/${alias}`, { version, reason: reason.value }, `promote to ${alias}`) },
  `Make v${version} ${alias}`);

  view.append(h("h1", {}, `Models of ${set.name}`), h("p", {}, h("a", { href: `#/marker-sets/${id}` }, "Back to the marker set")));
  if (admin) view.append(h("label", { for: "reason" }, "Reason for a move"), reason);
  view.append(message, h("h2", {}, "Versions"),
    table("Model versions, newest first", ["Version", "Created", "Aliases", "Trials", "Movements trained on",
      "Audit findings", "Cross-validated accuracy", ""],
    versions.items, (v) => [
        `v${v.version}${v.archived ? " (archived)" : ""}`, when(v.created_at), v.aliases.join(", "),
        String(v.dataset.length), Object.entries(v.kinds).map(([kind, n]) => `${kind} ${n}`).join(", ") || "none",
        trainedOn(v.dataset),
        v.metrics.cross_validation?.possible ? percent(v.metrics.cross_validation.overall.correct)
          : h("span", { class: "muted" }, v.metrics.cross_validation?.reason || "none"),
        admin && !v.archived ? h("span", {}, promote(v.version, "production"), " ", promote(v.version, "candidate")) : "",
      ], "No versions yet: train one through the API."));

  for (const v of versions.items.filter((v) => v.metrics.cross_validation?.possible)) {
    const subjects = Object.entries(v.metrics.cross_validation.subjects);
    const keys = Object.keys(subjects[0]?.[1] || {});
    view.append(h("h3", {}, `v${v.version}: leave one subject out`),
      table(`v${v.version} per held-out subject`, ["Subject", ...keys], subjects,
        ([subject, scores]) => [subject, ...keys.map((k) => percent(scores[k]))]),
      table(`v${v.version} per movement kind of the held-out trials`, ["Movement", "Samples", "Right", "Wrong", "Missing"],
        Object.entries(v.metrics.cross_validation.kinds || {}),
        ([kind, s]) => [kind, String(s.samples), percent(s.correct), percent(s.wrong), percent(s.missing)]));
  }

  view.append(h("h2", {}, "Aliases"),
    table("Aliases", ["Alias", "Version", "Moved", ""], aliases.items, (a) => [a.name, `v${a.version}`, when(a.updated_at),
      admin ? h("button", { type: "button", class: "secondary",
        onclick: () => act(`/marker-sets/${id}/aliases/${a.name}/rollback`, { reason: reason.value }, `roll back ${a.name}`) },
      `Roll back ${a.name}`) : ""]),
    h("h2", {}, "Alias history"),
    table("Every move of an alias, newest first", ["When", "Alias", "From", "To", "Who", "Why"], events.items, (e) => [
      when(e.created_at), e.alias, e.from_version ? `v${e.from_version}` : "—", `v${e.to_version}`, e.actor, e.reason]));
}

/** What a version's manifest says of its trials' audit findings. */
function trainedOn(dataset) {
  const findings = dataset.flatMap((t) => t.findings || []);
  const unresolved = findings.filter((f) => f.state === "unresolved").length;
  if (!findings.length) return "none";
  return unresolved ? `${findings.length}, ${unresolved} unresolved (trained with force)` : `${findings.length}, all dismissed`;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

/** The marker set's training audit: suspected label swaps in its training trials, an audit of
 * them all, and dismissal of a finding whose labels are right. */
export async function auditSection(id) {
  const section = h("section", { "aria-labelledby": "audit-heading" });
  const message = h("p", { role: "alert" });
  const reason = h("input", { id: "dismiss-reason", type: "text", placeholder: "why the labels are right" });
  const failed = (what) => (error) => {
    message.className = "error";
    message.textContent = `${what}: ${error.message}`;
  };
  const dismiss = (f) => post(`/marker-sets/${id}/findings/${f.id}/dismiss`, { reason: reason.value })
    .then(show, failed(`dismiss finding ${f.id}`));
  const audit = async () => {
    try {
      let job = await post(`/marker-sets/${id}/audit`);
      message.className = "";
      message.textContent = `Auditing the trials (job ${job.id})…`;
      while (!FINISHED.includes(job.state) && section.isConnected) {
        await sleep(1000);
        job = await get(`/jobs/${job.id}`);
      }
      message.textContent = job.state === "succeeded" ? `Audited ${job.result.trials} trials: ${job.result.findings} findings.`
        : `The audit ${job.state}: ${job.error || ""}`;
      await show();
    } catch (error) {
      failed("audit")(error);
    }
  };
  async function show() {
    const findings = await get(`/marker-sets/${id}/findings?limit=500`);
    section.replaceChildren(h("h2", { id: "audit-heading" }, "Training audit"),
      h("p", {}, "Suspected label swaps in the training trials, each trial checked against the others (frames from 0, ",
        "the last one not included). Training on a trial with an unresolved finding needs force: dismiss a finding ",
        "whose labels are right, or upload the corrected file and train without the old trial."),
      h("p", {}, h("button", { type: "button", class: "secondary", onclick: audit }, "Audit the trials"), " ",
        h("label", { for: "dismiss-reason" }, "Reason to dismiss"), " ", reason),
      message,
      table("Findings, by trial and frame", ["Trial", "Subject", "Labels", "Frames", "Evidence", "State", ""],
        findings.items, (f) => [f.file_name, f.subject, f.labels.join(" / "), `${f.start}–${f.stop}`, f.evidence,
          f.state === "unresolved" ? h("strong", {}, "unresolved") : `dismissed by ${f.dismissed_by}: ${f.reason}`,
          f.state === "unresolved" ? h("button", { type: "button", class: "secondary", onclick: () => dismiss(f) },
            `Dismiss finding ${f.id}`) : ""],
        "No findings. Training audits its trials; or audit them all now."));
  }
  await show();
  return section;
}
