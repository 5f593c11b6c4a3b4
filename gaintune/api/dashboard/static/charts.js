// Charts with plotly.js (served from the plotly wheel, window.Plotly). Each trace
// carries `meta: {job, joint, signal}` so that what is drawn can be traced to the API's
// data (the browser tests compare them).

const CONFIG = { responsive: true, displaylogo: false };

// Plotly reads a title's, legend's or annotation's text as pseudo-HTML (<a href> is a
// live link, <br> a break): user text (a scenario, joint or robot name) goes in
// with its markup characters as entities, so it shows as written and links nowhere.
export function plotlyText(text) {
  return String(text).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
}
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf"];

// The API serves angles in rad; the dashboard shows degrees, as the CLI and reports do.
export const DEG_PER_RAD = 180 / Math.PI;
const degrees = (values) => values.map((v) => (v === null ? null : v * DEG_PER_RAD));

// Best-so-far J on its own log axis (left) and the population's mean J on another
// (right): on one axis the mean, often orders of magnitude above, flattens the best.
export function convergenceChart(div, history) {
  const x = history.map((h) => h.iteration);
  const data = [
    { x, y: history.map((h) => h.best_objective), name: "best-so-far J", mode: "lines+markers", line: { color: COLORS[0] }, meta: { signal: "best_objective" } },
    { x, y: history.map((h) => h.mean_objective), name: "mean J (right axis)", mode: "lines", yaxis: "y2", line: { dash: "dot", color: COLORS[4] }, meta: { signal: "mean_objective" } },
  ];
  const layout = {
    margin: { t: 10, r: 70, b: 40, l: 70 },
    height: 300,
    xaxis: { title: { text: "iteration (count)" } },
    yaxis: { title: { text: "best-so-far J (dimensionless)" }, type: "log", color: COLORS[0], nticks: 6, tickformat: ".3~s" },
    yaxis2: { title: { text: "mean J (dimensionless)" }, type: "log", overlaying: "y", side: "right", showgrid: false, color: COLORS[4], nticks: 6, tickformat: ".3~s" },
    legend: { orientation: "h" },
  };
  window.Plotly.react(div, data, layout, CONFIG);
}

// One scenario's responses in three panels on one time axis: joint angle and reference
// (deg), the tracking error's magnitude (deg, its own log axis: a 0.01 deg error is not
// drowned by the step) and the torque command (Nm) with its limits as dashed lines.
// `runs` is [{job, label, response}], `response` one entry of GET /jobs/{id}/responses.
export function responseChart(div, runs, title) {
  const data = [];
  const limits = new Map(); // limit (Nm) -> colour of the first trace held by it
  runs.forEach((run, i) => {
    const color = COLORS[i % COLORS.length];
    const { response } = run;
    const joints = runs.length === 1 && response.joints ? Object.entries(response.joints) : [[response.joint, response.trace]];
    joints.forEach(([joint, trace], j) => {
      const shade = joints.length > 1 ? COLORS[j % COLORS.length] : color;
      const suffix = joints.length > 1 ? ` ${plotlyText(joint)}` : "";
      const group = `${run.job}${joint}`;
      if (i === 0) {
        data.push({
          x: response.time_s, y: degrees(trace.reference_rad), name: `reference${suffix}`, mode: "lines",
          line: { color: "#000", dash: "dash", width: 1 }, meta: { job: run.job, joint, signal: "reference_deg" },
        });
      }
      data.push({
        x: response.time_s, y: degrees(trace.position_rad), name: `${plotlyText(run.label)}${suffix}`, mode: "lines",
        line: { color: shade, width: 1.5 }, legendgroup: group, meta: { job: run.job, joint, signal: "position_deg" },
      });
      // |error| on a log axis: the step's transient and a 0.01 deg steady-state error
      // both readable (a linear axis is scaled to the step); exact zeros are gaps
      const error = trace.reference_rad.map((r, k) => {
        const q = trace.position_rad[k];
        return r === null || q === null ? null : Math.abs(r - q) * DEG_PER_RAD;
      });
      data.push({
        x: response.time_s, y: error, name: `${plotlyText(run.label)}${suffix} |error|`, mode: "lines", yaxis: "y2",
        line: { color: shade, width: 1 }, legendgroup: group, showlegend: false, meta: { job: run.job, joint, signal: "abs_error_deg" },
      });
      data.push({
        x: response.time_s, y: trace.torque_nm, name: `${plotlyText(run.label)}${suffix} torque`, mode: "lines", yaxis: "y3",
        line: { color: shade, width: 1 }, legendgroup: group, showlegend: false, meta: { job: run.job, joint, signal: "torque_nm" },
      });
      const limit = trace.torque_limit_nm;
      if (Number.isFinite(limit) && !limits.has(limit)) limits.set(limit, { shade, joint, job: run.job });
    });
  });
  const times = runs.flatMap((run) => [run.response.time_s[0], run.response.time_s[run.response.time_s.length - 1]]);
  const span = [Math.min(...times), Math.max(...times)];
  for (const [limit, { shade, joint, job }] of limits) {
    data.push({
      x: [span[0], span[1], null, span[0], span[1]], y: [limit, limit, null, -limit, -limit],
      name: `torque limit ±${limit.toPrecision(3)} Nm`, mode: "lines", yaxis: "y3", hoverinfo: "name",
      line: { color: limits.size > 1 ? shade : "#b54708", dash: "dashdot", width: 1 },
      meta: { job, joint, signal: "torque_limit_nm", limit_nm: limit },
    });
  }
  const layout = {
    title: { text: plotlyText(title), font: { size: 14 } },
    margin: { t: 40, r: 10, b: 40, l: 70 },
    height: 640,
    xaxis: { title: { text: "time (s)" }, anchor: "y3" },
    yaxis: { title: { text: "angle (deg)" }, domain: [0.6, 1] },
    yaxis2: { title: { text: "|error| (deg, log)" }, domain: [0.31, 0.54], type: "log", exponentformat: "power" },
    yaxis3: { title: { text: "torque (Nm)" }, domain: [0, 0.25] },
    legend: { orientation: "h", y: -0.12 },
  };
  window.Plotly.react(div, data, layout, CONFIG);
}

// NSGA-II's front: rise time against overshoot, coloured by steady-state error.
export function paretoChart(div, front, onSelect) {
  const data = [{
    x: front.map((p) => p.rise_time_s),
    y: front.map((p) => p.overshoot_pct),
    mode: "markers",
    marker: { size: 10, color: front.map((p) => p.steady_state_error_deg), colorscale: "Viridis", showscale: true, colorbar: { title: { text: "e_ss (deg)" } } },
    customdata: front.map((_, i) => i),
    meta: { signal: "pareto_front" },
    hovertemplate: "t_r %{x:.4g} s<br>M_p %{y:.4g} %<extra></extra>",
  }];
  const layout = {
    margin: { t: 10, r: 10, b: 40, l: 60 },
    height: 340,
    xaxis: { title: { text: "rise time (s)" } },
    yaxis: { title: { text: "overshoot (%)" } },
  };
  window.Plotly.react(div, data, layout, CONFIG);
  div.removeAllListeners?.("plotly_click");
  div.on("plotly_click", (event) => onSelect(front[event.points[0].customdata], event.points[0].customdata));
}
