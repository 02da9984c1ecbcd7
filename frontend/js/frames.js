// The frame reducer: one handler per message type of server/messages.py, each a function of
// (state, decoded frame) that updates the state's stream fields and returns what changed:
// {dirty: panels to redraw, urgent: panels to redraw at the next frame, effects: what the
// page must do (fetch the alarm list, seed a trend, play the cue, show a toast)}. No handler
// touches the page, the network or a timer: main.js carries the effects out.

import { QUANTITIES, emptySeries, keyOf } from "./state.js";

/** Per mode and quantity in the live buffer: an hour of 0.2 s blocks. */
export const MAX_POINTS = 18000;

const change = () => ({ dirty: [], urgent: [], effects: [] });

/** Merge a decoded session state (REST answer or `status` frame) into the session on show. */
export function mergeSession(state, s) {
  if (!state.session) return;
  const keep = state.session.models;
  const { id: _id, ...rest } = s;
  for (const [k, v] of Object.entries(rest)) if (v === null || v === undefined) delete rest[k];
  state.session = { ...state.session, ...rest, models: s.models && s.models.length ? s.models : keep };
}

/**
 * Append one sample to a mode's live buffer (and to its not-yet-drawn points when it is the
 * selected mode). Returns true when the trend must be redrawn in full (time went back).
 */
export function pushPoint(state, key, t, row) {
  let b = state.buffers.get(key);
  if (!b) {
    b = emptySeries();
    state.buffers.set(key, b);
  }
  let full = false;
  const n = b.t_s.length;
  if (n && t === b.t_s[n - 1]) return false; // the same sample again (a reconnect's latest modes)
  if (n && t < b.t_s[n - 1]) {
    // Time went back (a seek): start the live window again.
    for (const col of Object.values(b)) col.length = 0;
    full = key === state.selected;
    state.pending.delete(key);
  }
  let p = null;
  if (key === state.selected) {
    p = state.pending.get(key);
    if (!p) {
      p = emptySeries();
      state.pending.set(key, p);
    }
  }
  const append = (tt, r) => {
    for (const x of p ? [b, p] : [b]) {
      x.t_s.push(tt);
      x.amplitude.push(r.amplitude);
      x.frequency_hz.push(r.frequency_hz);
      x.damping_ratio.push(r.damping_ratio);
    }
  };
  // Samples lost on the way (frames dropped, a forward seek) break the amplitude line
  // instead of drawing a straight line across the gap.
  const m = b.t_s.length;
  if (m >= 2) {
    const step = b.t_s[m - 1] - b.t_s[m - 2];
    const gap = t - b.t_s[m - 1];
    if (step > 0 && gap > 5 * step) append(b.t_s[m - 1] + step, { amplitude: null, frequency_hz: null, damping_ratio: null });
  }
  append(t, row);
  if (b.t_s.length > MAX_POINTS) for (const col of Object.values(b)) col.splice(0, col.length - MAX_POINTS);
  return full;
}

/** An alarm's new state (from a frame or the REST list). */
export function applyAlarm(state, a) {
  const c = change();
  state.alarms.set(a.id, a);
  if (a.state === "firing" && !state.firingSeen.has(a.id)) {
    state.firingSeen.add(a.id);
    if (!a.acknowledged) c.effects.push({ kind: "cue", alarm: a });
  }
  c.dirty.push("alarms", "table", "trendFull");
  return c;
}

/**
 * Merge newer trend series (from a `trend` frame) into older ones, bin by bin: a bin already
 * held (the amplitude's, say) takes the quantities it lacked (the tracked frequency's, closed
 * in a later frame), a new bin is inserted in time order.
 */
export function mergeSeries(into, add) {
  for (const [key, s] of add) {
    const old = into.get(key);
    if (!old) {
      into.set(key, s);
      continue;
    }
    const at = new Map(old.t_s.map((t, i) => [t, i]));
    const fresh = [];
    s.t_s.forEach((t, i) => {
      const k = at.get(t);
      if (k === undefined) {
        fresh.push(i);
        return;
      }
      for (const q of QUANTITIES) {
        if (s[q][i] === null) continue;
        old[q][k] = s[q][i];
        old.band[q].min[k] = s.band[q].min[i];
        old.band[q].max[k] = s.band[q].max[i];
      }
    });
    if (!fresh.length) continue;
    const rows = old.t_s.map((t, i) => ({ t, src: old, i }));
    for (const i of fresh) rows.push({ t: s.t_s[i], src: s, i });
    rows.sort((a, b) => a.t - b.t);
    const merged = { ...old, t_s: rows.map((r) => r.t), band: {} };
    for (const q of QUANTITIES) {
      merged[q] = rows.map((r) => r.src[q][r.i]);
      merged.band[q] = { min: rows.map((r) => r.src.band[q].min[r.i]), max: rows.map((r) => r.src.band[q].max[r.i]) };
    }
    into.set(key, merged);
  }
  return into;
}

function status(state, f) {
  const c = change();
  if (!state.session || (f.session.id && f.session.id !== state.session.id)) return c;
  const before = state.session.state;
  mergeSession(state, f.session);
  c.effects.push({ kind: "renderSession" });
  const now = state.session.state;
  // A change of state (a seek, a new pass of a loop) may have changed alarms unseen.
  if (before !== now) c.effects.push({ kind: "refreshAlarms" });
  if (before !== "failed" && now === "failed") c.effects.push({ kind: "toast", text: `The session failed: ${state.session.detail || "no reason given"}` });
  return c;
}

function modes(state, f) {
  const c = change();
  for (const r of f.rows) {
    const key = keyOf(r.model, r.index);
    const prev = state.modeRows.get(key);
    state.modeRows.set(key, { ...prev, ...r, t: f.t });
    if (key === state.selected && JSON.stringify(prev?.limits) !== JSON.stringify(r.limits)) c.dirty.push("trendFull");
    if (f.t !== null && pushPoint(state, key, f.t, r)) c.dirty.push("trendFull");
    // Show a mode's trend from the first frame on; while the operator has not chosen one,
    // the first tracked mode takes over from an untracked first pick (at the start of a
    // session every mode is untracked until its tracking window has filled).
    const untrackedPick = state.autoSelected && state.modeRows.get(state.selected)?.tracked === false;
    if (!state.selected || (untrackedPick && r.tracked !== false && key !== state.selected)) {
      state.selected = key;
      state.autoSelected = true;
      state.pending.delete(key);
      c.effects.push({ kind: "seed", key });
      c.dirty.push("trendFull", "modal"); // Fig. 6 draws the selected mode bold
    }
  }
  if (state.session && f.t !== null && state.session.state !== "paused") {
    state.session.position_s = Math.max(f.t, state.session.position_s ?? 0);
  }
  c.dirty.push("table", "trend");
  return c;
}

function bode(state, f) {
  const c = change();
  const prev = state.bode.get(f.model);
  // Static parts (the modal responses) may come once; measured ones keep coming.
  const b = { ...f };
  if (prev) {
    if (!b.modal) {
      b.modal = prev.modal;
      b.modal_freq_hz = prev.modal_freq_hz;
    }
    if (!b.measured && !b.coherence) {
      b.measured = prev.measured;
      b.coherence = prev.coherence;
      b.measured_freq_hz = prev.measured_freq_hz;
    }
  }
  // The first responses of the model on show are drawn at once, not after the period.
  if (b.model === state.focusModel && b.modal && !prev?.modal) c.urgent.push("modal");
  if (!prev) c.urgent.push("bode");
  state.bode.set(b.model, b);
  c.dirty.push("bode", "modal");
  return c;
}

function hsv(state, f) {
  const c = change();
  if (f.model === state.focusModel && !state.hsv.has(f.model)) c.urgent.push("hsv");
  state.hsv.set(f.model, { model: f.model, values: f.values });
  c.dirty.push("hsv");
  return c;
}

function alarm(state, f) {
  return applyAlarm(state, f.alarm);
}

function trend(state, f) {
  const c = change();
  // Closed bins are kept only while the operator looks at the server's history at this resolution.
  if (state.history && state.history.resolution === f.resolution) {
    mergeSeries(state.history.series, f.series);
    c.dirty.push("history");
  }
  return c;
}

function health(state, f) {
  const c = change();
  state.health.set(f.model, f);
  c.dirty.push("table");
  return c;
}

function agreement(state, f) {
  const c = change();
  state.agreement.set(f.model, f);
  c.dirty.push("table");
  return c;
}

function dropped(state, f) {
  const c = change();
  state.dropped += f.count;
  c.effects.push({ kind: "renderSession" });
  return c;
}

/** The handlers, by message type: exactly the types of the pinned message schema. */
export const HANDLERS = Object.freeze({ status, modes, bode, hsv, alarm, trend, health, dropped, agreement });

/**
 * Reduce one decoded frame into the state; returns {dirty, urgent, effects}.
 * Throws on a frame type that is not the schema's (api.js refuses those before they get here).
 */
export function reduce(state, frame) {
  const handler = Object.hasOwn(HANDLERS, frame.type) ? HANDLERS[frame.type] : null;
  if (!handler) throw new TypeError(`no handler for frame type ${JSON.stringify(frame.type)}`);
  state.gaps = frame.gaps ?? state.gaps;
  return handler(state, frame);
}
