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

export function convergenceChart(div, history) {
  const x = history.map((h) => h.iteration);
  const data = [
    { x, y: history.map((h) => h.best_objective), name: "best J", mode: "lines+markers", meta: { signal: "best_objective" } },
    { x, y: history.map((h) => h.mean_objective), name: "mean J", mode: "lines", line: { dash: "dot" }, meta: { signal: "mean_objective" } },
  ];
  const layout = {
    margin: { t: 10, r: 10, b: 40, l: 60 },
    height: 300,
    xaxis: { title: { text: "iteration" } },
    yaxis: { title: { text: "J" }, type: "log" },
    legend: { orientation: "h" },
  };
  window.Plotly.react(div, data, layout, CONFIG);
}

// One scenario's responses: joint angle and reference above, torque command below.
// `runs` is [{job, label, response}], `response` one entry of GET /jobs/{id}/responses.
export function responseChart(div, runs, title) {
  const data = [];
  runs.forEach((run, i) => {
    const color = COLORS[i % COLORS.length];
    const { response } = run;
    const joints = runs.length === 1 && response.joints ? Object.entries(response.joints) : [[response.joint, response.trace]];
    joints.forEach(([joint, trace], j) => {
      const shade = joints.length > 1 ? COLORS[j % COLORS.length] : color;
      const suffix = joints.length > 1 ? ` ${plotlyText(joint)}` : "";
      if (i === 0) {
        data.push({
          x: response.time_s, y: trace.reference_rad, name: `reference${suffix}`, mode: "lines",
          line: { color: "#000", dash: "dash", width: 1 }, meta: { job: run.job, joint, signal: "reference_rad" },
        });
      }
      data.push({
        x: response.time_s, y: trace.position_rad, name: `${plotlyText(run.label)}${suffix}`, mode: "lines",
        line: { color: shade, width: 1.5 }, legendgroup: `${run.job}${joint}`, meta: { job: run.job, joint, signal: "position_rad" },
      });
      data.push({
        x: response.time_s, y: trace.torque_nm, name: `${plotlyText(run.label)}${suffix} torque`, mode: "lines", yaxis: "y2",
        line: { color: shade, width: 1 }, legendgroup: `${run.job}${joint}`, showlegend: false, meta: { job: run.job, joint, signal: "torque_nm" },
      });
    });
  });
  const layout = {
    title: { text: plotlyText(title), font: { size: 14 } },
    margin: { t: 40, r: 10, b: 40, l: 60 },
    height: 420,
    xaxis: { title: { text: "time (s)" }, anchor: "y2" },
    yaxis: { title: { text: "joint angle (rad)" }, domain: [0.42, 1] },
    yaxis2: { title: { text: "torque (Nm)" }, domain: [0, 0.34] },
    legend: { orientation: "h", y: -0.15 },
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
