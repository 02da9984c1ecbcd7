// The dashboard: session bar, mode panel and trends, alarms, models, Bode matrix, HSV, Fig. 6.
// Data arrives through api.js only; figures are redrawn by a throttled render loop so a 100x
// replay cannot flood the page.

import { api, ApiError, connectSession, mergeSeries, stats as wsStats } from "./api.js";
import { color, drawBode, drawHsv, drawMessage, drawModal, drawTrend, extendTrend } from "./plots.js";

const $ = (sel) => document.querySelector(sel);
const MAX_POINTS = 18000; // per mode and quantity in the live buffer: an hour of 0.2 s blocks
const DRAW_POINTS = 1200; // about this many points per trend trace on screen (a card is < 1000 px wide)
const SPARK_POINTS = 120;
const INPUT_ORDER = ["xCorr", "zCorr", "tyCorr"];
const OUTPUT_ORDER = ["xLvdt", "zLvdt", "tyLvdt"];
// The measured transfer functions change over minutes of data: the 3x3 grid (150 ms a draw)
// is redrawn every 3 s at most; an operator's click on it is drawn at once.
const PERIOD_MS = { table: 250, history: 2000, bode: 3000, modal: 2000, hsv: 1000 };

const state = {
  recordings: [],
  demoWasBusy: false,
  live: [],
  models: new Map(), // id -> summary
  use: new Set(), // model ids ticked for the next session
  session: null, // normalised session state
  conn: null, // websocket handle
  connState: "idle",
  dropped: 0,
  gaps: 0,
  modeRows: new Map(), // "model:index" -> latest sample
  buffers: new Map(), // "model:index" -> {t_s, amplitude, frequency_hz, damping_ratio}
  pending: new Map(), // "model:index" -> points not yet drawn
  seeded: new Set(), // "model:index" whose live window was filled from the server's 1 s bins
  gapsBefore: 0,
  history: null, // server trends for the "whole session" view
  selected: null, // "model:index"
  alarms: new Map(),
  firingSeen: new Set(),
  bode: new Map(), // model -> latest bode item
  modelResp: new Map(), // model -> its own responses (GET /api/models/{id}/response), no session needed
  respLoading: new Set(),
  hsv: new Map(), // model -> values
  health: new Map(),
  focusModel: null, // model for the HSV and Fig. 6 panels
  modalPick: null, // {model, index} chosen in Fig. 6's legend when the table has no row for it
  bodeQuantity: "magnitude",
  dirty: { history: false, table: true, trend: true, trendFull: true, bode: true, modal: true, hsv: true, alarms: true, models: true },
  last: {},
  urgent: new Set(), // panels to draw at the next frame, whatever their throttling
  seeking: false,
  ident: null,
};

// ------------------------------------------------------------------ helpers

function fmt(x, digits = 4) {
  if (x === null || x === undefined || !Number.isFinite(x)) return "–";
  return Number(x).toPrecision(digits);
}

function fmtClock(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "--:--:--";
  const t = Math.max(0, Math.floor(s));
  const h = String(Math.floor(t / 3600)).padStart(2, "0");
  const m = String(Math.floor((t % 3600) / 60)).padStart(2, "0");
  const sec = String(t % 60).padStart(2, "0");
  return `${h}:${m}:${sec}`;
}

/** A recording's length as an operator reads it: "2 h 00 min", "15 min", "45 s". */
function fmtDuration(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "";
  const t = Math.round(s);
  if (t >= 3600) return `${Math.floor(t / 3600)} h ${String(Math.round((t % 3600) / 60)).padStart(2, "0")} min`;
  if (t >= 60) return t % 60 ? `${Math.floor(t / 60)} min ${t % 60} s` : `${t / 60} min`;
  return `${t} s`;
}

/**
 * The time a warming-up window still needs, as the operator waits for it: `warmup_left_s`
 * is session (data) time, so a replay at 10x fills 120 s of window in 12 s of wall time;
 * at the maximum speed only the data time is known.
 */
function warmupLeft(leftS) {
  if (leftS === null || leftS === undefined || !Number.isFinite(leftS)) return "";
  const speed = state.session ? state.session.speed : null;
  if (speed === 0) return `${Math.ceil(leftS)} s of data left`;
  if (speed && speed > 1) return `${Math.ceil(leftS / speed)} s left at ${speed}×`;
  return `${Math.ceil(leftS)} s left`;
}

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined && v !== false) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) e.append(c);
  return e;
}

function toast(text) {
  const t = $("#toast");
  t.textContent = text;
  t.classList.add("show");
  window.clearTimeout(toast.timer);
  toast.timer = window.setTimeout(() => t.classList.remove("show"), 6000);
}

function errorText(err) {
  return err instanceof ApiError ? err.detail : String(err && err.message ? err.message : err);
}

/** The model the HSV and Fig. 6 panels (and the models list highlight) show. */
function focusOn(id) {
  const changed = state.focusModel !== id;
  state.focusModel = id;
  state.dirty.hsv = true;
  state.dirty.modal = true;
  state.dirty.models = true;
  // A change of model is the operator's doing (or a new session's): show it at the next frame,
  // not after the panels' throttling periods, so the HSV, Fig. 6 and the list never disagree.
  if (changed) for (const k of ["hsv", "modal", "bode"]) state.urgent.add(k);
  if (id) loadModelResponse(id);
}

/** Fetch a model's own Bode matrix and Fig. 6 once (they never change for a stored model). */
async function loadModelResponse(id) {
  if (state.modelResp.has(id) || state.respLoading.has(id)) return;
  state.respLoading.add(id);
  try {
    const r = await api.modelResponse(id, { n: 120 });
    if (r) state.modelResp.set(id, r);
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`model response: ${errorText(err)}`);
  } finally {
    state.respLoading.delete(id);
  }
  if (state.focusModel === id || state.session?.models.includes(id)) {
    state.dirty.bode = true;
    state.dirty.modal = true;
    state.urgent.add("bode");
    state.urgent.add("modal");
  }
}

const modelName = (id) => state.models.get(id)?.name || id;
const keyOf = (model, index) => `${model}:${index}`;
const SEV_RANK = { NO_ALARM: 0, MINOR: 1, MAJOR: 2, INVALID: 3 };
const sortNames = (names, order) => [...names].sort((a, b) => {
  const ia = order.indexOf(a);
  const ib = order.indexOf(b);
  return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.localeCompare(b);
});

function isActive(a) {
  return a.state !== "resolved" || (a.fired_s !== null && !a.acknowledged);
}

/** The worst active alarm of a model's mode (or of the whole model when mode is null). */
function worstAlarm(model, index, { ownOnly = false } = {}) {
  let worst = null;
  for (const a of state.alarms.values()) {
    if (a.model !== model || !isActive(a)) continue;
    const modelWide = a.mode === null || a.mode === undefined;
    if ((modelWide && ownOnly) || (!modelWide && a.mode !== index)) continue;
    if (!worst || SEV_RANK[a.severity] > SEV_RANK[worst.severity] || (a.state === "firing" && worst.state !== "firing")) worst = a;
  }
  return worst;
}

function sevBadge(severity, { pending = false, unacked = false } = {}) {
  const cls = ["sev", `sev-${severity}`];
  if (pending) cls.push("pending");
  if (unacked) cls.push("unacked");
  return el("span", { class: cls.join(" "), text: severity === "NO_ALARM" ? "OK" : severity });
}

// ------------------------------------------------------------------ loading

async function loadRecordings() {
  try {
    state.recordings = await api.listRecordings();
  } catch (err) {
    toast(`recordings: ${errorText(err)}`);
    return;
  }
  // Running sessions (live suspensions, the demo's looping replay) can be joined.
  let live = [];
  let sessions = [];
  if (api.has("GET /api/sessions")) {
    try {
      sessions = await api.listSessions();
      live = sessions.filter((x) => !["finished", "failed"].includes(x.state));
    } catch {
      live = [];
    }
  }
  state.live = live;
  // The demo's replay is what a first look expects to join: say so when it has failed.
  const demoFailed = sessions.find((x) => x.id === "demo" && x.state === "failed");
  const pill = $("#demo-state");
  if (demoFailed && !state.demoWasBusy) {
    pill.hidden = false;
    pill.className = "pill error";
    pill.textContent = `demo replay failed: ${demoFailed.detail || "no reason given"}`;
    pill.title = demoFailed.detail || "the server gave no reason";
  } else if (pill.classList.contains("error")) {
    pill.hidden = true;
    pill.className = "pill warn";
  }
  const sel = $("#source-select");
  const prev = sel.value;
  sel.replaceChildren();
  if (!state.recordings.length && !live.length) sel.append(el("option", { value: "", text: "no recordings yet" }));
  // Full names, the suspension and the length: an operator picks a recording by what it is.
  const liveGroup = el("optgroup", { label: "running sessions (join)" });
  for (const x of live) {
    const isLive = x.kind === "live" || x.state === "live";
    const rec = state.recordings.find((r) => r.id === x.recording);
    const speed = x.speed ? ` · ${x.speed}×` : "";
    const text = isLive ? `● live ${x.suspension || x.id.replace(/^live-/, "")}` : `▶ ${x.id === "demo" ? "demo" : "running"} replay: ${rec ? rec.name : x.recording || x.id}${speed}`;
    liveGroup.append(el("option", { value: `live:${x.id}`, text, title: rec?.metadata?.description || text }));
  }
  if (live.length) sel.append(liveGroup);
  const recGroup = el("optgroup", { label: "recordings (replay)" });
  for (const r of state.recordings) {
    const dur = r.duration_s ? ` · ${fmtDuration(r.duration_s)}` : "";
    const text = `${r.name}${r.suspension ? ` · ${r.suspension}` : ""}${dur}`;
    recGroup.append(el("option", { value: r.id, text, title: r.metadata?.description ? `${text}: ${r.metadata.description}` : text }));
  }
  if (state.recordings.length) sel.append(recGroup);
  if (prev && state.recordings.some((r) => r.id === prev)) sel.value = prev;
  else {
    // Prefer an ambient (monitoring) recording: that is what a replay is for.
    const ambient = state.recordings.find((r) => /ambient|drift|monitor/i.test(`${r.name} ${r.scenario} ${r.id}`));
    if (ambient) sel.value = ambient.id;
  }
  sourceTitle();
  const ident = $("#ident-recordings");
  const chosen = new Set([...ident.selectedOptions].map((o) => o.value));
  ident.replaceChildren();
  for (const r of state.recordings) ident.append(el("option", { value: r.id, text: r.name, selected: chosen.has(r.id) }));
  ident.size = Math.min(6, Math.max(3, state.recordings.length)); // every demo recording in view
}

function sourceTitle() {
  const sel = $("#source-select");
  sel.title = sel.selectedOptions[0]?.title || "A recording to replay, or a running session to join";
}

async function loadModels() {
  let list;
  try {
    list = await api.listModels();
  } catch (err) {
    toast(`models: ${errorText(err)}`);
    return;
  }
  const fresh = new Map(list.map((m) => [m.id, m]));
  for (const id of fresh.keys()) if (!state.models.has(id)) state.use.add(id);
  for (const id of [...state.use]) if (!fresh.has(id)) state.use.delete(id);
  state.models = fresh;
  if (!state.focusModel || !fresh.has(state.focusModel)) focusOn(list[0]?.id ?? null);
  state.dirty.models = true;
  state.dirty.hsv = true;
}

// ------------------------------------------------------------------ session

function setConn(s) {
  // Frames sent before this tab (re)connected are not replayed: read the alarm list again.
  if (s === "open" && state.connState !== "open") refreshAlarms();
  state.connState = s;
  const c = $("#conn");
  c.className = `pill conn-${s}`;
  c.textContent = { idle: "offline", connecting: "connecting…", open: "connected", closed: "disconnected" }[s] || s;
}

function resetSessionData() {
  state.modeRows.clear();
  state.buffers.clear();
  state.pending.clear();
  state.history = null;
  state.alarms.clear();
  state.firingSeen.clear();
  state.bode.clear();
  state.hsv.clear();
  state.health.clear();
  state.seeded.clear();
  state.dropped = 0;
  state.gaps = 0;
  state.gapsBefore = 0; // seq gaps of earlier connections of this session
  state.droppedSeen = 0;
  state.droppedAt = undefined;
  state.selected = null;
  for (const k of Object.keys(state.dirty)) state.dirty[k] = true;
  $("#mode-table tbody").replaceChildren();
  rowEls.clear();
}

/** Join a running session (live, or another tab's or the demo's replay) without owning it. */
async function joinLive(id) {
  await stopSession();
  resetSessionData();
  let s;
  try {
    s = await api.getSession(id);
  } catch (err) {
    toast(`Could not join the session: ${errorText(err)}`);
    return;
  }
  state.session = { ...s, joined: true };
  for (const id of state.session.models) loadModelResponse(id);
  if (state.session.models.length && !state.session.models.includes(state.focusModel)) focusOn(state.session.models[0]);
  state.dirty.alarms = true;
  renderSession();
  state.conn = connectSession(s.id, { onFrame, onState: setConn });
  refreshAlarms();
}

async function startSession() {
  const recording = $("#source-select").value;
  if (!recording) {
    toast("Pick a recording first.");
    return;
  }
  if (recording.startsWith("live:")) {
    joinLive(recording.slice(5));
    return;
  }
  const rec = state.recordings.find((r) => r.id === recording);
  const models = [...state.use].filter((id) => {
    const m = state.models.get(id);
    return m && (!rec || !rec.suspension || !m.suspension || m.suspension === rec.suspension);
  });
  await stopSession();
  resetSessionData();
  let s;
  try {
    s = await api.startSession({ recording, models, speed: Number($("#speed-select").value) });
  } catch (err) {
    toast(`Could not start the session: ${errorText(err)}`);
    return;
  }
  state.session = { ...s, models: s.models.length ? s.models : models };
  for (const id of state.session.models) loadModelResponse(id);
  state.dirty.alarms = true;
  $("#models-in-session").textContent = state.session.models.map(modelName).join(", ");
  if (state.session.models.length) focusOn(state.session.models[0]);
  renderSession();
  state.conn = connectSession(s.id, { onFrame, onState: setConn });
  refreshAlarms();
}

async function stopSession() {
  if (state.conn) {
    state.conn.close();
    state.conn = null;
  }
  if (state.session && state.session.id && !state.session.joined) {
    const id = state.session.id;
    state.session = null;
    try {
      await api.stopSession(id);
    } catch {
      /* already gone */
    }
  }
  state.session = null;
  setConn("idle");
  renderSession();
}

async function control(action, extra = {}) {
  if (!state.session) return;
  try {
    const s = await api.control(state.session.id, action, extra);
    mergeSession(s);
  } catch (err) {
    toast(`${action}: ${errorText(err)}`);
  }
}

function togglePlay() {
  if (!state.session || state.session.kind === "live") return;
  if (state.session.state === "playing") control("pause");
  else if (state.session.state === "finished") control("seek", { position_s: 0 }).then(() => control("play"));
  else control("play");
}

function seekTo(pos) {
  if (!state.session || state.session.kind === "live") return;
  const dur = state.session.duration_s ?? pos;
  const p = Math.max(0, Math.min(dur, pos));
  state.session.position_s = p;
  // The live window restarts by itself when time goes back (pushPoint); forward, it just jumps.
  renderSession();
  control("seek", { position_s: p });
}

function mergeSession(s) {
  if (!state.session) return;
  const keep = state.session.models;
  const { frames_dropped: _ignored, id: _id, ...rest } = s;
  for (const [k, v] of Object.entries(rest)) if (v === null || v === undefined) delete rest[k];
  state.session = { ...state.session, ...rest, models: s.models && s.models.length ? s.models : keep };
  renderSession();
}

function renderSession() {
  const s = state.session;
  const active = Boolean(s);
  const live = active && (s.kind === "live" || s.state === "live");
  $("#stop-btn").disabled = !active;
  $("#play-btn").disabled = !active || live;
  const seek = $("#seek");
  seek.disabled = !active || !s.duration_s || live;
  const st = $("#session-state");
  const demoPill = $("#demo-state");
  if (demoPill.classList.contains("error")) demoPill.hidden = active;
  const detail = $("#session-detail");
  const why = active && s.state === "failed" ? s.detail || "the server gave no reason" : "";
  detail.hidden = !why;
  detail.textContent = why ? `failed: ${why}` : "";
  detail.title = why;
  if (!active) {
    st.textContent = "no session";
    st.className = "pill";
    $("#clock").textContent = "--:--:-- / --:--:--";
    $("#play-btn").textContent = "▶";
    return;
  }
  st.textContent = `${s.state || "…"}${s.speed !== null && s.speed !== undefined ? ` · ${s.speed === 0 ? "max" : `${s.speed}×`}` : ""}`;
  st.className = `pill state-${s.state}`;
  // The speed box shows the session's speed (a joined session may run at any speed).
  const sp = $("#speed-select");
  if (s.speed !== null && s.speed !== undefined && Number(sp.value) !== s.speed && document.activeElement !== sp) {
    if (![...sp.options].some((o) => Number(o.value) === s.speed)) sp.append(el("option", { value: String(s.speed), text: `${s.speed}×` }));
    sp.value = String(s.speed);
  }
  $("#play-btn").textContent = s.state === "playing" ? "❚❚" : "▶";
  $("#play-btn").setAttribute("aria-label", s.state === "playing" ? "pause" : "play");
  if (s.duration_s) seek.max = String(s.duration_s);
  if (!state.seeking && s.position_s !== null) seek.value = String(s.position_s);
  const pos = state.seeking ? Number(seek.value) : s.position_s;
  $("#clock").textContent = live ? `live ${fmtClock(pos)}` : `${fmtClock(pos)} / ${fmtClock(s.duration_s)}`;
  $("#clock").dataset.position = String(pos ?? "");
  const d = $("#dropped");
  const dropped = Math.max(state.dropped, state.gaps);
  // Warn while frames are being lost (the last 10 s), not forever after one burst.
  const now = performance.now();
  if (dropped > (state.droppedSeen ?? 0)) {
    state.droppedSeen = dropped;
    state.droppedAt = now;
  }
  const recent = state.droppedAt !== undefined && now - state.droppedAt < 10000;
  d.textContent = `dropped ${dropped}`;
  d.classList.toggle("warn", recent);
  d.title = dropped
    ? `${dropped} frames the server dropped because this tab read too slowly${recent ? " (still dropping)" : ""}: the table shows the newest values, the live trend has gaps`
    : "Frames the server dropped for this tab";
}

// ------------------------------------------------------------------ frames

function pushPoint(key, t, row) {
  let b = state.buffers.get(key);
  if (!b) {
    b = { t_s: [], amplitude: [], frequency_hz: [], damping_ratio: [] };
    state.buffers.set(key, b);
  }
  const n = b.t_s.length;
  if (n && t === b.t_s[n - 1]) return; // the same sample again (a reconnect's latest modes)
  if (n && t < b.t_s[n - 1]) {
    // Time went back (a seek): start the live window again.
    b.t_s.length = 0;
    b.amplitude.length = 0;
    b.frequency_hz.length = 0;
    b.damping_ratio.length = 0;
    if (key === state.selected) state.dirty.trendFull = true;
    state.pending.delete(key);
  }
  let p = null;
  if (key === state.selected) {
    p = state.pending.get(key);
    if (!p) {
      p = { t_s: [], amplitude: [], frequency_hz: [], damping_ratio: [] };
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
  if (b.t_s.length > MAX_POINTS) for (const k of Object.keys(b)) b[k].splice(0, b[k].length - MAX_POINTS);
}

function onFrame(f) {
  state.gaps = state.gapsBefore + (f.gaps || 0);
  switch (f.type) {
    case "status":
      if (state.session && (!f.session.id || f.session.id === state.session.id)) {
        const before = state.session.state;
        mergeSession(f.session);
        if (before !== state.session.state) refreshAlarms();
        if (before !== "failed" && state.session.state === "failed") toast(`The session failed: ${state.session.detail || "no reason given"}`);
      }
      break;
    case "modes":
      for (const r of f.rows) {
        const key = keyOf(r.model, r.index);
        const prev = state.modeRows.get(key);
        state.modeRows.set(key, { ...prev, ...r, t: f.t });
        if (key === state.selected && JSON.stringify(prev?.limits) !== JSON.stringify(r.limits)) state.dirty.trendFull = true;
        if (f.t !== null) pushPoint(key, f.t, r);
        // Show a mode's trend from the first frame on; while the operator has not chosen one,
        // the first tracked mode takes over from an untracked first pick (at the start of a
        // session every mode is untracked until its tracking window has filled).
        const untrackedPick = state.autoSelected && state.modeRows.get(state.selected)?.tracked === false;
        if (!state.selected || (untrackedPick && r.tracked !== false && key !== state.selected)) {
          state.selected = key;
          state.autoSelected = true;
          state.pending.delete(key);
          seedFromHistory(key);
          state.dirty.trendFull = true;
          state.dirty.modal = true; // Fig. 6 draws the selected mode bold
        }
      }
      if (state.session && f.t !== null && state.session.state !== "paused") {
        state.session.position_s = Math.max(f.t, state.session.position_s ?? 0);
      }
      state.dirty.table = true;
      state.dirty.trend = true;
      break;
    case "bode":
      // Static parts (model and modal responses) may come once; measured ones keep coming.
      for (const b of f.items) {
        const prev = state.bode.get(b.model);
        if (prev) {
          const keep = (keys) => {
            if (b[keys[0]]) return;
            for (const k of keys) b[k] = prev[k];
          };
          keep(["model_response", "model_freq_hz"]);
          keep(["modal", "modal_freq_hz"]);
          if (!b.measured && !b.coherence) {
            b.measured = prev.measured;
            b.coherence = prev.coherence;
            b.measured_freq_hz = prev.measured_freq_hz;
          }
        }
        // The first responses of the model on show are drawn at once, not after the period.
        if (b.model === state.focusModel && b.modal && !prev?.modal) state.urgent.add("modal");
        if (!prev) state.urgent.add("bode");
        state.bode.set(b.model, b);
      }
      state.dirty.bode = true;
      state.dirty.modal = true;
      break;
    case "hsv":
      for (const h of f.items) {
        if (h.model === state.focusModel && !state.hsv.has(h.model)) state.urgent.add("hsv");
        state.hsv.set(h.model, h);
      }
      state.dirty.hsv = true;
      break;
    case "alarm":
      onAlarm(f.alarm);
      break;
    case "trend":
      if (state.history && state.history.resolution === f.resolution) {
        mergeSeries(state.history.series, f.series);
        state.dirty.history = true;
      }
      break;
    case "dropped":
      state.dropped += f.count;
      renderSession();
      break;
    case "health":
      state.health.set(f.model, f);
      state.dirty.table = true;
      break;
    default:
      break;
  }
}

// ------------------------------------------------------------------ alarms

let audioCtx = null;
function beep() {
  try {
    audioCtx = audioCtx || new AudioContext();
    const o = audioCtx.createOscillator();
    const g = audioCtx.createGain();
    o.frequency.value = 880;
    g.gain.setValueAtTime(0.15, audioCtx.currentTime);
    g.gain.exponentialRampToValueAtTime(0.0001, audioCtx.currentTime + 0.4);
    o.connect(g).connect(audioCtx.destination);
    o.start();
    o.stop(audioCtx.currentTime + 0.4);
  } catch {
    /* no audio device */
  }
}

function onAlarm(a) {
  state.alarms.set(a.id, a);
  if (a.state === "firing" && !state.firingSeen.has(a.id)) {
    state.firingSeen.add(a.id);
    if ($("#cue-toggle").checked && !a.acknowledged) beep();
  }
  state.dirty.alarms = true;
  state.dirty.table = true;
  state.dirty.trendFull = true;
}

async function refreshAlarms() {
  if (!state.session) return;
  try {
    const list = await api.alarms(state.session.id);
    for (const a of list) onAlarm(a);
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`alarms: ${errorText(err)}`);
  }
}

function updateTitle() {
  const unacked = [...state.alarms.values()].filter((a) => a.state === "firing" && !a.acknowledged);
  if ($("#cue-toggle").checked && unacked.length) {
    const worst = unacked.reduce((w, a) => (SEV_RANK[a.severity] > SEV_RANK[w.severity] ? a : w));
    document.title = `⚠ ${worst.severity} (${unacked.length}) · modescope`;
  } else {
    document.title = "modescope";
  }
}

// What an alarm's value is, and its unit: the tracked frequency in Hz, the damping ratio (no
// unit), the observer's mean NIS over its expected value.
const ALARM_UNIT = { frequency: " Hz", damping: "", observer_health: " × expected NIS" };
const KIND_TEXT = { frequency: "frequency", damping: "damping ratio", observer_health: "observer health (NIS)", no_data: "no data" };

/**
 * What an alarm is about, most telling first (mode, quantity, value against reference), so a
 * narrow list still shows it; the model's name only when several models alarm.
 */
/** "pass 3 · " when the session's alarms come from several passes over the data (a looping replay). */
const passText = (a) => (a.pass_number !== null && alarmPasses().size > 1 ? `pass ${a.pass_number} · ` : "");
const alarmPasses = () => new Set([...state.alarms.values()].map((a) => a.pass_number).filter((n) => n !== null));
// Newest first: a later pass, then a later session time.
const byRecency = (a, b) => (b.pass_number ?? 0) - (a.pass_number ?? 0) || (b.since_s ?? 0) - (a.since_s ?? 0);

function alarmText(a, { model = alarmModels().size > 1, message = false } = {}) {
  const mode = a.mode === null || a.mode === undefined ? "" : `mode ${a.mode} · `;
  const unit = ALARM_UNIT[a.kind] ?? "";
  const val = a.value !== null ? ` ${fmt(a.value)}${unit}` : "";
  const ref = a.reference !== null ? ` (ref ${fmt(a.reference)}${unit})` : "";
  const who = model ? ` · ${modelName(a.model)}` : "";
  return `${mode}${KIND_TEXT[a.kind] || a.kind}${val}${ref} · since ${passText(a)}${fmtClock(a.since_s)}${who}${message && a.message ? `\n${a.message}` : ""}`;
}

const alarmModels = () => new Set([...state.alarms.values()].map((a) => a.model));

function renderAlarms() {
  const all = [...state.alarms.values()];
  const active = all.filter(isActive).sort((a, b) => SEV_RANK[b.severity] - SEV_RANK[a.severity] || byRecency(a, b));
  const ul = $("#alarm-active");
  ul.replaceChildren();
  if (!active.length) ul.append(el("li", { class: "none", text: state.session ? "no active alarms" : "no session" }));
  for (const a of active) {
    const shelved = a.shelved_until_s !== null && a.shelved_until_s > (state.session?.position_s ?? 0);
    const li = el(
      "li",
      { class: `alarm ${a.acknowledged ? "acked" : ""}`, "data-alarm": a.id, "data-model": a.model, "data-state": a.state, "data-severity": a.severity },
      sevBadge(a.severity, { pending: a.state === "pending", unacked: a.state === "firing" && !a.acknowledged && !shelved }),
      el("span", { class: "pill", text: a.state }),
      el("span", { class: "what", title: alarmText(a, { model: true, message: true }), text: alarmText(a) }),
    );
    if (shelved) li.append(el("span", { class: "pill", title: a.reason, text: `shelved to ${fmtClock(a.shelved_until_s)}` }));
    li.append(
      el("button", { "data-testid": "ack", disabled: a.acknowledged, title: "Acknowledge", onclick: () => openAlarmDialog(a, "ack"), text: a.acknowledged ? "acked" : "Ack" }),
      el("button", { "data-testid": "shelve", hidden: !api.hasRoute("POST", "shelve"), title: "Shelve with a reason", onclick: () => openAlarmDialog(a, "shelve"), text: "Shelve" }),
    );
    ul.append(li);
  }
  const firing = active.filter((a) => a.state === "firing").length;
  $("#alarm-count").textContent = all.length ? `${firing} firing · ${active.length} active · ${all.length} total` : "";
  const tb = $("#alarm-history tbody");
  tb.replaceChildren();
  // One model alarming: its name is in the modes panel, not repeated on every row.
  $("#alarm-history").classList.toggle("one-model", alarmModels().size <= 1);
  for (const a of all.sort(byRecency).slice(0, 200)) {
    const utc = a.since_utc ? `, ${a.since_utc.replace("T", " ").replace("Z", " UTC")}` : "";
    const pass = a.pass_number !== null ? ` of pass ${a.pass_number}` : "";
    tb.append(
      el(
        "tr",
        { "data-pass": a.pass_number ?? "" },
        el("td", { class: "clock", title: `${fmt(a.since_s, 6)} s of session time${pass}${utc}`, text: `${passText(a)}${fmtClock(a.since_s)}` }),
        el("td", { class: "l name col-model", title: modelName(a.model), text: modelName(a.model) }),
        el("td", { text: a.mode ?? "–" }),
        el("td", { class: "l", title: KIND_TEXT[a.kind] || a.kind, text: a.kind === "observer_health" ? "health" : a.kind }),
        el("td", { class: "l", text: a.state }),
        el("td", {}, sevBadge(a.severity, { pending: a.state === "pending" })),
        el("td", { title: `${fmt(a.value, 6)}${ALARM_UNIT[a.kind] ?? ""}`, text: fmt(a.value) }),
        el("td", { title: `${fmt(a.reference, 6)}${ALARM_UNIT[a.kind] ?? ""}`, text: fmt(a.reference) }),
        el("td", { text: a.acknowledged ? "✓" : "" }),
      ),
    );
  }
  updateTitle();
}

let dialogAlarm = null;
let dialogAction = "ack";
function openAlarmDialog(a, action) {
  dialogAlarm = a;
  dialogAction = action;
  $("#alarm-dialog-title").textContent = action === "ack" ? "Acknowledge alarm" : "Shelve alarm";
  $("#alarm-dialog-what").textContent = alarmText(a, { model: true, message: true });
  $("#shelve-duration-label").style.display = action === "shelve" ? "" : "none";
  $("#alarm-reason").placeholder = action === "shelve" ? "required: why is it shelved?" : "optional";
  $("#alarm-reason").value = "";
  $("#alarm-dialog-error").textContent = "";
  $("#alarm-dialog").showModal();
  $("#alarm-reason").focus();
}

async function confirmAlarmDialog(ev) {
  ev.preventDefault();
  if (!dialogAlarm || !state.session) return;
  const reason = $("#alarm-reason").value.trim();
  if (dialogAction === "shelve" && !reason) {
    $("#alarm-dialog-error").textContent = "Shelving needs a reason.";
    return;
  }
  try {
    if (dialogAction === "ack") await api.ack(state.session.id, dialogAlarm.id, reason);
    else await api.shelve(state.session.id, dialogAlarm.id, reason, Number($("#shelve-duration").value));
  } catch (err) {
    $("#alarm-dialog-error").textContent = errorText(err);
    return;
  }
  $("#alarm-dialog").close();
  await refreshAlarms();
}

// ------------------------------------------------------------------ mode table

const rowEls = new Map();

function sparkPath(values) {
  const v = values.slice(-SPARK_POINTS).filter((x) => x !== null && Number.isFinite(x));
  if (v.length < 2) return "";
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (hi - lo < 1e-300) {
    hi += 1;
    lo -= 1;
  }
  return v.map((x, i) => `${((i / (v.length - 1)) * 100).toFixed(1)},${(18 - ((x - lo) / (hi - lo)) * 16).toFixed(1)}`).join(" ");
}

function makeRow(key, r) {
  const cells = {};
  const tr = el("tr", { "data-key": key, "data-model": r.model, "data-mode": r.index, onclick: () => selectMode(key) });
  const add = (name, cls = "") => {
    cells[name] = el("td", { class: cls });
    tr.append(cells[name]);
  };
  add("model", "l name col-model");
  add("index");
  add("fref");
  add("f");
  add("df");
  add("zref");
  add("z");
  add("amp");
  add("sev", "l");
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.setAttribute("class", "spark");
  svg.setAttribute("viewBox", "0 0 100 20");
  svg.setAttribute("preserveAspectRatio", "none");
  const pl = document.createElementNS("http://www.w3.org/2000/svg", "polyline");
  svg.append(pl);
  cells.amp.append(svg);
  cells.poly = pl;
  cells.model.textContent = modelName(r.model);
  cells.model.title = modelName(r.model);
  cells.index.textContent = String(r.index);
  return { tr, cells, sev: null };
}

function renderTable() {
  const tbody = $("#mode-table tbody");
  const keys = [...state.modeRows.keys()].sort((a, b) => {
    const ra = state.modeRows.get(a);
    const rb = state.modeRows.get(b);
    return ra.model.localeCompare(rb.model) || ra.index - rb.index;
  });
  $("#modes-empty").classList.toggle("hidden", keys.length > 0);
  let prev = null;
  for (const key of keys) {
    const r = state.modeRows.get(key);
    let row = rowEls.get(key);
    if (!row) {
      row = makeRow(key, r);
      rowEls.set(key, row);
      if (prev) prev.tr.after(row.tr);
      else tbody.prepend(row.tr);
    }
    prev = row;
    const c = row.cells;
    // The session time of the values this row shows (the state moves on between redraws).
    row.tr.dataset.t = r.t === null || r.t === undefined ? "" : String(r.t);
    c.fref.textContent = fmt(r.reference_frequency_hz);
    c.f.textContent = fmt(r.frequency_hz);
    const df = r.frequency_hz !== null && r.reference_frequency_hz ? (100 * (r.frequency_hz - r.reference_frequency_hz)) / r.reference_frequency_hz : null;
    c.df.textContent = df === null ? "–" : `${df >= 0 ? "+" : ""}${df.toFixed(2)}`;
    // Alarms are statistical (sigma from the reference period), not a fixed percentage.
    c.df.title = r.drift_sigma === null ? "" : `${r.drift_sigma >= 0 ? "+" : ""}${r.drift_sigma.toFixed(1)} σ from the reference`;
    c.zref.textContent = fmt(r.reference_damping_ratio, 3);
    c.z.textContent = fmt(r.damping_ratio, 3);
    c.amp.title = `amplitude ${fmt(r.amplitude)}`;
    const b = state.buffers.get(key);
    c.poly.setAttribute("points", b ? sparkPath(b.amplitude) : "");
    // An untracked row says so; the model's own alarms (observer health) show on its other rows.
    const a = worstAlarm(r.model, r.index, { ownOnly: r.tracked === false || r.warming_up });
    const left = warmupLeft(r.warmup_left_s) ? ` (${warmupLeft(r.warmup_left_s)})` : "";
    const sevKey = a ? `${a.severity}|${a.state}|${a.acknowledged}` : r.tracked === false ? "UNTRACKED" : r.warming_up ? `WARMING${left}` : "NO_ALARM";
    if (row.sev !== sevKey) {
      row.sev = sevKey;
      const sev = a ? a.severity : "NO_ALARM";
      c.sev.replaceChildren(
        sevKey === "UNTRACKED"
          ? el("span", { class: "sev sev-untracked", text: "untracked" })
          : sevKey.startsWith("WARMING")
          ? el("span", { class: "sev sev-warming", "data-testid": "warming", text: `warming up${left}` })
          : sevBadge(sev, { pending: a?.state === "pending", unacked: a?.state === "firing" && !a.acknowledged }),
      );
      row.tr.className = a && a.state !== "pending" ? `row-${sev}` : "";
      row.tr.dataset.severity = sev;
      c.df.className = a && a.kind === "frequency" ? `delta-${sev}` : "";
    }
    row.tr.classList.toggle("selected", key === state.selected);
    // A mode the server does not track (a real pole, a heavily damped pair): greyed, with why.
    const untracked = r.tracked === false;
    row.tr.classList.toggle("untracked", untracked);
    row.tr.dataset.tracked = r.tracked === null || r.tracked === undefined ? "" : String(r.tracked);
    row.tr.dataset.trackingState = r.warming_up ? "warming_up" : r.tracked === false ? "untracked" : r.tracked ? "tracked" : "";
    if (untracked) row.tr.title = `not tracked: ${r.untracked_reason}`;
    else if (r.warming_up) row.tr.title = `warming up: the mode's tracking window is still filling${left ? `, ${Math.ceil(r.warmup_left_s)} s of session time left` : ""}`;
    else row.tr.removeAttribute("title");
  }
  const shown = new Set(keys.map((k) => state.modeRows.get(k).model));
  $("#mode-table").classList.toggle("one-model", shown.size <= 1);
  const bad = [...state.health.values()].filter((h) => !h.ok);
  const hint = $("#models-in-session");
  if (!state.session) {
    hint.textContent = "";
    hint.title = "";
    return;
  }
  // The server tracks resonances only: say which modes of the models have no row, and why.
  const notes = [];
  const untracked = [];
  for (const id of state.session.models) {
    const m = state.models.get(id);
    if (!m || !m.modes.length || !keys.some((k) => state.modeRows.get(k).model === id)) continue;
    // A server that says `tracked` per mode sends every mode; an older one only the tracked.
    const missing = m.modes.filter((md) => {
      const row = state.modeRows.get(keyOf(id, md.index));
      return !row || row.tracked === false;
    });
    // A mode whose window is still filling is not yet either (every mode, at a pass's start).
    const warming = m.modes.map((md) => state.modeRows.get(keyOf(id, md.index))).filter((row) => row?.warming_up);
    if (warming.length) {
      const lefts = warming.map((row) => row.warmup_left_s).filter((x) => x !== null && x !== undefined);
      const left = lefts.length ? ` (${warmupLeft(Math.max(...lefts))})` : "";
      notes.push(`${warming.length} of ${m.modes.length} modes warming up${left}`);
    }
    if (!missing.length) continue;
    notes.push(`${m.modes.length - missing.length - warming.length} of ${m.modes.length} modes tracked`);
    for (const md of missing) {
      const row = state.modeRows.get(keyOf(id, md.index));
      const why = row?.untracked_reason || (md.is_real ? "real pole" : `ζ = ${fmt(md.damping_ratio, 2)}`);
      untracked.push(`${modelName(id)} mode ${md.index}: ${fmt(md.frequency_hz, 3)} Hz, ${why}`);
    }
  }
  if (bad.length) notes.push(`observer health: ${bad.map((h) => modelName(h.model)).join(", ")} out of bounds`);
  hint.textContent = [state.session.models.map(modelName).join(", "), ...notes].join(" · ");
  hint.title = untracked.length
    ? `Only resonances are tracked (oscillating, lightly damped, well below Nyquist). Not tracked:\n${untracked.join("\n")}`
    : "";
}

function selectMode(key) {
  state.selected = key;
  state.autoSelected = false;
  state.modalPick = null;
  seedFromHistory(key);
  const r = state.modeRows.get(key);
  if (r) focusOn(r.model);
  state.pending.delete(key);
  state.dirty.trendFull = true;
  state.dirty.table = true;
  state.dirty.hsv = true;
  state.dirty.modal = true;
  state.urgent.add("table");
  state.urgent.add("modal");
}

// ------------------------------------------------------------------ trend figure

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

/** Alarm limits of a mode, as the server sends them: per sample, or per session. */
function limitsFor(r) {
  const out = { frequency_hz: [], damping_ratio: [] };
  if (!r) return out;
  for (const q of ["frequency_hz", "damping_ratio"]) {
    const lim = r.limits?.[q];
    if (!lim) continue;
    for (const sev of ["MINOR", "MAJOR"]) {
      const band = lim[sev];
      if (Array.isArray(band) && band.length === 2) out[q].push({ severity: sev, lo: num(band[0]), hi: num(band[1]) });
    }
  }
  const th = state.session?.thresholds || null;
  if (th) {
    for (const sev of ["MINOR", "MAJOR"]) {
      const fr = th.frequency_rel?.[sev];
      if (!out.frequency_hz.length && Number.isFinite(fr) && r.reference_frequency_hz) {
        out.frequency_hz.push({ severity: sev, lo: r.reference_frequency_hz * (1 - fr), hi: r.reference_frequency_hz * (1 + fr) });
      }
      const dr = th.damping_rel?.[sev];
      if (!out.damping_ratio.length && Number.isFinite(dr) && r.reference_damping_ratio) {
        out.damping_ratio.push({ severity: sev, lo: r.reference_damping_ratio * (1 - dr), hi: r.reference_damping_ratio * (1 + dr) });
      }
    }
  }
  return out;
}

const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);

function renderTrend(full) {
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
  const title = `${modelName(r.model)} · mode ${r.index} · ${fmt(r.reference_frequency_hz)} Hz`;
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
  const b = state.buffers.get(key) || { t_s: [], amplitude: [], frequency_hz: [], damping_ratio: [] };
  const { series, count } = windowed(b, span);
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
async function seedFromHistory(key) {
  const r = state.modeRows.get(key);
  if (!state.session || !r || state.seeded.has(key) || !api.has("GET /api/sessions/{session_id}/trends")) return;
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
    b = { t_s: [], amplitude: [], frequency_hz: [], damping_ratio: [] };
    state.buffers.set(key, b);
  }
  const t0 = b.t_s.length ? b.t_s[0] : Infinity;
  const idx = s.t_s.map((t, i) => i).filter((i) => s.t_s[i] < t0 - 0.5);
  if (!idx.length) return;
  const head = { t_s: idx.map((i) => s.t_s[i]) };
  for (const q of ["amplitude", "frequency_hz", "damping_ratio"]) head[q] = idx.map((i) => s[q][i]);
  // A break between the bins and the first live sample when they do not meet.
  const gap = b.t_s.length && b.t_s[0] - head.t_s[head.t_s.length - 1] > 5;
  for (const q of ["t_s", "amplitude", "frequency_hz", "damping_ratio"]) {
    const brk = gap ? [q === "t_s" ? head.t_s[head.t_s.length - 1] + 1 : null] : [];
    b[q] = [...head[q], ...brk, ...b[q]].slice(-MAX_POINTS);
  }
  if (key === state.selected) {
    state.pending.delete(key);
    state.dirty.trendFull = true;
  }
}

async function loadHistory() {
  if (!state.session) return;
  const resolution = $("#trend-view").value === "history-1m" ? "1m" : "1s";
  try {
    state.history = await api.trends(state.session.id, resolution);
    state.history.resolution = state.history.resolution || resolution;
  } catch (err) {
    toast(`trends: ${errorText(err)}`);
    state.history = null;
  }
  state.dirty.trendFull = true;
}

// ------------------------------------------------------------------ Bode, HSV, modal

function renderBode() {
  const plot = $("#bode-plot");
  const inputs = new Set();
  const outputs = new Set();
  const cells = new Map();
  const q = state.bodeQuantity;
  const sessionModels = state.session ? state.session.models : [];
  const frames = sessionModels.map((m) => state.bode.get(m)).filter(Boolean);
  for (const b of state.bode.values()) if (!frames.includes(b)) frames.push(b);
  // Lines: the model chosen in the list (or the session's first), from its own response (a log
  // grid of 120 points; the measured frames carry the model on the Welch grid, thousands of
  // linear points that cost a redraw dearly and crowd the top decade), else from its frames.
  // Dots: what the session measured for that excitation and sensor, whichever model's frame
  // carried it (the measured transfer function belongs to the recording, not to a model).
  const lineId = state.focusModel || sessionModels[0] || null;
  const own = (id) => state.modelResp.get(id) || state.bode.get(id);
  const lineItems = [lineId, ...sessionModels].map((id) => id && own(id)).concat(frames).filter((b) => b && b.model_response);
  const pick = (resp, o, i) => (resp && resp[q] ? resp[q][o]?.[i] ?? null : null);
  for (const b of lineItems) {
    b.inputs.forEach((inp, i) => {
      b.outputs.forEach((out, o) => {
        inputs.add(inp);
        outputs.add(out);
        const key = `${inp}|${out}`;
        if (cells.has(key)) return;
        cells.set(key, { freq_hz: b.model_freq_hz || b.freq_hz, model: q === "coherence" ? null : pick(b.model_response, o, i), lineModel: b.model });
      });
    });
  }
  let measuredFrom = 0;
  for (const b of frames) {
    if (!b.measured && !b.coherence) continue;
    b.inputs.forEach((inp, i) => {
      b.outputs.forEach((out, o) => {
        const key = `${inp}|${out}`;
        const cell = cells.get(key) || { freq_hz: b.measured_freq_hz || b.freq_hz, model: null };
        if (cell.measured || cell.coherence) return;
        inputs.add(inp);
        outputs.add(out);
        cell.measured_freq_hz = b.measured_freq_hz || b.freq_hz;
        cell.measured = q === "coherence" ? null : pick(b.measured, o, i);
        cell.coherence = b.coherence ? b.coherence[o]?.[i] ?? null : b.measured?.coherence?.[o]?.[i] ?? null;
        cells.set(key, cell);
        measuredFrom += 1;
      });
    });
  }
  // Every model that drew a line (a session of one model per excitation fills one row each).
  const lineName = [...new Set([...cells.values()].map((c) => c.lineModel).filter(Boolean))].map(modelName).join(", ");
  $("#bode-title").textContent = !cells.size
    ? "rows excitations, columns sensors"
    : `lines: ${lineName}${measuredFrom ? " · dots: measured (Welch H1)" : state.session ? " · no measured dots yet (they need an excited input and a minute of data)" : " · start a session for the measured dots"}`;
  plot.dataset.measured = String(measuredFrom);
  // The paper's full 3x3 grid whenever the names are the Virgo ones; missing excitations stay empty.
  const full = (names, order) => (names.size && [...names].every((n) => order.includes(n)) ? new Set(order) : names);
  drawBode(plot, sortNames(full(inputs, INPUT_ORDER), INPUT_ORDER), sortNames(full(outputs, OUTPUT_ORDER), OUTPUT_ORDER), cells, q);
}

function unchanged(plot, what) {
  // The root font is part of what is drawn: text sizes follow it (a wall display, or a first
  // draw before the style sheet applied).
  const key = `${what}|${getComputedStyle(document.documentElement).fontSize}`;
  if (plot.dataset.drawn === key) return true;
  plot.dataset.drawn = key;
  return false;
}

function renderHsv() {
  const plot = $("#hsv-plot");
  const id = state.focusModel;
  const m = id ? state.models.get(id) : null;
  const live = id ? state.hsv.get(id) : null;
  if (unchanged(plot, `${id}|${Boolean(m)}|${live?.values?.length ?? 0}|${m?.order}`)) return;
  if (!m && !live) {
    drawHsv(plot, [], null);
    $("#hsv-title").textContent = "";
    return;
  }
  if (m && m.singular_values && m.singular_values.length > (m.order ?? 0)) {
    drawHsv(plot, m.singular_values, m.order, "index (subspace singular values)");
    $("#hsv-title").textContent = `${modelName(id)} · identification singular values, order ${m.order} chosen`;
    return;
  }
  const values = live?.values?.length ? live.values : m?.hsv || [];
  const order = m?.order ?? values.length;
  // Hankel singular values of the model: all kept; the order line marks n.
  drawHsv(plot, values, order < values.length ? order : null, "index");
  $("#hsv-title").textContent = `${modelName(id)} · order ${order}`;
}

function renderModal() {
  const plot = $("#modal-plot");
  const id = state.focusModel;
  const frame = id ? state.bode.get(id) : null;
  const own = id ? state.modelResp.get(id) : null;
  // The model's own responses when loaded, else the session's frame (the same numbers).
  const b = own && own.modal ? own : frame && frame.modal ? frame : null;
  const sel = state.selected ? state.modeRows.get(state.selected) : null;
  const highlight = sel && sel.model === id ? sel.index : state.modalPick && state.modalPick.model === id ? state.modalPick.index : null;
  if (unchanged(plot, `${id}|${Boolean(state.session)}|${b ? `${b.source || "frame"}:${b.modal_freq_hz.length}` : 0}|${state.models.has(id)}|${highlight}`)) return;
  const legend = $("#modal-legend");
  if (!b) {
    legend.replaceChildren();
    drawMessage(plot, !id ? "Select a model to see actuator → mode responses." : state.respLoading.has(id) ? "Loading the model's responses…" : "No modal transfer functions for this model.");
    $("#modal-title").textContent = id ? modelName(id) : "";
    return;
  }
  const nStates = b.modal.magnitude.length;
  const m = state.models.get(id);
  // Each mode's modal states: from the response itself, else the summary's, else by size (a
  // 2x2 block per oscillating mode, a 1x1 block per real one, in the order of the mode table).
  const withStates = (list) => list && list.length && list.every((md) => md.states && md.states.every((x) => x < nStates)) ? list : null;
  const modes = withStates(b.modes) || withStates(own?.modes) || withStates(m?.modes) || m?.modes || [];
  const explicit = Boolean(withStates(modes));
  const sizes = modes.map((md) => (md.is_real ? 1 : 2));
  const mapped = explicit || sizes.reduce((x, y) => x + y, 0) === nStates;
  let magnitude;
  let labels;
  let indices;
  let selectedTrace = null;
  if (mapped && modes.length) {
    magnitude = [];
    labels = [];
    indices = [];
    let s0 = 0;
    modes.forEach((md, k) => {
      const idx = explicit ? md.states : Array.from({ length: sizes[k] }, (_, i) => s0 + i);
      const rows = idx.map((i) => b.modal.magnitude[i]);
      s0 += sizes[k];
      // Fig. 6 shows each mode once: the magnitude of its block, sqrt(|H_a|^2 + |H_b|^2).
      magnitude.push(rows[0].map((col, j) => col.map((_, f) => Math.hypot(...rows.map((r) => r[j][f])))));
      if (md.index === highlight) selectedTrace = labels.length;
      labels.push(`mode ${md.index}  ${fmt(md.frequency_hz, 3)} Hz${md.is_real ? " (real)" : ""}`);
      indices.push(md.index);
    });
  } else {
    magnitude = b.modal.magnitude;
    labels = magnitude.map((_, s) => `state ${s}`);
    indices = magnitude.map((_, s) => s);
  }
  drawModal(plot, { freq_hz: b.modal_freq_hz, inputs: b.inputs, magnitude }, labels, selectedTrace);
  // A compact legend that doubles as a mode picker: 15 modes in Plotly's legend took half the panel.
  legend.replaceChildren(
    ...labels.map((text, k) =>
      el(
        "button",
        {
          class: `chip${k === selectedTrace ? " on" : ""}`,
          "data-mode": indices[k],
          title: k === selectedTrace ? `${text} (selected)` : `show ${text} in bold`,
          onclick: () => pickModalMode(id, indices[k]),
        },
        el("span", { class: "swatch", style: `background:${color(k)}` }),
        text,
      ),
    ),
  );
  $("#modal-title").textContent = `${modelName(id)} · |H| from each actuator to each estimated mode`;
}

/** A mode chosen in Fig. 6's legend: the table's row when it has one, else only in Fig. 6. */
function pickModalMode(model, index) {
  const key = keyOf(model, index);
  if (state.modeRows.has(key)) {
    selectMode(key);
    return;
  }
  state.modalPick = { model, index };
  if (state.selected && state.modeRows.get(state.selected)?.model === model) state.selected = null;
  state.dirty.modal = true;
  state.urgent.add("modal");
}

// ------------------------------------------------------------------ models panel

function renderModels() {
  const tb = $("#model-list tbody");
  tb.replaceChildren();
  if (!state.models.size) {
    tb.append(el("tr", {}, el("td", { class: "l empty", colspan: "8", text: "no models yet: upload one or identify one" })));
  }
  for (const m of state.models.values()) {
    const stable = m.stable === undefined || m.stable === null ? "–" : m.stable ? "✓" : "✗";
    const observable = m.observable === undefined || m.observable === null ? "–" : m.observable ? "✓" : "✗";
    const tr = el(
      "tr",
      { "data-model": m.id, class: m.id === state.focusModel ? "selected" : "", onclick: () => {
        focusOn(m.id);
        state.dirty.models = true;
        state.dirty.hsv = true;
        state.dirty.modal = true;
      } },
      el("td", {}, el("input", { type: "checkbox", checked: state.use.has(m.id), title: "observe the next session with this model", onclick: (ev) => ev.stopPropagation(), onchange: (ev) => {
        if (ev.target.checked) state.use.add(m.id);
        else state.use.delete(m.id);
      } })),
      el("td", { class: "l name", title: `${m.name} (${m.id})`, text: m.name }),
      el("td", { class: "l", text: m.suspension || "–" }),
      el("td", { text: m.order ?? "–" }),
      el("td", { title: m.modes.map((d) => `${fmt(d.frequency_hz, 3)} Hz ζ=${fmt(d.damping_ratio, 2)}`).join("\n"), text: String(m.modes.length) }),
      el("td", { text: observable }),
      el("td", { text: stable }),
      el("td", {}, el("button", { title: "Delete this model", "data-testid": "delete-model", onclick: (ev) => {
        ev.stopPropagation();
        deleteModel(m.id);
      }, text: "×" })),
    );
    tb.append(tr);
  }
}

async function deleteModel(id) {
  try {
    await api.deleteModel(id);
  } catch (err) {
    toast(`delete: ${errorText(err)}`);
  }
  await loadModels();
}

async function uploadFiles(files) {
  const msg = $("#upload-msg");
  for (const file of files) {
    msg.className = "msg";
    msg.textContent = `uploading ${file.name}…`;
    try {
      const m = await api.uploadModelFile(file);
      msg.className = "msg ok";
      msg.textContent = `${file.name}: model ${m.name} accepted, order ${m.order}, ${m.modes.length} modes`;
      focusOn(m.id);
      await loadModels();
    } catch (err) {
      msg.className = "msg error";
      msg.dataset.status = err instanceof ApiError ? String(err.status) : "";
      // The server's words, verbatim.
      msg.textContent = errorText(err);
    }
  }
}

async function startIdentification() {
  const recs = [...$("#ident-recordings").selectedOptions].map((o) => o.value);
  const msg = $("#ident-msg");
  if (!recs.length) {
    msg.className = "msg error";
    msg.textContent = "Select one or more recordings.";
    return;
  }
  const orderText = $("#ident-order").value.trim();
  const order = orderText ? Number(orderText) : null;
  const names = recs.map((id) => state.recordings.find((r) => r.id === id)?.name || id);
  const name = `N4SID ${order ? `order ${order}` : "auto order"} · ${names.join(" + ")}`;
  let job;
  try {
    job = await api.startIdentification(recs, order, name);
  } catch (err) {
    msg.className = "msg error";
    msg.textContent = errorText(err);
    return;
  }
  msg.className = "msg";
  msg.textContent = `${job.state || "queued"}…`;
  $("#ident-btn").disabled = true;
  const poll = async () => {
    let s;
    try {
      s = await api.getIdentification(job.id);
    } catch (err) {
      msg.className = "msg error";
      msg.textContent = errorText(err);
      $("#ident-btn").disabled = false;
      return;
    }
    $("#ident-progress").value = s.progress ?? 0;
    if (s.state === "done") {
      $("#ident-btn").disabled = false;
      await loadModels();
      focusOn(String(s.model));
      state.dirty.hsv = true;
      state.dirty.models = true;
      const m = state.models.get(String(s.model));
      msg.className = "msg ok";
      msg.textContent = m ? `done: ${m.name}, order ${m.order} (${m.order_reason || "chosen"})` : `done: model ${s.model}`;
      return;
    }
    if (s.state === "failed" || s.state === "cancelled") {
      msg.className = "msg error";
      msg.textContent = s.error || s.state;
      $("#ident-btn").disabled = false;
      return;
    }
    msg.textContent = `${s.state} ${Math.round(100 * (s.progress ?? 0))} %`;
    window.setTimeout(poll, 500);
  };
  poll();
}

// ------------------------------------------------------------------ render loop

// A panel that takes long to draw is drawn less often: at most ~12 % of the main thread each
// (bench/ui.py at 100x: the table and trend at 5x their cost kept the page 23 % in long tasks).
function due(name) {
  const now = performance.now();
  if (state.urgent.delete(name)) {
    state.last[name] = now;
    return true;
  }
  // The table's step draws the trend as well.
  const cost = (stats[name]?.last ?? 0) + (name === "table" ? stats.trend?.last ?? 0 : 0);
  if ((state.last[name] ?? 0) + Math.max(PERIOD_MS[name], 8 * cost) > now) return false;
  state.last[name] = now;
  return true;
}

// Time spent per panel (ms, count): window.modescope.stats() shows where a busy page goes.
const stats = {};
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

// A frame that has spent this much on drawing leaves the remaining figures to the next
// frames: one long task per figure instead of one per frame with all of them (a first draw of
// the Bode grid, HSV and Fig. 6 together blocked the page for over a second).
const FRAME_BUDGET_MS = 40;

function frame() {
  const d = state.dirty;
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
      const trend = d.trend || d.trendFull || d.table;
      d.table = false;
      d.trend = false;
      d.trendFull = false;
      timed("table", () => {
        renderTable();
        renderSession();
      });
      if (trend) timed("trend", () => renderTrend(full));
    }
    if (d.alarms) {
      d.alarms = false;
      timed("alarms", renderAlarms);
    }
    if (d.bode && room() && due("bode")) {
      d.bode = false;
      timed("bode", renderBode);
    }
    if (d.hsv && room() && due("hsv")) {
      d.hsv = false;
      timed("hsv", renderHsv);
    }
    if (d.modal && room() && due("modal")) {
      d.modal = false;
      timed("modal", renderModal);
    }
    if (d.models) {
      d.models = false;
      timed("models", renderModels);
    }
  } catch (err) {
    console.warn("render", err); // keep the loop alive; a bad frame must not freeze the page
  }
  window.requestAnimationFrame(frame);
}

// ------------------------------------------------------------------ wiring

function wire() {
  $("#start-btn").addEventListener("click", startSession);
  $("#stop-btn").addEventListener("click", () => {
    stopSession();
    resetSessionData();
  });
  $("#play-btn").addEventListener("click", togglePlay);
  $("#speed-select").addEventListener("change", (ev) => {
    if (state.session) control("speed", { speed: Number(ev.target.value) });
  });
  const seek = $("#seek");
  seek.addEventListener("input", () => {
    state.seeking = true;
    renderSession();
  });
  seek.addEventListener("change", () => {
    state.seeking = false;
    seekTo(Number(seek.value));
  });
  $("#trend-view").addEventListener("change", async (ev) => {
    if (ev.target.value.startsWith("history")) await loadHistory();
    state.dirty.trendFull = true;
    state.urgent.add("table");
  });
  $("#cue-toggle").addEventListener("change", () => {
    if ($("#cue-toggle").checked && !audioCtx) {
      try {
        audioCtx = new AudioContext(); // created on a user gesture so it may play later
      } catch {
        audioCtx = null;
      }
    }
    updateTitle();
  });
  for (const b of document.querySelectorAll(".seg button")) {
    b.addEventListener("click", () => {
      for (const o of document.querySelectorAll(".seg button")) o.classList.toggle("on", o === b);
      state.bodeQuantity = b.dataset.q;
      state.dirty.bode = true;
      state.urgent.add("bode"); // the operator's click: now, not after the panel's throttling
    });
  }
  $("#alarm-form").addEventListener("submit", (ev) => {
    if (ev.submitter && ev.submitter.value === "cancel") return;
    confirmAlarmDialog(ev);
  });
  const dz = $("#dropzone");
  dz.addEventListener("dragover", (ev) => {
    ev.preventDefault();
    dz.classList.add("over");
  });
  dz.addEventListener("dragleave", () => dz.classList.remove("over"));
  dz.addEventListener("drop", (ev) => {
    ev.preventDefault();
    dz.classList.remove("over");
    if (ev.dataTransfer && ev.dataTransfer.files.length) uploadFiles([...ev.dataTransfer.files]);
  });
  dz.addEventListener("keydown", (ev) => {
    if (ev.key === "Enter") $("#model-file").click();
  });
  // A file dropped outside the zone must not navigate away from the dashboard.
  window.addEventListener("dragover", (ev) => ev.preventDefault());
  window.addEventListener("drop", (ev) => ev.preventDefault());
  $("#model-file").addEventListener("change", (ev) => {
    uploadFiles([...ev.target.files]);
    ev.target.value = "";
  });
  $("#ident-btn").addEventListener("click", startIdentification);
  // The root font grows with the window (wall displays): redraw the figures' text to match.
  let rootFont = getComputedStyle(document.documentElement).fontSize;
  window.addEventListener("resize", () => {
    const now = getComputedStyle(document.documentElement).fontSize;
    if (now === rootFont) return;
    rootFont = now;
    for (const id of ["#hsv-plot", "#modal-plot"]) delete $(id).dataset.drawn;
    for (const k of ["trendFull", "bode", "hsv", "modal"]) state.dirty[k] = true;
    for (const k of ["table", "bode", "hsv", "modal"]) state.urgent.add(k); // not after the throttling
  });
  $("#source-select").addEventListener("change", () => {
    sourceTitle();
    const rec = state.recordings.find((r) => r.id === $("#source-select").value);
    if (!rec || !rec.suspension) return;
    for (const m of state.models.values()) {
      if (!m.suspension || m.suspension === rec.suspension) state.use.add(m.id);
      else state.use.delete(m.id);
    }
    state.dirty.models = true;
  });
  document.addEventListener("keydown", (ev) => {
    const t = ev.target;
    const typing = t instanceof HTMLElement && (t.isContentEditable || ["INPUT", "SELECT", "TEXTAREA"].includes(t.tagName)) && !(t.id === "seek");
    if (typing || $("#alarm-dialog").open) return;
    if (ev.key === " " || ev.code === "Space") {
      ev.preventDefault();
      togglePlay();
    } else if ((ev.key === "ArrowLeft" || ev.key === "ArrowRight") && state.session) {
      ev.preventDefault();
      const step = ev.shiftKey ? 600 : 60;
      seekTo((state.session.position_s ?? 0) + (ev.key === "ArrowLeft" ? -step : step));
    }
  });
  window.setInterval(async () => {
    // Demo recordings and identified models appear in the background; keep the lists fresh.
    await loadModels();
    if (!state.session) await loadRecordings();

  }, 5000);
  window.setInterval(() => {
    if (state.session) refreshAlarms();
  }, 10000);
}

async function pollHealth() {
  let h;
  try {
    h = await api.health();
  } catch {
    return;
  }
  const demo = h && h.demo ? h.demo : null;
  const pill = $("#demo-state");
  const busy = demo && !["off", "ready", "done", "running", "failed"].includes(demo.state);
  pill.hidden = !busy && !(demo && demo.state === "failed");
  if (demo && !pill.hidden) {
    pill.textContent = demo.state === "failed" ? `demo failed: ${demo.detail || ""}` : `demo: ${demo.state} · ${Math.round(100 * (demo.progress || 0))} %`;
    pill.title = demo.detail || "";
  }
  if (busy) window.setTimeout(pollHealth, 3000);
  else if (state.demoWasBusy) {
    await Promise.all([loadRecordings(), loadModels()]);
  }
  state.demoWasBusy = Boolean(busy);
}

async function main() {
  wire();
  setConn("idle");
  drawMessage($("#trend-plot"), "Start a session, then pick a mode in the table.");
  await api.capabilities();
  await Promise.all([loadModels(), pollHealth()]);
  await loadRecordings();
  // Open on the demo's replay when it runs, so the first look shows a live dashboard.
  const demo = state.live.find((x) => x.id === "demo");
  if (demo && !state.session) {
    $("#source-select").value = `live:${demo.id}`;
    joinLive(demo.id);
  }
  window.requestAnimationFrame(frame);
  // A read-only handle for operators' consoles and the end-to-end tests.
  window.modescope = {
    sessionId: () => state.session?.id ?? null,
    connection: () => state.connState,
    /** Session time of the latest sample of a mode row ("model:index"). */
    modeTime: (key) => state.modeRows.get(key)?.t ?? null,
    stats: () => JSON.parse(JSON.stringify({ ...stats, ws: wsStats })),
  };
  document.body.dataset.ready = "1";
}

main();
