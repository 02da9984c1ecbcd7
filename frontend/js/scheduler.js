// Render scheduling: panels are marked dirty and drawn by one requestAnimationFrame loop, each
// at most once per period and less often when it is slow, so a 100x replay cannot flood the
// page. What the operator did is drawn at the next frame (`urgent`), whatever the period.

// The measured transfer functions change over minutes of data: the 3x3 grid (150 ms a draw)
// is redrawn every 3 s at most; an operator's click on it is drawn at once.
const PERIOD_MS = { table: 250, history: 2000, bode: 3000, modal: 2000, hsv: 1000 };

// A frame that has spent this much on drawing leaves the remaining figures to the next
// frames: one long task per figure instead of one per frame with all of them (a first draw of
// the Bode grid, HSV and Fig. 6 together blocked the page for over a second).
const FRAME_BUDGET_MS = 40;

/** What needs drawing. trendFull: the trend redrawn from scratch rather than extended. */
const dirty = { history: false, table: true, trend: true, trendFull: true, bode: true, modal: true, hsv: true, alarms: true, models: true };
/** Panels to draw at the next frame, whatever their throttling. */
const urgentSet = new Set();
/** performance.now() of each panel's last draw. */
const last = {};
/** Time spent per panel (ms, count, max, last): window.modescope.stats() shows where a busy page goes. */
const stats = {};
let panels = null;

/** Mark panels dirty (drawn when their period allows). */
export function mark(...names) {
  for (const n of names) {
    if (!(n in dirty)) throw new RangeError(`no panel ${n}`);
    dirty[n] = true;
  }
}

/** Mark panels dirty and draw them at the next frame. */
export function urgent(...names) {
  mark(...names);
  for (const n of names) urgentSet.add(n);
}

/** Everything dirty (a new session, a reset). */
export function markAll() {
  mark(...Object.keys(dirty));
}

export const timings = () => stats;

// A panel that takes long to draw is drawn less often: at most ~12 % of the main thread each
// (bench/ui.py at 100x: the table and trend at 5x their cost kept the page 23 % in long tasks).
function due(name) {
  const now = performance.now();
  if (urgentSet.delete(name)) {
    last[name] = now;
    return true;
  }
  // The table's step draws the trend as well.
  const cost = (stats[name]?.last ?? 0) + (name === "table" ? stats.trend?.last ?? 0 : 0);
  if ((last[name] ?? 0) + Math.max(PERIOD_MS[name], 8 * cost) > now) return false;
  last[name] = now;
  return true;
}

function timed(name, fn) {
  const t0 = performance.now();
  fn();
  const st = stats[name] || (stats[name] = { ms: 0, n: 0, max: 0, last: 0 });
  const dt = performance.now() - t0;
  st.last = dt;
  st.ms += dt;
  st.n += 1;
  st.max = Math.max(st.max, dt);
}

function frame() {
  const d = dirty;
  const t0 = performance.now();
  const room = () => performance.now() - t0 < FRAME_BUDGET_MS;
  try {
    if (d.history && due("history")) {
      d.history = false;
      d.trendFull = true;
    }
    // The mode table and the selected mode's trend are drawn in the same frame from the same
    // samples, so the trend always ends on the values the table shows.
    if ((d.table || d.trend || d.trendFull) && due("table")) {
      const full = d.trendFull;
      d.table = false;
      d.trend = false;
      d.trendFull = false;
      timed("table", () => {
        panels.table();
        panels.session();
      });
      timed("trend", () => panels.trend(full));
    }
    if (d.alarms) {
      d.alarms = false;
      timed("alarms", panels.alarms);
    }
    for (const name of ["bode", "hsv", "modal"]) {
      if (d[name] && room() && due(name)) {
        d[name] = false;
        timed(name, panels[name]);
      }
    }
    if (d.models) {
      d.models = false;
      timed("models", panels.models);
    }
  } catch (err) {
    console.warn("render", err); // keep the loop alive; a bad frame must not freeze the page
  }
  window.requestAnimationFrame(frame);
}

/**
 * Start the loop. `renderers`: {table, session, trend(full), alarms, bode, hsv, modal, models},
 * each drawing its panel from the state.
 */
export function start(renderers) {
  panels = renderers;
  window.requestAnimationFrame(frame);
}
