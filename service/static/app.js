// The single page: a hash router over the pages, and the lists with live progress (polling).
import { ApiError, apiKey, get, signIn, signOut } from "./api.js";
import { capturePage } from "./capture.js";
import { FINISHED, h, progress, table, when } from "./dom.js";
import { auditSection, modelsPage } from "./models.js";
import { uploadForm } from "./upload.js";

const view = document.getElementById("view");
let poller = null;

/** Call `refresh` every `ms` until the page changes or it returns false. */
function poll(refresh, ms) {
  const tick = async () => {
    let again;
    try {
      again = (await refresh()) !== false;
    } catch (error) {
      document.getElementById("status").textContent = error.message;
      again = error.status !== 401 && error.status !== 404;
    }
    if (again && poller === tick) poller.timer = setTimeout(tick, ms);
  };
  poller = tick;
  tick();
}

function signInPage() {
  const input = h("input", { id: "key", type: "password", autocomplete: "off", required: true });
  const message = h("p", { class: "error", role: "alert" });
  const submit = async (event) => {
    event.preventDefault();
    try {
      await get("/marker-sets?limit=1", { key: input.value.trim() });
      signIn(input.value.trim());
      location.hash = "#/";
    } catch (error) {
      message.textContent = error.message;
    }
  };
  view.append(h("h1", {}, "Sign in"),
    h("form", { onsubmit: submit },
      h("label", { for: "key" }, "API key"), input, " ",
      h("button", { type: "submit" }, "Sign in")),
    message);
  input.focus();
}

async function markerSetsPage() {
  const sets = await get("/marker-sets?limit=500");
  view.append(h("h1", {}, "Marker sets"),
    table("Marker sets", ["Name", "Markers", "Links", "Created", "Models"], sets.items, (s) => [
      h("a", { href: `#/marker-sets/${s.id}` }, s.name), String(s.labels.length),
      String(s.links.length), when(s.created_at), h("a", { href: `#/marker-sets/${s.id}/models` }, "models"),
    ], "No marker sets yet: an admin creates them through the API."));
}

async function markerSetPage(id) {
  const set = await get(`/marker-sets/${id}`);
  const sessions = h("div");
  view.append(h("h1", {}, `Marker set ${set.name}`),
    h("p", {}, `${set.labels.length} markers. `, h("a", { href: `#/marker-sets/${id}/models` }, "Models")),
    h("h2", {}, "Upload a session"), uploadForm(set),
    h("h2", {}, "Sessions"), sessions);
  const page = await get(`/marker-sets/${id}/sessions?limit=500`);
  sessions.append(table("Sessions", ["Name", "Subject", "Date", "Uploaded"], page.items, (s) => [
    h("a", { href: `#/sessions/${s.id}` }, s.name), s.subject || "", s.date || "", when(s.created_at)]));
  view.append(await auditSection(id));
}

function sessionPage(id) {
  const heading = h("h1", {}, `Session ${id}`);
  const captures = h("div");
  view.append(heading, captures);
  poll(async () => {
    const session = await get(`/sessions/${id}`);
    heading.textContent = `Session ${session.name}`;
    captures.replaceChildren(table("Captures", ["File", "Frames", "State", "Job", ""], session.captures, (c) => [
      c.file_name, String(c.frames), h("span", { class: "state" }, c.state), progress(c.job),
      c.state === "labelled" ? h("a", { href: `#/captures/${c.id}` }, `Open ${c.file_name}`) : "",
    ]));
    return session.captures.some((c) => c.job && !FINISHED.includes(c.job.state));
  }, 1000);
}

function jobsPage() {
  const list = h("div");
  view.append(h("h1", {}, "Jobs"), list);
  poll(async () => {
    const jobs = await get("/jobs?limit=100");
    list.replaceChildren(table("The newest 100 jobs", ["Id", "Kind", "State", "Progress", "Created"], jobs.items,
      (j) => [String(j.id), j.kind, j.state, progress(j), when(j.created_at)]));
  }, 2000);
}

const routes = [
  [/^#\/marker-sets\/(\d+)\/models$/, (id) => modelsPage(view, id)],
  [/^#\/marker-sets\/(\d+)$/, markerSetPage],
  [/^#\/sessions\/(\d+)$/, sessionPage],
  [/^#\/captures\/(\d+)$/, (id) => capturePage(view, id)],
  [/^#\/jobs$/, jobsPage],
  [/^(#\/?)?$/, markerSetsPage],
];

async function route() {
  if (poller) clearTimeout(poller.timer);
  poller = null;
  view.replaceChildren();
  document.getElementById("sign-out").hidden = !apiKey();
  if (!apiKey()) return signInPage();
  const found = routes.map(([pattern, page]) => [location.hash.match(pattern), page]).find(([m]) => m);
  try {
    if (!found) throw new ApiError(404, { detail: `no page ${location.hash}` });
    await found[1](...found[0].slice(1));
  } catch (error) {
    if (error.status === 401) {
      signOut();
      return route();
    }
    view.append(h("p", { class: "error", role: "alert" }, error.message));
  }
  view.focus();
}

document.getElementById("sign-out").addEventListener("click", () => { signOut(); route(); });
window.addEventListener("hashchange", route);
route();
