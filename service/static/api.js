// Every call goes to the same /api/v1 endpoints as other clients, with the key as a Bearer token.
const STORE = "autolabel.key";

export const apiKey = () => sessionStorage.getItem(STORE);
export const signIn = (key) => sessionStorage.setItem(STORE, key);
export const signOut = () => sessionStorage.removeItem(STORE);

/** An answer other than 2xx: `message` is the problem's detail, `problem` the whole body. */
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
}

function problemOf(status, text) {
  try { return JSON.parse(text); } catch { return { detail: `HTTP ${status}: ${text.slice(0, 200)}` }; }
}

async function call(path, { method = "GET", body, key = apiKey() } = {}) {
  const headers = { Authorization: `Bearer ${key}` };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(`/api/v1${path}`, {
    method, headers, body: body === undefined ? undefined : JSON.stringify(body),
  });
  if (!response.ok) throw new ApiError(response.status, problemOf(response.status, await response.text()));
  return response;
}

/** The JSON answer of `path`. */
export const get = async (path, options) => (await call(path, options)).json();
export const post = (path, body = {}) => get(path, { method: "POST", body });

/** Save the file at `path` under `name` (a fetch, since a plain link cannot send the key). */
export async function download(path, name) {
  const url = URL.createObjectURL(await (await call(path)).blob());
  const link = Object.assign(document.createElement("a"), { href: url, download: name });
  link.click();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

/**
 * POST a multipart form with XMLHttpRequest, for its upload progress events:
 * `onProgress(loaded, total)` in bytes. Resolves to the JSON answer; rejects with ApiError.
 */
export function upload(path, form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", `/api/v1${path}`);
    xhr.setRequestHeader("Authorization", `Bearer ${apiKey()}`);
    xhr.upload.onprogress = (event) => onProgress(event.loaded, event.total);
    xhr.onload = () => (xhr.status < 300 ? resolve(JSON.parse(xhr.responseText))
      : reject(new ApiError(xhr.status, problemOf(xhr.status, xhr.responseText))));
    xhr.onerror = () => reject(new ApiError(0, { detail: "the upload failed: no answer from the server" }));
    xhr.send(form);
  });
}
