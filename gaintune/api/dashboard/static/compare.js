// Two or more finished jobs: metrics side by side (the best of each row marked) and
// their responses overlaid, one chart per scenario they share.

import { METRICS, el, getJson, jobLabel, number, showError, studyOf } from "./common.js";
import { responseChart } from "./charts.js";

const $ = (id) => document.getElementById(id);
const picked = new Set((new URLSearchParams(location.search).get("ids") || "").split(",").filter(Boolean));

async function loadChoices() {
  // finished jobs that may hold a result: succeeded, and cancelled ones (best so far)
  const [succeeded, cancelled] = await Promise.all([
    getJson("/jobs?state=succeeded&limit=200"), getJson("/jobs?state=cancelled&limit=200"),
  ]);
  const jobs = [...succeeded.data, ...cancelled.data].sort((a, b) => b.created_at.localeCompare(a.created_at));
  $("compare-choices").replaceChildren(...jobs.map((job) =>
    el("label", { class: "choice" },
      el("input", { type: "checkbox", name: "job", value: job.id, checked: picked.has(job.id) }),
      ` ${jobLabel(job)} · ${studyOf(job)} · J ${number(job.best_objective)}`)));
  if (jobs.length === 0) $("compare-choices").append(el("p", { class: "muted" }, "no finished jobs yet"));
}

// The best (lowest) value of a row; every metric here is better when smaller.
function bestIndex(values) {
  let best = -1;
  values.forEach((v, i) => {
    if (typeof v === "number" && Number.isFinite(v) && (best < 0 || v < values[best])) best = i;
  });
  return best;
}

function metricsTable(entries) {
  const scenarios = [...new Set(entries.flatMap((e) => Object.keys(e.result.scenarios)))];
  const rows = [];
  const overall = entries.map((e) => e.result.best_objective);
  rows.push(row("objective", "J (aggregate)", overall));
  for (const scenario of scenarios) {
    rows.push(el("tr", { class: "group" }, el("th", { colspan: entries.length + 1 }, scenario)));
    for (const [key, label] of METRICS) {
      rows.push(row(`${scenario}/${key}`, label, entries.map((e) => e.result.scenarios[scenario]?.[key] ?? null)));
    }
  }
  $("compare-metrics").replaceChildren(
    el("thead", {}, el("tr", {}, el("th", {}, ""), entries.map((e) => el("th", {}, el("a", { href: `/ui/jobs/${e.job.id}` }, jobLabel(e.job)))))),
    el("tbody", {}, rows));
}

function row(key, label, values) {
  const best = bestIndex(values);
  return el("tr", { "data-row": key }, el("th", {}, label),
    values.map((v, i) => el("td", { class: i === best ? "num best" : "num", title: i === best ? "best" : null }, number(v), i === best ? " ★" : "")));
}

function overlays(entries) {
  const shared = entries[0].responses.scenarios.map((s) => s.name)
    .filter((name) => entries.every((e) => e.responses.scenarios.some((s) => s.name === name)));
  $("compare-responses").replaceChildren();
  shared.forEach((name, i) => {
    const div = el("div", { class: "chart", id: `compare-response-${i}`, "data-scenario": name });
    $("compare-responses").append(div);
    const runs = entries.map((e) => ({
      job: e.job.id, label: jobLabel(e.job), response: e.responses.scenarios.find((s) => s.name === name),
    }));
    responseChart(div, runs, name);
  });
  if (shared.length === 0) $("compare-responses").append(el("p", { class: "muted" }, "these jobs share no scenario"));
}

async function compare(ids) {
  if (ids.length < 2) {
    showError("pick at least two jobs");
    return;
  }
  const entries = await Promise.all(ids.map(async (id) => {
    const [job, result, responses] = await Promise.all([
      getJson(`/jobs/${id}`), getJson(`/jobs/${id}/result`), getJson(`/jobs/${id}/responses`),
    ]);
    return { job, result, responses };
  }));
  $("comparison").hidden = false;
  metricsTable(entries);
  overlays(entries);
  showError(null);
}

$("compare-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const ids = [...document.querySelectorAll("input[name=job]:checked")].map((c) => c.value);
  const url = new URL(location.href);
  url.searchParams.set("ids", ids.join(","));
  history.replaceState(null, "", url);
  compare(ids).catch(showError);
});

loadChoices().then(() => (picked.size >= 2 ? compare([...picked]) : null)).catch(showError);
