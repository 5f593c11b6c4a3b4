// The submit form, built from GET /controllers and GET /scenarios; the API's 422
// `detail` is shown beside the field it names.

import { ApiError, el, getJson, sendJson, showError } from "./common.js";

const $ = (id) => document.getElementById(id);
const form = $("submit-form");
const DEFAULT_STUDY = "examples/quick";

function options(select, entries, selected) {
  select.replaceChildren(...entries.map(([value, label]) => el("option", { value, selected: value === selected }, label)));
}

async function build() {
  const [controllers, catalogue] = await Promise.all([getJson("/controllers"), getJson("/scenarios")]);
  options($("controller"), controllers.map((c) => [c.name, `${c.name}: ${c.title}`]), "pid");
  options($("study"), catalogue.studies.map((s) => [s, s]), DEFAULT_STUDY);
  options($("optimizer"), [["", "the study's"], ...Object.keys(catalogue.optimizers).map((o) => [o, o])], "");
  $("weights").replaceChildren(...Object.keys(catalogue.weights).map((name) =>
    el("div", { class: "field", "data-field": `weights.${name}` },
      el("label", { for: `weight-${name}` }, name),
      el("input", { id: `weight-${name}`, name: `weights.${name}`, type: "number", step: "any", min: 0 }),
      el("span", { class: "field-error" }))));
  const showStudy = () => showStudySettings(catalogue.study_settings?.[$("study").value], catalogue.weights);
  $("study").addEventListener("change", showStudy);
  showStudy();
}

// A blank field keeps the chosen study's value: the placeholders show those values (the
// objective's own defaults for a weight the study does not set), and follow the study.
function showStudySettings(study, defaultWeights) {
  const perJoint = study && study.strategy !== "shared" ? " per joint" : "";
  $("iterations").placeholder = study ? `${study.iterations}${perJoint}` : "the study's";
  $("particles").placeholder = study ? String(study.particles) : "the study's";
  $("seed").placeholder = study ? String(study.seed) : "the study's";
  $("optimizer").querySelector('option[value=""]').textContent = study ? `the study's (${study.optimizer})` : "the study's";
  for (const [name, value] of Object.entries(defaultWeights)) {
    $(`weight-${name}`).placeholder = String(study?.weights[name] ?? value);
  }
  $("study-settings").textContent = study
    ? `${study.optimizer}, ${study.particles} particles × ${study.iterations} iterations${perJoint}, seed ${study.seed}` +
      `, for ${study.controllers.join(", ")}${study.robustness ? "" : ", no margins measured"}`
    : "";
}

function request() {
  const body = { controller: form.elements.controller.value, study: form.elements.study.value };
  if (form.elements.optimizer.value) body.optimizer = form.elements.optimizer.value;
  for (const name of ["iterations", "particles", "seed"]) {
    const text = form.elements[name].value.trim();
    if (text !== "") body[name] = Number(text);
  }
  const weights = {};
  for (const input of $("weights").querySelectorAll("input")) {
    if (input.value.trim() !== "") weights[input.name.slice("weights.".length)] = Number(input.value);
  }
  if (Object.keys(weights).length) body.weights = weights;
  return body;
}

function clearErrors() {
  for (const slot of form.querySelectorAll(".field-error")) slot.textContent = "";
  for (const input of form.querySelectorAll("[aria-invalid]")) input.removeAttribute("aria-invalid");
  showError(null);
}

// The closest field a dotted name reaches ("weights.rise_time", then "weights").
function fieldOf(name) {
  const parts = name.split(".");
  for (let n = parts.length; n > 0; n--) {
    const field = form.querySelector(`[data-field="${CSS.escape(parts.slice(0, n).join("."))}"]`);
    if (field) return field;
  }
  return null;
}

function showFieldError(name, message) {
  const field = fieldOf(name);
  if (!field) return false;
  field.querySelector(":scope > .field-error").textContent = message;
  field.querySelector(":scope > input, :scope > select")?.setAttribute("aria-invalid", "true");
  return true;
}

// 422 details: a list of {field, msg} (validation), or one "field: message" string
// (from a study, "study NAME: scenarios.0: field: message": the first part that names a
// field of this form places it).
function showDetail(detail) {
  const items = Array.isArray(detail)
    ? detail.map((d) => [[d.field], `${d.field}: ${d.msg}`])
    : [[String(detail).split(":").slice(0, -1).map((part) => part.trim()), String(detail)]];
  const unplaced = items.filter(([names, message]) => !names.some((name) => showFieldError(name, message)));
  if (unplaced.length) showError(unplaced.map(([, m]) => m).join("; "));
}

form.addEventListener("submit", async (event) => {
  event.preventDefault();
  clearErrors();
  $("submit-button").disabled = true;
  $("submit-status").textContent = "submitting...";
  try {
    const job = await sendJson("POST", "/jobs", request());
    location.assign(`/ui/jobs/${job.id}`);
  } catch (error) {
    $("submit-status").textContent = "";
    if (error instanceof ApiError && error.status === 422) showDetail(error.detail);
    else showError(error);
  } finally {
    $("submit-button").disabled = false;
  }
});

build().catch(showError);
