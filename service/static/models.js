// The model page: versions, cross-validated metrics per subject, alias history, admin moves.
import { get, post } from "./api.js";
import { h, table, when } from "./dom.js";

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
    table("Model versions, newest first", ["Version", "Created", "Aliases", "Trials", "Cross-validated accuracy", ""],
      versions.items, (v) => [
        `v${v.version}${v.archived ? " (archived)" : ""}`, when(v.created_at), v.aliases.join(", "),
        String(v.dataset.length),
        v.metrics.cross_validation?.possible ? percent(v.metrics.cross_validation.overall.correct)
          : h("span", { class: "muted" }, v.metrics.cross_validation?.reason || "none"),
        admin && !v.archived ? h("span", {}, promote(v.version, "production"), " ", promote(v.version, "candidate")) : "",
      ], "No versions yet: train one through the API."));

  for (const v of versions.items.filter((v) => v.metrics.cross_validation?.possible)) {
    const subjects = Object.entries(v.metrics.cross_validation.subjects);
    const keys = Object.keys(subjects[0]?.[1] || {});
    view.append(h("h3", {}, `v${v.version}: leave one subject out`),
      table(`v${v.version} per held-out subject`, ["Subject", ...keys], subjects,
        ([subject, scores]) => [subject, ...keys.map((k) => percent(scores[k]))]));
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
