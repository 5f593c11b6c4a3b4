// What every page shares: requests through the JSON API (with the bearer token once the
// service asked for it), DOM building without innerHTML (job errors and study names are
// user text), number, time and state formatting.

const TOKEN_KEY = "gaintune.token";
let tokenPrompt = null; // one prompt shared by every request that got a 401

export class ApiError extends Error {
  constructor(status, detail) {
    super(typeof detail === "string" ? detail : JSON.stringify(detail));
    this.status = status;
    this.detail = detail;
  }

  static async of(response) {
    let detail = response.statusText;
    try {
      detail = (await response.json()).detail ?? detail;
    } catch {
      // not JSON: keep the status text
    }
    return new ApiError(response.status, detail);
  }
}

// fetch() with the token; a 401 asks for the token and retries with it.
export async function api(path, options = {}) {
  for (;;) {
    const headers = new Headers(options.headers || {});
    const token = sessionStorage.getItem(TOKEN_KEY);
    if (token) headers.set("Authorization", `Bearer ${token}`);
    const response = await fetch(path, { ...options, headers });
    if (response.status !== 401) return response;
    await askToken(token !== null);
  }
}

export async function getJson(path) {
  const response = await api(path);
  if (!response.ok) throw await ApiError.of(response);
  return response.json();
}

export async function sendJson(method, path, body) {
  const response = await api(path, {
    method,
    headers: { "Content-Type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  if (!response.ok) throw await ApiError.of(response);
  return response.status === 204 ? null : response.json();
}

function askToken(refused) {
  if (tokenPrompt) return tokenPrompt;
  tokenPrompt = new Promise((resolve, reject) => {
    const dialog = tokenDialog();
    dialog.querySelector(".token-refused").hidden = !refused;
    const form = dialog.querySelector("form");
    form.onsubmit = (event) => {
      event.preventDefault();
      sessionStorage.setItem(TOKEN_KEY, form.elements.token.value.trim());
      form.reset();
      dialog.close();
      tokenPrompt = null;
      resolve();
    };
    dialog.oncancel = () => {
      tokenPrompt = null;
      reject(new ApiError(401, "authorization: this service needs its API token"));
    };
    dialog.showModal();
  });
  return tokenPrompt;
}

function tokenDialog() {
  let dialog = document.getElementById("token-dialog");
  if (dialog) return dialog;
  dialog = el("dialog", { id: "token-dialog" },
    el("form", { method: "dialog" },
      el("h2", {}, "API token"),
      el("p", {}, "This service asks for a token (GAINTUNE_API_TOKEN). It is kept for this tab only."),
      el("p", { class: "error token-refused", hidden: true }, "The service refused that token."),
      el("input", { name: "token", type: "password", autocomplete: "off", required: true, "aria-label": "API token" }),
      el("button", { type: "submit" }, "Use token")));
  document.body.append(dialog);
  return dialog;
}

// el("td", {class: "num"}, "1.5"): an element with attributes and children (strings become
// text nodes, never HTML).
export function el(tag, attributes = {}, ...children) {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attributes)) {
    if (value === false || value === null || value === undefined) continue;
    if (name.startsWith("on")) node.addEventListener(name.slice(2), value);
    else if (value === true) node.setAttribute(name, "");
    else node.setAttribute(name, String(value));
  }
  node.append(...children.flat().filter((c) => c !== null && c !== undefined));
  return node;
}

export function showError(error) {
  const box = document.getElementById("page-error");
  if (!box) return;
  box.textContent = error ? String(error.message || error) : "";
  box.hidden = !error;
}

export function number(value, digits = 4) {
  if (value === null || value === undefined) return "—";
  if (!Number.isFinite(value)) return String(value);
  if (value !== 0 && (Math.abs(value) >= 1e5 || Math.abs(value) < 1e-3)) {
    return value.toExponential(digits - 1);
  }
  return Number(value.toPrecision(digits)).toString();
}

export function localTime(iso) {
  return iso ? new Date(iso).toLocaleString() : "—";
}

export function duration(seconds) {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return "—";
  if (seconds < 60) return `${seconds.toFixed(1)} s`;
  const minutes = Math.floor(seconds / 60);
  if (minutes < 60) return `${minutes} min ${Math.round(seconds % 60)} s`;
  return `${Math.floor(minutes / 60)} h ${minutes % 60} min`;
}

export function jobSeconds(job, now = Date.now()) {
  if (!job.started_at) return null;
  const end = job.finished_at ? Date.parse(job.finished_at) : now;
  return (end - Date.parse(job.started_at)) / 1000;
}

export function isFinished(state) {
  return state === "succeeded" || state === "failed" || state === "cancelled";
}

export function stateBadge(job) {
  const label = job.cancel_requested && !isFinished(job.state) ? `${job.state} (cancelling)` : job.state;
  return el("span", { class: `state state-${job.state}` }, label);
}

export function studyOf(job) {
  const request = job.request || {};
  if (request.study) return request.study;
  const count = (request.scenarios || []).length;
  return `inline (${count} scenario${count === 1 ? "" : "s"})`;
}

export function progressOf(job) {
  const { iteration, total } = job.progress;
  return total > 0 ? iteration / total : 0;
}

export function jobLabel(job) {
  return `${job.controller} ${job.id.slice(0, 8)}`;
}

// A download from an authenticated request: fetch it, then save the blob under the
// server's file name.
export async function download(path) {
  const response = await api(path);
  if (!response.ok) throw await ApiError.of(response);
  const disposition = response.headers.get("Content-Disposition") || "";
  const name = /filename="([^"]+)"/.exec(disposition)?.[1] || path.split("/").pop();
  const url = URL.createObjectURL(await response.blob());
  const link = el("a", { href: url, download: name, hidden: true });
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

// Metrics as the API names them, with the label and unit shown.
export const METRICS = [
  ["rise_time_s", "rise time (s)"],
  ["overshoot_pct", "overshoot (%)"],
  ["settling_time_s", "settling time (s)"],
  ["steady_state_error_deg", "steady-state error (deg)"],
  ["max_steady_error_deg", "max steady error (deg)"],
  ["rms_error_deg", "RMS error (deg)"],
  ["chattering_nm", "torque total variation (Nm)"],
  ["saturated_fraction", "saturated fraction"],
  ["objective", "J"],
];
