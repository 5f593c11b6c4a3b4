// The jobs table: refreshes itself (polling GET /jobs) without reloading the page.

import {
  duration, el, getJson, isFinished, jobSeconds, localTime, number, progressOf, sendJson,
  showError, stateBadge, studyOf,
} from "./common.js";

const LIMIT = 200;
const REFRESH_MS = 1500;
const filter = document.getElementById("state-filter");
const body = document.getElementById("jobs-body");
let timer = null;

filter.value = new URLSearchParams(location.search).get("state") || "";
filter.addEventListener("change", () => {
  const url = new URL(location.href);
  if (filter.value) url.searchParams.set("state", filter.value);
  else url.searchParams.delete("state");
  history.replaceState(null, "", url);
  refresh();
});

async function cancel(job, button) {
  button.disabled = true;
  try {
    await sendJson("POST", `/jobs/${job.id}/cancel`);
    showError(null);
  } catch (error) {
    showError(error);
  }
  refresh();
}

function row(job) {
  const fraction = progressOf(job);
  const actions = [];
  if (!isFinished(job.state) && !job.cancel_requested) {
    const button = el("button", { type: "button", class: "cancel" }, "Cancel");
    button.addEventListener("click", () => cancel(job, button));
    actions.push(button);
  }
  return el("tr", { "data-job-id": job.id, "data-state": job.state },
    el("td", {}, el("a", { href: `/ui/jobs/${job.id}` }, el("code", {}, job.id.slice(0, 8)))),
    el("td", {}, stateBadge(job)),
    el("td", {}, job.controller),
    el("td", {}, studyOf(job)),
    el("td", {}, job.optimizer),
    el("td", { class: "num" }, `${job.particles ?? "?"} × ${job.progress.total}`),
    el("td", { class: "progress-cell" },
      el("progress", { max: job.progress.total, value: job.progress.iteration }),
      el("span", { class: "pct", title: job.phase ?? "" },
        job.phase ? "compiling" : `${Math.round(100 * fraction)} %`)),
    el("td", { class: "num" }, number(job.best_objective)),
    el("td", {}, localTime(job.created_at)),
    el("td", { class: "num" }, duration(jobSeconds(job))),
    el("td", {}, actions));
}

async function refresh() {
  clearTimeout(timer);
  const query = new URLSearchParams({ limit: LIMIT });
  if (filter.value) query.set("state", filter.value);
  try {
    const page = await getJson(`/jobs?${query}`);
    body.replaceChildren(...page.data.map(row));
    if (page.data.length === 0) {
      body.append(el("tr", {}, el("td", { colspan: 11, class: "muted" }, "no jobs")));
    }
    document.getElementById("jobs-count").textContent =
      page.count > page.data.length ? `latest ${page.data.length} of ${page.count}` : `${page.count} job${page.count === 1 ? "" : "s"}`;
    document.getElementById("jobs-updated").textContent = `updated ${new Date().toLocaleTimeString()}`;
    showError(null);
  } catch (error) {
    showError(error);
  }
  timer = setTimeout(refresh, REFRESH_MS);
}

refresh();
