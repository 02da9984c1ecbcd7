// The Compare panel's overlaid figures: Fig. 3 (both Bode matrices in one grid, model A solid,
// B dashed) and Fig. 6 (actuator to each estimated mode of both, a matched pair in one colour).
// SVG scatter traces only, as plots.js; text never below 13 px.

/* global Plotly */

import { COLORS, color } from "../plots.js";
import { decadeRange, logTicks, spanDecades } from "../ticks.js";
import { fmt } from "../ui.js";

const CONFIG = { displaylogo: false, responsive: true, modeBarButtonsToRemove: ["lasso2d", "select2d"] };
export const DASH = { a: "solid", b: "dash" };
export const SIDE_COLOR = { a: COLORS.accent, b: COLORS.measured };

function fontPx(scale = 0.8) {
  const root = parseFloat(window.getComputedStyle(document.documentElement).fontSize) || 14;
  return Math.max(13, Math.round(root * scale));
}

function layout(extra) {
  return {
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "rgba(0,0,0,0)",
    font: { color: COLORS.fg, size: fontPx(), family: "DejaVu Sans, sans-serif" },
    hovermode: "closest",
    showlegend: true,
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: fontPx() } },
    ...extra,
  };
}

const axis = (extra = {}) => ({ gridcolor: COLORS.grid, zerolinecolor: COLORS.grid, linecolor: COLORS.grid, automargin: false, ...extra });
const ax = (k, kind) => (k === 1 ? kind : `${kind}${k}`);

/** A legend entry of its own per model (line style and colour), drawn nowhere. */
function legendEntry(cmp, side, lineColor) {
  return { type: "scatter", mode: "lines", x: [null], y: [null], line: { color: lineColor, width: 2, dash: DASH[side] }, name: `${side.toUpperCase()}: ${cmp[side].name}`, hoverinfo: "skip", showlegend: true };
}

/** Fig. 3 overlaid: rows the shared excitations, columns the shared sensors; A solid, B dashed. */
export function drawCompareBode(el, cmp, quantity = "magnitude") {
  const nr = cmp.inputs.length;
  const nc = cmp.outputs.length;
  const traces = [legendEntry(cmp, "a", SIDE_COLOR.a), legendEntry(cmp, "b", SIDE_COLOR.b)];
  const width = el.clientWidth || 1000;
  const lay = layout({
    grid: { rows: nr, columns: nc, pattern: "independent", roworder: "top to bottom", xgap: Math.min(0.2, Math.max(0.08, (6.5 * fontPx()) / width)), ygap: 0.18 },
    margin: { l: Math.round(fontPx() * 6), r: 12, t: Math.round(fontPx() * 3), b: Math.round(fontPx() * 3.6) },
  });
  const ylog = quantity === "magnitude";
  cmp.inputs.forEach((inp, i) => {
    cmp.outputs.forEach((out, j) => {
      const k = i * nc + j + 1;
      const values = [];
      for (const side of ["a", "b"]) {
        const y = cmp[side].response[quantity][j][i];
        values.push(...y);
        traces.push({ type: "scatter", mode: "lines", x: cmp.freq_hz, y, xaxis: ax(k, "x"), yaxis: ax(k, "y"), line: { color: SIDE_COLOR[side], width: 1.6, dash: DASH[side] }, name: `${side.toUpperCase()} ${inp}→${out}`, showlegend: false, hovertemplate: `%{x:.3g} Hz: %{y:.4g}<extra>${side.toUpperCase()} ${inp}→${out}</extra>` });
      }
      lay[ax(k, "xaxis")] = axis({ type: "log", ...logTicks(), title: i === nr - 1 ? { text: `${out} · f / Hz`, standoff: 2 } : undefined });
      lay[ax(k, "yaxis")] = axis({
        type: ylog ? "log" : "linear",
        ...(ylog ? logTicks(spanDecades(values) <= 1.5) : { dtick: 90, range: [-190, 190] }),
        title: j === 0 ? { text: inp, standoff: 2 } : undefined,
      });
    });
  });
  Plotly.react(el, traces, lay, CONFIG);
}

/** Each mode's magnitude from each shared input: sqrt of the sum over its modal states. */
function modeMagnitudes(side) {
  return side.modes.map((md) => {
    const rows = md.states.map((s) => side.modal.magnitude[s]);
    return rows[0].map((col, j) => col.map((_, f) => Math.hypot(...rows.map((r) => r[j][f]))));
  });
}

/**
 * Fig. 6 of both models, one panel per shared input: a matched pair of modes in one colour
 * (A solid, B dashed), an unmatched mode in grey.
 */
export function drawCompareModal(el, cmp) {
  const pairOf = { a: new Map(), b: new Map() };
  cmp.pairs.forEach((p, k) => {
    pairOf.a.set(p.a, k);
    pairOf.b.set(p.b, k);
  });
  const traces = [legendEntry(cmp, "a", COLORS.fg), legendEntry(cmp, "b", COLORS.fg)];
  const width = el.clientWidth || 1000;
  const nIn = cmp.inputs.length;
  const lay = layout({
    grid: { rows: 1, columns: nIn, pattern: "independent", xgap: Math.min(0.2, Math.max(0.08, (6.5 * fontPx()) / width)) },
    margin: { l: Math.round(fontPx() * 5), r: 12, t: Math.round(fontPx() * 3), b: Math.round(fontPx() * 3.4) },
  });
  const all = [];
  for (const side of ["a", "b"]) {
    const mags = modeMagnitudes(cmp[side]);
    cmp[side].modes.forEach((md, m) => {
      const k = pairOf[side].get(m);
      const c = k === undefined ? COLORS.dim : color(k);
      const label = `${side.toUpperCase()} mode ${md.index} ${fmt(md.frequency_hz, 3)} Hz${k === undefined ? " (unmatched)" : ""}`;
      cmp.inputs.forEach((inp, j) => {
        all.push(...mags[m][j]);
        traces.push({ type: "scatter", mode: "lines", x: cmp.freq_hz, y: mags[m][j], xaxis: ax(j + 1, "x"), yaxis: ax(j + 1, "y"), line: { color: c, width: 1.3, dash: DASH[side] }, opacity: k === undefined ? 0.6 : 1, name: label, showlegend: false, hovertemplate: `${label}: %{y:.3g} at %{x:.3g} Hz<extra>${inp}</extra>` });
      });
    });
  }
  cmp.inputs.forEach((inp, j) => {
    lay[ax(j + 1, "xaxis")] = axis({ type: "log", ...logTicks(), title: { text: `${inp} · f / Hz`, standoff: 2 } });
    lay[ax(j + 1, "yaxis")] = axis({ type: "log", ...logTicks(false), range: decadeRange(all), title: j === 0 ? { text: "|H| to mode" } : undefined });
  });
  Plotly.react(el, traces, lay, CONFIG);
}
