// One job: live progress and convergence while it runs; gains, metrics, responses,
// robustness and the Pareto front once it has a result.

import {
  ApiError, METRICS, download, duration, el, getJson, isFinished, jobSeconds, localTime,
  number, progressOf, showError, stateBadge, studyOf,
} from "./common.js";
import { convergenceChart, paretoChart, responseChart } from "./charts.js";

const POLL_MS = 500;
const jobId = decodeURIComponent(location.pathname.split("/").pop());
const $ = (id) => document.getElementById(id);
let resultShown = false;

document.title = `gaintune: job ${jobId.slice(0, 8)}`;
$("job-id").textContent = jobId;

function eta(job, history) {
  if (job.state !== "running" || history.length === 0) return "";
  const last = history[history.length - 1];
  const remaining = job.progress.total - last.iteration;
  if (remaining <= 0) return "finishing (measuring the margins of the best gains)";
  return `ETA ${duration((last.elapsed_s / last.iteration) * remaining)}`;
}

function showJob(job, history) {
  $("job-state").replaceWith(Object.assign(stateBadge(job), { id: "job-state" }));
  const request = job.request || {};
  const items = [
    ["controller", job.controller], ["study", studyOf(job)], ["optimiser", job.optimizer],
    ["budget", `${job.particles ?? "?"} candidates × ${job.progress.total} iterations`],
    ["seed", request.seed ?? "the study's"], ["best J", number(job.best_objective)],
    ["created", localTime(job.created_at)], ["duration", duration(jobSeconds(job))],
    ["attempts", job.attempts],
  ];
  $("job-summary").replaceChildren(...items.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, String(v))]));
  const progress = $("job-progress");
  progress.max = job.progress.total;
  progress.value = job.progress.iteration;
  const done = `${job.progress.iteration} / ${job.progress.total} iterations (${Math.round(100 * progressOf(job))} %)`;
  $("progress-text").textContent = job.phase ? `${job.phase} ${done}` : done;
  $("job-eta").textContent = eta(job, history);
  $("job-error").hidden = !job.error;
  $("job-error").textContent = job.error ? `error: ${job.error}` : "";
  convergenceChart($("convergence"), history);
}

async function poll() {
  try {
    // The job first, then its history: a worker writes an iteration's history before it
    // marks the job finished, so a history read after a finished job is complete. Read
    // together, a history served first could miss the last iterations, and the page,
    // which stops polling once the job is finished, would keep showing them missing.
    const job = await getJson(`/jobs/${jobId}`);
    const history = await getJson(`/jobs/${jobId}/history`);
    showJob(job, history.data);
    showError(null);
    if (isFinished(job.state)) {
      if (!resultShown) await showResult(job);
      return;
    }
  } catch (error) {
    showError(error);
    if (error instanceof ApiError && error.status === 404) return;
  }
  setTimeout(poll, POLL_MS);
}

async function showResult(job) {
  resultShown = true;
  let result;
  try {
    result = await getJson(`/jobs/${jobId}/result`);
  } catch (error) {
    if (error instanceof ApiError && error.status === 409) return; // failed before any result
    throw error;
  }
  $("result").hidden = false;
  const controllers = await getJson("/controllers");
  const declared = controllers.find((c) => c.name === job.controller)?.gains || [];
  const toolbox = controllers.filter((c) => c.ros2_control).map((c) => c.name);
  showGains(result, declared);
  showMetrics(result);
  showConstraints(result);
  showRobustness(result);
  showPareto(result, declared);
  setUpDownloads(job, toolbox);
  await showResponses(job);
}

function gainRows(gains, declared) {
  const units = Object.fromEntries(declared.map((g) => [g.name, g.unit]));
  return Object.entries(gains).map(([name, value]) =>
    el("tr", { "data-gain": name }, el("th", {}, name), el("td", { class: "num" }, number(value, 6)), el("td", {}, units[name] || "")));
}

function showGains(result, declared) {
  $("gains-table").replaceChildren(
    el("thead", {}, el("tr", {}, el("th", {}, "gain"), el("th", {}, "value"), el("th", {}, "unit"))),
    el("tbody", {}, gainRows(result.best_gains, declared)));
}

function metricsTable(table, scenarios) {
  const names = Object.keys(scenarios);
  table.replaceChildren(
    el("thead", {}, el("tr", {}, el("th", {}, "metric"), names.map((n) => el("th", {}, n)))),
    el("tbody", {}, METRICS.map(([key, label]) =>
      el("tr", { "data-metric": key }, el("th", {}, label),
        names.map((n) => el("td", { class: "num" }, number(scenarios[n][key]))))),
    el("tr", {}, el("th", {}, "ran to the end"), names.map((n) => el("td", {}, scenarios[n].success ? "yes" : "no")))));
}

function showMetrics(result) {
  metricsTable($("metrics-table"), result.scenarios);
  if (result.validation) {
    const table = el("table", { id: "validation-table", class: "data" });
    $("metrics-table").after(el("h3", {}, `Held-out validation scenarios (J = ${number(result.validation.objective)})`), table);
    metricsTable(table, result.validation.scenarios);
  }
}

function showConstraints(result) {
  if (!result.constraints) return;
  $("constraints-section").hidden = false;
  const c = result.constraints;
  const misses = Object.entries(c.misses || {}).flatMap(([name, perScenario]) =>
    Object.entries(perScenario).filter(([, by]) => by > 0).map(([scenario, by]) =>
      el("li", {}, `${name} on ${scenario}: missed by ${number(by)}`)));
  $("constraints").replaceChildren(
    el("p", {}, c.satisfied ? "Every constraint is met on every training scenario." : `Not met (violation ${number(c.violation)}):`),
    ...(misses.length ? [el("ul", {}, misses)] : []));
}

// The cells of `gaintune robustness` and report.md (report/tables.py: margin_cells).
function margin(entry, digits = 3) {
  if (!entry) return "-";
  const text = number(entry.value, digits);
  return entry.at_limit ? `>=${text}` : text;
}

function marginCells(entry) {
  const delay = entry.delay_margin;
  if (delay.steps === null) return ["fails nominally", "-", "-", "-", "-", "-", "-"];
  const at = delay.at_limit ? ">=" : "";
  return [
    `${at}${delay.steps} (${at}${number(delay.ms, 3)} ms)`,
    margin(entry.gain_margin.low), margin(entry.gain_margin.high),
    margin(entry.inertia_mismatch.low), margin(entry.inertia_mismatch.high),
    margin(entry.payload_kg), margin(entry.noise_floor_snr_db),
  ];
}

function showRobustness(result) {
  if (!result.robustness) return;
  $("robustness-section").hidden = false;
  const headers = ["scenario", "delay margin", "gain low", "gain high", "b0 low", "b0 high", "payload (kg)", "SNR floor (dB)"];
  $("robustness-table").replaceChildren(
    el("thead", {}, el("tr", {}, headers.map((h) => el("th", {}, h)))),
    el("tbody", {}, Object.entries(result.robustness).map(([name, entry]) =>
      el("tr", { "data-scenario": name }, el("th", {}, name), marginCells(entry).map((c) => el("td", { class: "num" }, c))))));
}

function showPareto(result, declared) {
  const front = result.pareto_front || [];
  if (front.length === 0) return;
  $("pareto-section").hidden = false;
  paretoChart($("pareto"), front, (point, index) => {
    $("pareto-selection").replaceChildren(
      el("h3", {}, `Point ${index + 1} of ${front.length}`),
      el("p", {}, `rise time ${number(point.rise_time_s)} s, overshoot ${number(point.overshoot_pct)} %, ` +
        `steady-state error ${number(point.steady_state_error_deg)} deg`),
      el("table", { class: "data", id: "pareto-gains" }, el("tbody", {}, gainRows(point.gains, declared))));
  });
}

function setUpDownloads(job, toolbox) {
  $("download-gains").onclick = () => download(`/jobs/${jobId}/gains.yaml`).catch(showError);
  // only control_toolbox's own law exports: other gains would run another law on the robot
  const exports = toolbox.includes(job.controller);
  $("download-ros2").disabled = !exports;
  $("ros2-node").disabled = !exports;
  $("download-note").textContent = exports ? "" :
    `${job.controller} gains do not export to ros2_control (its law is not control_toolbox's PID): tune ${toolbox.join(" or ")}`;
  $("download-ros2").onclick = () =>
    download(`/jobs/${jobId}/ros2_control.yaml?node=${encodeURIComponent($("ros2-node").value)}`).catch(showError);
}

async function showResponses(job) {
  try {
    const responses = await getJson(`/jobs/${jobId}/responses`);
    const charts = responses.scenarios.map((response, i) => {
      const div = el("div", { class: "chart", id: `response-${i}`, "data-scenario": response.name });
      $("responses").append(div);
      const title = `${response.name}${response.role === "validation" ? " (held out)" : ""}: ${response.robot} ${response.joint}`;
      responseChart(div, [{ job: job.id, label: job.controller.toUpperCase(), response }], title);
      return div;
    });
    $("responses-status").textContent = `${charts.length} scenario${charts.length === 1 ? "" : "s"}, ${responses.max_points} points at most per trace`;
  } catch (error) {
    $("responses-status").textContent = `responses unavailable: ${error.message}`;
  }
}

poll();
