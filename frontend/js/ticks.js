// Log axes of the figures: their tick labels, ranges and the thinning of linear frequency
// grids onto them.

const SUPERSCRIPT = { "-": "⁻", 0: "⁰", 1: "¹", 2: "²", 3: "³", 4: "⁴", 5: "⁵", 6: "⁶", 7: "⁷", 8: "⁸", 9: "⁹" };
const powerOfTen = (k) => (k === 0 ? "1" : k === 1 ? "10" : `10${String(k).replace(/./g, (c) => SUPERSCRIPT[c])}`);

/**
 * Tick labels of a log axis as plain text, 10⁻² in Unicode superscripts: Plotly draws its own
 * exponents and its "D2" digits at 7/8 and 3/4 of the tick font, below the page's smallest
 * text. `digits`: also 2 and 5 in each decade (a short span). Ticks outside the axis range
 * are not drawn, so one list serves every axis.
 */
export function logTicks(digits = false) {
  const tickvals = [];
  const ticktext = [];
  for (let k = -15; k <= 15; k++) {
    tickvals.push(10 ** k);
    ticktext.push(powerOfTen(k));
    if (digits) {
      tickvals.push(2 * 10 ** k, 5 * 10 ** k);
      ticktext.push("2", "5");
    }
  }
  return { tickmode: "array", tickvals, ticktext };
}

const MEASURED_DOTS = 240;
const thinCache = new WeakMap();

/** Indices of `freq` keeping one point per log-spaced bin (at most MEASURED_DOTS of them). */
export function logThin(freq) {
  if (!Array.isArray(freq) || freq.length <= MEASURED_DOTS) return null;
  const hit = thinCache.get(freq);
  if (hit) return hit;
  const pos = freq.filter((f) => f > 0);
  const lo = Math.log10(Math.min(...pos));
  const hi = Math.log10(Math.max(...pos));
  const width = (hi - lo) / MEASURED_DOTS || 1;
  const keep = [];
  let last = -1;
  freq.forEach((f, i) => {
    if (!(f > 0)) return;
    const bin = Math.floor((Math.log10(f) - lo) / width);
    if (bin !== last) {
      keep.push(i);
      last = bin;
    }
  });
  thinCache.set(freq, keep);
  return keep;
}

/**
 * A log axis range (in decades) reaching out to whole decades, so a short range still shows a
 * power of ten to read its "2" and "5" labels against.
 */
export function decadeRange(values) {
  const v = values.filter((x) => x > 0);
  if (!v.length) return undefined;
  const lo = Math.log10(Math.min(...v));
  const hi = Math.log10(Math.max(...v));
  return hi - lo > 2 ? [lo - 0.15, hi + 0.15] : [Math.floor(lo - 0.05), Math.ceil(hi + 0.05)];
}

export function spanDecades(values) {
  const v = values.filter((x) => x > 0);
  return v.length ? Math.log10(Math.max(...v) / Math.min(...v)) : 0;
}
