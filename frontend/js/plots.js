// Plotly figures of the dashboard. SVG traces only (type "scatter"): no WebGL contexts.
// Figures are drawn with Plotly.react (in place) and live trends grow with bounded extendTraces.

/* global Plotly */

import { decadeRange, logThin, logTicks, spanDecades } from "./ticks.js";

export const COLORS = {
  fg: "#d7dde4",
  dim: "#8b96a3",
  grid: "#252c35",
  accent: "#4aa3ff",
  measured: "#ffb14a",
  coherence: "#8fd694",
  reference: "#c792ea",
  minor: "#ffd400",
  major: "#ff3b30",
  invalid: "#ff00ff",
  ok: "#3fb950",
};
// 16 colours, one per mode of the demo model before any repeats.
const PALETTE = ["#4aa3ff", "#ffb14a", "#8fd694", "#d08cff", "#ff7b72", "#56d4dd", "#e3b341", "#a5d6ff", "#f778ba", "#b0bec5", "#ff9e3d", "#3fdf9f", "#c9a0ff", "#ff5fa2", "#9fd3ff", "#e6e06a"];
export const color = (i) => PALETTE[i % PALETTE.length];

const CONFIG = { displaylogo: false, responsive: true, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

// Plot text follows the page's root font size, which grows on a wall display, and is never
// below the page's smallest text (13 px, issue 15).
const MIN_TEXT_PX = 13;
function fontPx(scale = 0.8) {
  const root = parseFloat(window.getComputedStyle(document.documentElement).fontSize) || 14;
  return Math.max(MIN_TEXT_PX, Math.round(root * scale));
}

function baseLayout(extra = {}) {
  return {
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "rgba(0,0,0,0)",
    font: { color: COLORS.fg, size: fontPx(), family: "DejaVu Sans, sans-serif" },
    margin: { l: 56, r: 12, t: 18, b: 36 },
    showlegend: false,
    hovermode: "closest",
    ...extra,
  };
}

function axis(extra = {}) {
  return { gridcolor: COLORS.grid, zerolinecolor: COLORS.grid, linecolor: COLORS.grid, automargin: true, ...extra };
}

/**
 * Horizontal gap between subplots, as a fraction of the figure: room for the next cell's
 * y tick labels ("10⁻⁸") and the x labels at both cells' edges, in the page's font size.
 */
function gapFor(el) {
  const width = el.clientWidth || 1000;
  return Math.min(0.2, Math.max(0.08, (6.5 * fontPx()) / width));
}

/** Vertical gap between subplot rows: room for a row's x tick labels above the next row. */
function rowGapFor(el) {
  const height = el.clientHeight || 500;
  return Math.min(0.25, Math.max(0.12, (4.5 * fontPx()) / height));
}

/** A wrapped phase (degrees) with a break at each ±180° wrap instead of a vertical line. */
function breakWraps(x, y) {
  const bx = [];
  const by = [];
  for (let i = 0; i < y.length; i++) {
    if (i && y[i] !== null && y[i - 1] !== null && Math.abs(y[i] - y[i - 1]) > 180) {
      bx.push(x[i]);
      by.push(null);
    }
    bx.push(x[i]);
    by.push(y[i]);
  }
  return [bx, by];
}

function emptyAnnotation(text) {
  return [{ text, showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.5, font: { color: COLORS.dim, size: fontPx(0.95) } }];
}

/** A figure with nothing in it but a sentence. */
export function drawMessage(el, text) {
  Plotly.react(el, [], baseLayout({ xaxis: { visible: false }, yaxis: { visible: false }, annotations: emptyAnnotation(text) }), CONFIG);
}

// ------------------------------------------------------------------ trends

const TREND_ROWS = [
  { key: "amplitude", title: "amplitude" },
  { key: "frequency_hz", title: "f / Hz" },
  { key: "damping_ratio", title: "ζ" },
];

/**
 * Draw the trend figure of one mode: three stacked panels sharing the time axis, with the
 * reference and the alarm limits as horizontal lines.
 * series: {t_s, amplitude, frequency_hz, damping_ratio}; ref: {frequency_hz, damping_ratio};
 * limits: {frequency_hz: [{severity, lo, hi}], damping_ratio: [...]}
 */
export function drawTrend(el, series, { ref = {}, limits = {}, title = "" } = {}) {
  const traces = TREND_ROWS.map((row, i) => ({
    type: "scatter",
    // Markers only while few points: 3 x thousands of SVG markers cost a redraw dearly.
    mode: series.t_s.length > 150 ? "lines" : "lines+markers",
    marker: { size: 3 },
    line: { width: 1.4, color: i === 0 ? COLORS.accent : i === 1 ? COLORS.measured : COLORS.coherence },
    x: series.t_s.slice(),
    y: series[row.key].slice(),
    xaxis: "x",
    yaxis: i === 0 ? "y" : `y${i + 1}`,
    // The tracker reports every few seconds, the amplitude every block: the frequency and
    // damping series have gaps between their points (nulls) that must not hide the line.
    // The amplitude has a value in every block: a null there is samples lost, left as a gap.
    connectgaps: i > 0,
    name: row.title,
    hovertemplate: `t=%{x:.1f} s<br>${row.title}=%{y:.5g}<extra></extra>`,
  }));
  if (series.band) {
    // Long views: the bins' min..max as a band behind the mean.
    TREND_ROWS.forEach((row, i) => {
      const b = series.band[row.key];
      if (!b) return;
      const yaxis = i === 0 ? "y" : `y${i + 1}`;
      const c = traces[i].line.color;
      traces.push(
        { type: "scatter", mode: "lines", x: series.t_s, y: b.max, xaxis: "x", yaxis, connectgaps: true, line: { width: 0, color: c }, hoverinfo: "skip", name: "max" },
        { type: "scatter", mode: "lines", x: series.t_s, y: b.min, xaxis: "x", yaxis, connectgaps: true, line: { width: 0, color: c }, fill: "tonexty", fillcolor: `${c}33`, hoverinfo: "skip", name: "min" },
      );
    });
    for (const t of traces.slice(0, 3)) t.mode = "lines";
  }
  const shapes = [];
  const annotations = [];
  const hline = (yref, y, c, dash, label, below = false) => {
    if (y === null || y === undefined || !Number.isFinite(y)) return;
    shapes.push({ type: "line", xref: "paper", x0: 0, x1: 1, yref, y0: y, y1: y, line: { color: c, width: 1, dash } });
    // The reference is labelled at the right edge, the limits at the left (an upper limit
    // above its line, a lower one below), so close lines stay legible.
    const left = label && label !== "reference";
    if (label) annotations.push({ xref: "paper", x: left ? 0 : 1, xanchor: left ? "left" : "right", yref, y, yanchor: below ? "top" : "bottom", text: label, showarrow: false, font: { color: c, size: fontPx(0.72) } });
  };
  hline("y2", ref.frequency_hz, COLORS.fg, "dot", "reference");
  hline("y3", ref.damping_ratio, COLORS.fg, "dot", "reference");
  for (const [yref, key] of [["y2", "frequency_hz"], ["y3", "damping_ratio"]]) {
    for (const lim of limits[key] || []) {
      const c = lim.severity === "MAJOR" ? COLORS.major : lim.severity === "INVALID" ? COLORS.invalid : COLORS.minor;
      // A damping ratio below zero is no limit anyone can cross from a stable mode.
      const lo = key === "damping_ratio" && lim.lo !== null && lim.lo < 0 ? null : lim.lo;
      hline(yref, lo, c, "dash", lim.severity, true);
      hline(yref, lim.hi, c, "dash", lim.severity);
    }
  }
  // The frequency and damping panels are scaled to the data, the reference and the MINOR
  // limits (shapes would otherwise stretch them to the widest limit); MAJOR lines beyond stay
  // off-screen. Until the tracker has a value, the panels centre on the reference.
  const ranges = {};
  for (const [key, rel] of [["frequency_hz", 0.05], ["damping_ratio", 0.5]]) {
    const vals = series[key].filter((v) => v !== null && Number.isFinite(v));
    const r0 = ref[key];
    if (!vals.length) {
      ranges[key] = Number.isFinite(r0) && r0 ? [r0 * (1 - rel), r0 * (1 + rel)] : undefined;
      continue;
    }
    const pts = [...vals];
    if (Number.isFinite(r0)) pts.push(r0);
    for (const lim of limits[key] || []) {
      if (lim.severity !== "MINOR") continue;
      for (const v of [lim.lo, lim.hi]) if (v !== null && Number.isFinite(v) && !(key === "damping_ratio" && v < 0)) pts.push(v);
    }
    let lo = Math.min(...pts);
    let hi = Math.max(...pts);
    const pad = Math.max((hi - lo) * 0.1, Math.abs(hi) * 1e-4, 1e-12);
    lo -= pad;
    hi += pad;
    ranges[key] = [lo, hi];
  }
  const layout = baseLayout({
    grid: { rows: 3, columns: 1, pattern: "coupled", roworder: "top to bottom" },
    xaxis: axis({ title: { text: "session time / s", standoff: 4 } }),
    yaxis: axis({ title: { text: "amplitude" }, exponentformat: "e" }),
    yaxis2: axis({ title: { text: "f / Hz" }, range: ranges.frequency_hz }),
    yaxis3: axis({ title: { text: "ζ" }, range: ranges.damping_ratio }),
    shapes,
    annotations,
    uirevision: title, // keep the user's zoom while the same mode is shown
  });
  el.dataset.ranges = JSON.stringify(ranges);
  Plotly.react(el, traces, layout, CONFIG);
}

/**
 * Append points to the three trend panels, keeping at most maxPoints. Returns false (and
 * appends nothing) when a point falls outside the fixed frequency/damping ranges: the caller
 * then redraws the figure in full.
 */
export function extendTrend(el, points, maxPoints) {
  if (!points.t_s.length) return true;
  const ranges = JSON.parse(el.dataset.ranges || "{}");
  for (const key of ["frequency_hz", "damping_ratio"]) {
    const r = ranges[key];
    if (r && points[key].some((v) => v !== null && (v < r[0] || v > r[1]))) return false;
  }
  Plotly.extendTraces(
    el,
    {
      x: [points.t_s, points.t_s, points.t_s],
      y: [points.amplitude, points.frequency_hz, points.damping_ratio],
    },
    [0, 1, 2],
    maxPoints,
  );
  return true;
}

// ------------------------------------------------------------------ Bode matrix

/**
 * The 3x3 grid of the paper's Fig. 3: rows excitations (inputs), columns sensors (outputs).
 * cells: Map "input|output" -> {freq_hz, model: [..] | null, measured_freq_hz, measured: [..] | null}
 * quantity: "magnitude" | "phase_deg" | "coherence"
 */
export function drawBode(el, inputs, outputs, cells, quantity) {
  if (!inputs.length || !outputs.length) {
    drawMessage(el, "Select a model in the Models list to see its Bode matrix.");
    return;
  }
  const nr = inputs.length;
  const nc = outputs.length;
  const traces = [];
  const layout = baseLayout({
    grid: { rows: nr, columns: nc, pattern: "independent", roworder: "top to bottom", xgap: gapFor(el), ygap: rowGapFor(el) },
    margin: { l: Math.round(fontPx() * 6), r: 12, t: Math.round(fontPx() * 2.4), b: Math.round(fontPx() * 3.6) },
    annotations: [],
  });
  const ylog = quantity === "magnitude";
  inputs.forEach((inp, i) => {
    outputs.forEach((out, j) => {
      const k = i * nc + j + 1;
      const xa = k === 1 ? "x" : `x${k}`;
      const ya = k === 1 ? "y" : `y${k}`;
      const cell = cells.get(`${inp}|${out}`) || {};
      if (!cells.has(`${inp}|${out}`)) {
        // An empty trace makes Plotly draw the cell's axes.
        traces.push({ type: "scatter", mode: "lines", x: [0.01, 10], y: [null, null], xaxis: xa, yaxis: ya, hoverinfo: "skip" });
        layout.annotations.push({ text: `no ${inp} model`, showarrow: false, xref: `${xa} domain`, yref: `${ya} domain`, x: 0.5, y: 0.5, font: { color: COLORS.dim, size: fontPx(0.8) } });
      }
      const meas = quantity === "coherence" ? cell.coherence : cell.measured;
      if (meas) {
        // Welch bins are linear in frequency: on a log axis they pile up in the top decade and
        // hide the model. Dots are thinned to log-spaced bins (ticks.logThin); coherence is a line.
        const mf = cell.measured_freq_hz || cell.freq_hz;
        const keep = quantity === "coherence" ? null : logThin(mf);
        const x = keep ? keep.map((i) => mf[i]) : mf;
        const y = keep ? keep.map((i) => meas[i]) : meas;
        traces.push({ type: "scatter", mode: quantity === "coherence" ? "lines" : "markers", x, y, xaxis: xa, yaxis: ya, marker: { size: 4, color: COLORS.measured, opacity: 0.8 }, line: { color: COLORS.coherence, width: 1.2 }, name: `measured ${inp}→${out}`, hovertemplate: "%{x:.3g} Hz: %{y:.4g}<extra>measured</extra>" });
      }
      const ref = cell.reference;
      if (ref && ref.values) {
        // The diaggui reference, the third trace: dashed, so it reads apart from model and dots.
        const [rx, ry] = quantity === "phase_deg" ? breakWraps(ref.freq_hz, ref.values) : [ref.freq_hz, ref.values];
        traces.push({ type: "scatter", mode: "lines", x: rx, y: ry, xaxis: xa, yaxis: ya, line: { color: COLORS.reference, width: 1.4, dash: "dash" }, name: `reference ${ref.name} ${inp}→${out}`, hovertemplate: "%{x:.3g} Hz: %{y:.4g}<extra>reference</extra>" });
      }
      // The model's line is drawn over the dots.
      if (cell.model && quantity !== "coherence") {
        const [lx, ly] = quantity === "phase_deg" ? breakWraps(cell.freq_hz, cell.model) : [cell.freq_hz, cell.model];
        traces.push({ type: "scatter", mode: "lines", x: lx, y: ly, xaxis: xa, yaxis: ya, line: { color: COLORS.accent, width: 1.8 }, name: `model ${inp}→${out}`, hovertemplate: "%{x:.3g} Hz: %{y:.4g}<extra>model</extra>" });
      }
      layout[k === 1 ? "xaxis" : `xaxis${k}`] = axis({ type: "log", ...logTicks(), automargin: false, title: i === nr - 1 ? { text: `${out} · f / Hz`, standoff: 2 } : undefined });
      const span = ylog ? spanDecades([...(cell.model || []), ...(cell.measured || []), ...(ref && ref.values ? ref.values : [])]) : 0;
      const empty = !cells.has(`${inp}|${out}`);
      layout[k === 1 ? "yaxis" : `yaxis${k}`] = axis({
        showticklabels: !empty,
        type: ylog ? "log" : "linear",
        ...(ylog ? logTicks(span <= 1.5) : { dtick: quantity === "phase_deg" ? 90 : undefined }),
        automargin: false,
        range: quantity === "coherence" ? [0, 1.02] : quantity === "phase_deg" ? [-190, 190] : undefined,
        title: j === 0 ? { text: `${inp}`, standoff: 2 } : undefined,
      });
    });
  });
  const label = { magnitude: "|H|", phase_deg: "phase / °", coherence: "coherence" }[quantity];
  layout.annotations.push({ text: `${label} — rows: excitation, columns: sensor`, xref: "paper", yref: "paper", x: 0, y: 1.04, xanchor: "left", showarrow: false, font: { color: COLORS.dim, size: fontPx(0.8) } });
  Plotly.react(el, traces, layout, CONFIG);
}

// ------------------------------------------------------------------ Hankel singular values

/**
 * Log-scale singular values, one series per model, each in its own colour with its legend
 * entry (paper Fig. 4). series: [{name, values, color}]; with `order` (one series: an
 * identification's singular values) the values past it are drawn as discarded and the
 * order is marked.
 */
export function drawHsv(el, series, { order = null, label = "index", ytitle = "singular value" } = {}) {
  const drawn = (series || []).filter((s) => s.values && s.values.length);
  if (!drawn.length) {
    drawMessage(el, "Select a model to see its singular values.");
    return;
  }
  const traces = [];
  for (const s of drawn) {
    const x = s.values.map((_, i) => i + 1);
    const kept = s.values.map((v, i) => (order == null || i < order ? v : null));
    traces.push({ type: "scatter", mode: "markers+lines", x, y: kept, marker: { size: 6, color: s.color }, line: { width: 1.4, color: s.color }, name: s.name, legendgroup: s.name, hovertemplate: `σ%{x} = %{y:.4g}<extra>${s.name}</extra>` });
    if (order != null) {
      const dropped = s.values.map((v, i) => (i >= order ? v : null));
      traces.push({ type: "scatter", mode: "markers", x, y: dropped, marker: { size: 6, color: COLORS.dim, symbol: "circle-open" }, name: `${s.name}: discarded`, legendgroup: s.name, hovertemplate: `σ%{x} = %{y:.4g}<extra>discarded</extra>` });
    }
  }
  const shapes = [];
  const annotations = [];
  if (order != null) {
    shapes.push({ type: "line", xref: "x", x0: order + 0.5, x1: order + 0.5, yref: "paper", y0: 0, y1: 1, line: { color: COLORS.minor, width: 1.5, dash: "dash" } });
    annotations.push({ xref: "x", x: order + 0.5, yref: "paper", y: 1, yanchor: "bottom", text: `order ${order}`, showarrow: false, font: { color: COLORS.minor, size: fontPx(0.8) } });
  }
  const all = drawn.flatMap((s) => s.values);
  Plotly.react(
    el,
    traces,
    baseLayout({
      showlegend: true,
      legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: fontPx() } },
      margin: { l: 56, r: 12, t: Math.round(fontPx() * 2.6), b: 36 },
      xaxis: axis({ title: { text: label }, rangemode: "tozero" }),
      yaxis: axis({ type: "log", ...logTicks(spanDecades(all) <= 2), range: decadeRange(all), title: { text: ytitle } }),
      shapes,
      annotations,
    }),
    CONFIG,
  );
}

// ------------------------------------------------------------------ actuator -> mode

/**
 * |H| from each actuator (one panel per input) to each estimated mode (a trace per mode),
 * Fig. 6; the trace numbered `selected` (the mode chosen in the table) is drawn bold.
 */
export function drawModal(el, resp, modeLabels, selected = null) {
  const nIn = resp.inputs.length;
  if (!nIn || !resp.magnitude) {
    drawMessage(el, "No modal transfer functions for this model.");
    return;
  }
  const traces = [];
  // The legend is the page's own (a compact mode picker under the figure).
  const layout = baseLayout({ grid: { rows: 1, columns: nIn, pattern: "independent", xgap: gapFor(el) }, showlegend: false, margin: { l: Math.round(fontPx() * 5), r: 12, t: 18, b: Math.round(fontPx() * 3.4) } });
  resp.inputs.forEach((inp, j) => {
    const k = j + 1;
    const xa = k === 1 ? "x" : `x${k}`;
    const ya = k === 1 ? "y" : `y${k}`;
    // The selected mode is drawn last, on top of the others.
    const order = resp.magnitude.map((_, s) => s).filter((s) => s !== selected);
    if (selected !== null && selected < resp.magnitude.length) order.push(selected);
    order.forEach((s) => {
      const rows = resp.magnitude[s];
      traces.push({
        type: "scatter",
        mode: "lines",
        x: resp.freq_hz,
        y: rows[j],
        xaxis: xa,
        yaxis: ya,
        // The mode selected in the table stands out; the others step back.
        line: { width: s === selected ? 3 : selected === null ? 1.3 : 0.9, color: color(s) },
        opacity: selected === null || s === selected ? 1 : 0.3,
        name: modeLabels[s] ?? `state ${s}`,
        legendgroup: String(s),
        showlegend: j === 0,
        hovertemplate: `${modeLabels[s] ?? s}: %{y:.3g} at %{x:.3g} Hz<extra>${inp}</extra>`,
      });
    });
    layout[k === 1 ? "xaxis" : `xaxis${k}`] = axis({ type: "log", ...logTicks(), automargin: false, title: { text: `${inp} · f / Hz`, standoff: 2 } });
    // Decade ticks only: the "2" and "5" in between crowded three narrow panels.
    const all = resp.magnitude.flatMap((rows) => rows[j]);
    layout[k === 1 ? "yaxis" : `yaxis${k}`] = axis({ type: "log", automargin: false, ...logTicks(spanDecades(all) <= 2), range: decadeRange(all), title: j === 0 ? { text: "|H|" } : undefined });
  });
  Plotly.react(el, traces, layout, CONFIG);
}

/** Resize every figure (after a layout change). */
export function resizeAll(els) {
  for (const el of els) if (el && el.data) Plotly.Plots.resize(el);
}
