// The Trend panel: the selected mode's amplitude, tracked frequency and damping, live (from the
// frames, extended in place) or from the server's trend bins.

import { api } from "../api.js";
import { MAX_POINTS } from "../frames.js";
import { drawMessage, drawTrend, extendTrend } from "../plots.js";
import { mark } from "../scheduler.js";
import { QUANTITIES, emptySeries, modelName, state } from "../state.js";
import { $, errorText, fmt, toast } from "../ui.js";

/** About this many points per trend trace on screen (a card is < 1000 px wide). */
const DRAW_POINTS = 1200;

function windowed(b, span) {
  const n = b.t_s.length;
  if (!n) return { series: b, count: 0 };
  const t1 = b.t_s[n - 1];
  let i0 = 0;
  while (i0 < n && b.t_s[i0] < t1 - span) i0++;
  const s = {};
  for (const k of Object.keys(b)) s[k] = b[k].slice(i0);
  return { series: s, count: n - i0 };
}

/**
 * At most ~DRAW_POINTS samples of a trend window: per bucket, the amplitude's smallest and
 * largest sample (its envelope survives) and the last one with a tracked value (the tracker
 * reports every few seconds, between nulls); the newest sample is always kept, so the trend
 * ends on the table's values.
 */
function thinned(series, count) {
  const buckets = Math.ceil(DRAW_POINTS / 3);
  const k = Math.ceil(count / buckets);
  const keep = [];
  for (let i0 = 0; i0 < count; i0 += k) {
    const i1 = Math.min(count, i0 + k);
    let lo = -1;
    let hi = -1;
    let tracked = -1;
    for (let i = i0; i < i1; i++) {
      const a = series.amplitude[i];
      if (a !== null && (lo < 0 || a < series.amplitude[lo])) lo = i;
      if (a !== null && (hi < 0 || a > series.amplitude[hi])) hi = i;
      if (series.frequency_hz[i] !== null || series.damping_ratio[i] !== null) tracked = i;
    }
    // A bucket without any amplitude is a gap: keep one of its nulls so the line breaks.
    const idx = lo < 0 && hi < 0 && tracked < 0 ? [i0] : [lo, hi, tracked].filter((i) => i >= 0);
    for (const i of [...new Set(idx)].sort((x, y) => x - y)) keep.push(i);
  }
  if (keep[keep.length - 1] !== count - 1) keep.push(count - 1);
  const out = {};
  for (const [q, v] of Object.entries(series)) out[q] = keep.map((i) => v[i]);
  return out;
}

const finite = (x) => (Number.isFinite(x) ? x : null);

/** A mode's alarm set limits, as its latest sample carries them (once calibrated). */
function limitsFor(r) {
  const out = { frequency_hz: [], damping_ratio: [] };
  for (const q of ["frequency_hz", "damping_ratio"]) {
    const lim = r.limits[q];
    if (!lim) continue;
    for (const sev of ["MINOR", "MAJOR"]) {
      const band = lim[sev];
      if (Array.isArray(band) && band.length === 2) out[q].push({ severity: sev, lo: finite(band[0]), hi: finite(band[1]) });
    }
  }
  return out;
}

export function renderTrend(full) {
  const plot = $("#trend-plot");
  const key = state.selected;
  const view = $("#trend-view").value;
  if (!key || !state.modeRows.has(key)) {
    if (full) drawMessage(plot, state.session ? "Waiting for the observer's first block…" : "Start a session, then pick a mode in the table.");
    plot.dataset.points = "0";
    $("#trend-title").textContent = "select a mode";
    return;
  }
  const r = state.modeRows.get(key);
  const ref = { frequency_hz: r.reference_frequency_hz, damping_ratio: r.reference_damping_ratio };
  const title = `${modelName(state, r.model)} · mode ${r.index} · ${fmt(r.reference_frequency_hz)} Hz`;
  $("#trend-title").textContent = title;
  if (view.startsWith("history")) {
    if (!full) return;
    $("#trend-title").textContent = `${title} · server ${view === "history-1m" ? "1 min" : "1 s"} bins`;
    const want = view === "history-1m" ? "1m" : "1s";
    const h = state.history && state.history.resolution === want ? state.history.series.get(key) : null;
    if (!h) {
      drawMessage(plot, state.history ? "No server trend for this mode yet." : "Loading the server's trend…");
      plot.dataset.points = "0";
      return;
    }
    drawTrend(plot, h, { ref, limits: limitsFor(r), title: `${title} history` });
    plot.dataset.points = String(h.t_s.length);
    return;
  }
  const span = Number(view);
  const { series, count } = windowed(state.buffers.get(key) || emptySeries(), span);
  const p = state.pending.get(key);
  state.pending.delete(key);
  if (count > DRAW_POINTS) {
    // A long window (10 min at 100x is 3000 blocks, the last hour 18000): redrawn in full from
    // a thinned copy; SVG paths of thousands of points cost a redraw dearly.
    drawTrend(plot, thinned(series, count), { ref, limits: limitsFor(r), title });
    plot.dataset.points = String(count);
    return;
  }
  // Extend in place; redraw in full when asked, or when a point leaves the panels' ranges.
  if (full || !plot.data || plot.data.length < 3 || plot.data[0].x.length > count || !(p && p.t_s.length ? extendTrend(plot, p, Math.max(count, 2)) : true)) {
    drawTrend(plot, series, { ref, limits: limitsFor(r), title });
  }
  plot.dataset.points = String(count);
}

/**
 * A tab that joins a running session (or picks another mode) starts its live window from the
 * server's 1 s bins of that mode, up to the hour the live buffer holds, instead of empty: the
 * trend shows what happened before this tab was open.
 */
export async function seedFromHistory(key) {
  const r = state.modeRows.get(key);
  if (!state.session || !r || state.seeded.has(key)) return;
  state.seeded.add(key);
  const sid = state.session.id;
  let h;
  try {
    h = await api.trends(sid, "1s", { series: api.modeSeries(r.model, r.index), max_points: 3600 });
  } catch {
    return; // the live window fills from the frames anyway
  }
  const s = h.series.get(key);
  if (!s || !state.session || state.session.id !== sid) return;
  let b = state.buffers.get(key);
  if (!b) {
    b = emptySeries();
    state.buffers.set(key, b);
  }
  const t0 = b.t_s.length ? b.t_s[0] : Infinity;
  const idx = s.t_s.map((t, i) => i).filter((i) => s.t_s[i] < t0 - 0.5);
  if (!idx.length) return;
  const head = { t_s: idx.map((i) => s.t_s[i]) };
  for (const q of QUANTITIES) head[q] = idx.map((i) => s[q][i]);
  // A break between the bins and the first live sample when they do not meet.
  const gap = b.t_s.length && b.t_s[0] - head.t_s[head.t_s.length - 1] > 5;
  for (const q of ["t_s", ...QUANTITIES]) {
    const brk = gap ? [q === "t_s" ? head.t_s[head.t_s.length - 1] + 1 : null] : [];
    b[q] = [...head[q], ...brk, ...b[q]].slice(-MAX_POINTS);
  }
  if (key === state.selected) {
    state.pending.delete(key);
    mark("trendFull");
  }
}

/** The server's bins of every mode at the chosen history view's resolution. */
export async function loadHistory() {
  if (!state.session) return;
  const resolution = $("#trend-view").value === "history-1m" ? "1m" : "1s";
  try {
    state.history = await api.trends(state.session.id, resolution);
  } catch (err) {
    toast(`trends: ${errorText(err)}`);
    state.history = null;
  }
  mark("trendFull");
}
