// Two or more finished jobs: gains, metrics and robustness margins side by side (the
// better value of a row marked where they differ) and their responses overlaid, one
// chart per scenario they share.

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

// The rows' better value, marked only where the jobs differ: each metric is better when
// lower; a margin better when it reaches further (a higher delay, gain-high, b0-high
// or payload margin; a lower gain-low, b0-low or SNR floor); gains have no better side.
// Values are compared as shown (4 significant digits), a missing one (a rise never
// reached, a nominal failure) as the worst.
const shown = (v) => (typeof v === "number" && Number.isFinite(v) ? Number(number(v)) : null);

function betterIndices(values, better) {
  if (!better) return [];
  const keys = values.map(shown);
  if (keys.every((k) => k === keys[0])) return []; // a tie: nothing is better
  const present = keys.filter((k) => k !== null);
  const best = better === "higher" ? Math.max(...present) : Math.min(...present);
  return keys.flatMap((k, i) => (k === best ? [i] : []));
}

// A margin as `gaintune robustness` prints it (report/tables.py: margin_cells).
function marginText(entry) {
  if (!entry) return "-";
  const text = number(entry.value, 3);
  return entry.at_limit ? `>=${text}` : text;
}

const MARGINS = [
  ["delay", "delay margin (control periods)", "higher", (r) => r.delay_margin],
  ["gain_low", "gain margin low (x)", "lower", (r) => r.gain_margin.low],
  ["gain_high", "gain margin high (x)", "higher", (r) => r.gain_margin.high],
  ["b0_low", "b0 (inertia) low (x)", "lower", (r) => r.inertia_mismatch.low],
  ["b0_high", "b0 (inertia) high (x)", "higher", (r) => r.inertia_mismatch.high],
  ["payload", "payload (kg)", "higher", (r) => r.payload_kg],
  ["snr_floor", "SNR floor (dB)", "lower", (r) => r.noise_floor_snr_db],
];

function marginCell(key, entry) {
  if (!entry) return { value: null, text: "-" };
  if (key !== "delay") return { value: entry.value, text: marginText(entry) };
  if (entry.steps === null) return { value: null, text: "fails nominally" };
  const at = entry.at_limit ? ">=" : "";
  return { value: entry.steps, text: `${at}${entry.steps} (${at}${number(entry.ms, 3)} ms)` };
}

function group(title, width) {
  return el("tr", { class: "group" }, el("th", { colspan: width + 1 }, title));
}

function comparisonTable(entries, declared) {
  const width = entries.length;
  const rows = [group("Best gains", width)];
  const units = Object.fromEntries(declared.flatMap((c) => c.gains.map((g) => [`${c.name}/${g.name}`, g.unit])));
  const gains = [...new Set(entries.flatMap((e) => Object.keys(e.result.best_gains)))];
  for (const gain of gains) {
    const cells = entries.map((e) => {
      const value = e.result.best_gains[gain];
      const unit = units[`${e.job.controller}/${gain}`];
      return { value: value ?? null, text: value === undefined ? "—" : `${number(value, 6)}${unit ? ` ${unit}` : ""}` };
    });
    rows.push(row(`gain/${gain}`, gain, cells, null));
  }
  rows.push(group("Metrics", width));
  rows.push(row("objective", "J (aggregate)", entries.map((e) => cell(e.result.best_objective)), "lower"));
  const scenarios = [...new Set(entries.flatMap((e) => Object.keys(e.result.scenarios)))];
  for (const scenario of scenarios) {
    rows.push(group(scenario, width));
    for (const [key, label] of METRICS) {
      rows.push(row(`${scenario}/${key}`, label, entries.map((e) => cell(e.result.scenarios[scenario]?.[key] ?? null)), "lower"));
    }
  }
  const measured = [...new Set(entries.flatMap((e) => Object.keys(e.result.robustness || {})))];
  for (const scenario of measured) {
    rows.push(group(`Robustness margins: ${scenario}`, width));
    for (const [key, label, better, pick] of MARGINS) {
      const cells = entries.map((e) => {
        const margins = e.result.robustness?.[scenario];
        return margins ? marginCell(key, pick(margins)) : { value: null, text: "not measured" };
      });
      rows.push(row(`margin/${scenario}/${key}`, label, cells, better));
    }
  }
  $("compare-metrics").replaceChildren(
    el("thead", {}, el("tr", {}, el("th", {}, ""), entries.map((e) => el("th", {}, el("a", { href: `/ui/jobs/${e.job.id}` }, jobLabel(e.job)))))),
    el("tbody", {}, rows));
}

function cell(value) {
  return { value, text: number(value) };
}

function row(key, label, cells, better) {
  const marked = new Set(betterIndices(cells.map((c) => c.value), better));
  return el("tr", { "data-row": key }, el("th", {}, label),
    cells.map((c, i) => el("td", { class: marked.has(i) ? "num best" : "num", title: marked.has(i) ? "better" : null }, c.text, marked.has(i) ? " ★" : "")));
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
  const declared = await getJson("/controllers");
  $("comparison").hidden = false;
  comparisonTable(entries, declared);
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
