// The session bar: the source list (recordings to replay, running sessions to join), start,
// stop, restart, play / pause, seek, speed, the clock and the connection; the keyboard
// shortcuts. It says whose session its controls act on: one's own replay, or a joined one
// (the demo's, another tab's, a live suspension), which it changes only after asking, since
// it changes for everyone watching it; and a session being started shows its progress.

import { api, connectSession } from "../api.js";
import { mergeSession } from "../frames.js";
import { mark, markAll } from "../scheduler.js";
import { modelName, resetStream, state } from "../state.js";
import { $, el, errorText, fmtClock, fmtDuration, toast } from "../ui.js";
import { refreshAlarms } from "./alarms.js";
import { clearTable } from "./modes.js";
import { focusOn, loadModelResponse } from "./models.js";
import { confirmShared, endProgress, ownerText, progressShown, sessionName, showProgress } from "./shared.js";

/** Receives the session's decoded frames (main.js), set by wireSession. */
let onFrame = null;

export async function loadRecordings() {
  try {
    state.recordings = await api.listRecordings();
  } catch (err) {
    toast(`recordings: ${errorText(err)}`);
    return;
  }
  // Running sessions (live suspensions, the demo's looping replay) can be joined.
  let sessions = [];
  try {
    sessions = await api.listSessions();
  } catch {
    sessions = [];
  }
  state.live = sessions.filter((x) => !["finished", "failed"].includes(x.state));
  showDemoFailure(sessions.find((x) => x.id === "demo" && x.state === "failed"));
  fillSources();
  const ident = $("#ident-recordings");
  const chosen = new Set([...ident.selectedOptions].map((o) => o.value));
  ident.replaceChildren(...state.recordings.map((r) => el("option", { value: r.id, text: r.name, selected: chosen.has(r.id) })));
  ident.size = Math.min(6, Math.max(3, state.recordings.length)); // every demo recording in view
}

/** The demo's replay is what a first look expects to join: say so when it has failed. */
function showDemoFailure(demoFailed) {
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
}

/** Full names, the suspension and the length: an operator picks a recording by what it is. */
function fillSources() {
  const sel = $("#source-select");
  const prev = sel.value;
  sel.replaceChildren();
  if (!state.recordings.length && !state.live.length) sel.append(el("option", { value: "", text: "no recordings yet" }));
  const liveGroup = el("optgroup", { label: "running sessions (join)" });
  for (const x of state.live) {
    const isLive = x.kind === "live" || x.state === "live";
    const rec = state.recordings.find((r) => r.id === x.recording);
    const speed = x.speed ? ` · ${x.speed}×` : "";
    const text = isLive ? `● live ${x.suspension || x.id.replace(/^live-/, "")}` : `▶ ${x.id === "demo" ? "demo" : "running"} replay: ${rec ? rec.name : x.recording || x.id}${speed}`;
    liveGroup.append(el("option", { value: `live:${x.id}`, text, title: rec?.description || text }));
  }
  if (state.live.length) sel.append(liveGroup);
  const recGroup = el("optgroup", { label: "recordings (replay)" });
  for (const r of state.recordings) {
    const dur = r.duration_s ? ` · ${fmtDuration(r.duration_s)}` : "";
    const text = `${r.name}${r.suspension ? ` · ${r.suspension}` : ""}${dur}`;
    recGroup.append(el("option", { value: r.id, text, title: r.description ? `${text}: ${r.description}` : text }));
  }
  if (state.recordings.length) sel.append(recGroup);
  if (prev && [...sel.options].some((o) => o.value === prev)) sel.value = prev;
  else {
    // Prefer an ambient (monitoring) recording: that is what a replay is for.
    const ambient = state.recordings.find((r) => /ambient|drift|monitor/i.test(`${r.name} ${r.excitation} ${r.id}`));
    if (ambient) sel.value = ambient.id;
  }
  sourceTitle();
}

function sourceTitle() {
  const sel = $("#source-select");
  sel.title = sel.selectedOptions[0]?.title || "A recording to replay, or a running session to join";
}

function setConn(s) {
  // Frames sent before this tab (re)connected are not replayed: read the alarm list again.
  if (s === "open" && state.connState !== "open") refreshAlarms();
  state.connState = s;
  const c = $("#conn");
  c.className = `pill conn-${s}`;
  c.textContent = { idle: "offline", connecting: "connecting…", open: "connected", closed: "disconnected" }[s] || s;
}

/** Forget the session's stream and the rows on the page. */
export function resetSessionData() {
  resetStream(state);
  markAll();
  clearTable();
}

/** Show a session (started or joined) and stream it. */
function show(s) {
  progressShown();
  state.session = s;
  for (const id of s.models) loadModelResponse(id);
  $("#models-in-session").textContent = s.models.map((id) => modelName(state, id)).join(", ");
  if (s.models.length && (!s.joined || !s.models.includes(state.focusModel))) focusOn(s.models[0]);
  renderSession();
  state.conn = connectSession(s.id, { onFrame, onState: setConn });
  refreshAlarms();
}

/** Join a running session (live, or another tab's or the demo's replay) without owning it. */
export async function joinLive(id) {
  await stopSession();
  resetSessionData();
  showProgress("joining the session");
  try {
    show({ ...(await api.getSession(id)), joined: true });
  } catch (err) {
    endProgress();
    toast(`Could not join the session: ${errorText(err)}`);
  }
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
  const speed = Number($("#speed-select").value);
  showProgress(`starting: opening ${rec ? rec.name : recording} and ${models.length} model${models.length === 1 ? "" : "s"}`);
  $("#session-state").textContent = "starting";
  $("#session-state").className = "pill state-starting";
  $("#start-btn").disabled = true;
  let s;
  try {
    s = await api.startSession({ recording, models, speed });
  } catch (err) {
    endProgress();
    renderSession();
    toast(`Could not start the session: ${errorText(err)}`);
    return;
  } finally {
    $("#start-btn").disabled = false;
  }
  show({ ...s, models: s.models.length ? s.models : models, joined: false });
}

export async function stopSession() {
  if (state.conn) {
    state.conn.close();
    state.conn = null;
  }
  const s = state.session;
  state.session = null;
  if (s && !s.joined) {
    try {
      await api.stopSession(s.id);
    } catch {
      /* already gone */
    }
  }
  endProgress();
  setConn("idle");
  renderSession();
}

/** Stop one's own session, or leave a joined one (it runs on for the others); then the lists. */
async function stopOrLeave() {
  await stopSession();
  resetSessionData();
  // the speed box goes back to the speed of one's next session, the source box reads fresh
  $("#speed-select").value = ownSpeed;
  await loadRecordings();
}

/** The speed one's own next session starts at (what the box said before a session showed its own). */
let ownSpeed = "100";

/** Apply an action to the session on show; `ask`: the words of the question for a joined one. */
async function control(action, extra = {}, ask = null) {
  if (!state.session) return false;
  if (ask && !(await confirmShared(ask))) {
    renderSession();
    return false;
  }
  if (!state.session) return false;
  try {
    mergeSession(state, await api.control(state.session.id, action, extra));
    renderSession();
    return true;
  } catch (err) {
    toast(`${action}: ${errorText(err)}`);
    return false;
  }
}

function togglePlay() {
  if (!state.session || state.session.kind === "live") return;
  if (state.session.state === "playing") control("pause", {}, "Pause it");
  else if (state.session.state === "finished") control("restart", {}, "Play it again from zero");
  else control("play", {}, "Play it");
}

function restart() {
  if (!state.session || state.session.kind === "live") return;
  control("restart", {}, "Restart it from zero");
}

async function seekTo(pos) {
  if (!state.session || state.session.kind === "live") return;
  const dur = state.session.duration_s ?? pos;
  const p = Math.max(0, Math.min(dur, pos));
  if (!(await confirmShared(`Move it to ${fmtClock(p)}`))) {
    renderSession(); // the slider goes back to where the session is
    return;
  }
  if (!state.session) return;
  state.session.position_s = p;
  // The live window restarts by itself when time goes back (pushPoint); forward, it just jumps.
  renderSession();
  control("seek", { position_s: p });
}

async function changeSpeed(sp) {
  const speed = Number(sp.value);
  if (!state.session) {
    ownSpeed = sp.value;
    return;
  }
  if (!state.session.joined) ownSpeed = sp.value;
  const label = speed === 0 ? "the maximum" : `${speed}×`;
  const done = await control("speed", { speed }, `Change its speed to ${label}`);
  if (!done && state.session && state.session.speed !== null) sp.value = String(state.session.speed);
}

/** The dropped-frames pill: a warning while frames are being lost (the last 10 s). */
function renderDropped() {
  const d = $("#dropped");
  const dropped = Math.max(state.dropped, state.gaps);
  const now = performance.now();
  if (dropped > state.droppedSeen) {
    state.droppedSeen = dropped;
    state.droppedAt = now;
  }
  const recent = state.droppedAt !== null && now - state.droppedAt < 10000;
  d.textContent = `dropped ${dropped}`;
  d.classList.toggle("warn", recent);
  d.title = dropped
    ? `${dropped} frames the server dropped because this tab read too slowly${recent ? " (still dropping)" : ""}: the table shows the newest values, the live trend has gaps`
    : "Frames the server dropped for this tab";
}

export function renderSession() {
  const s = state.session;
  const active = Boolean(s);
  const live = active && (s.kind === "live" || s.state === "live");
  const stop = $("#stop-btn");
  stop.disabled = !active;
  stop.textContent = active && s.joined ? "Leave" : "Stop";
  stop.title = active && s.joined ? `Stop watching ${sessionName(s)}: it runs on for the others` : "Stop your session (the server ends it)";
  const owner = $("#session-owner");
  owner.textContent = ownerText(s);
  owner.className = `pill owner ${active ? (s.joined ? "shared" : "own") : ""}`;
  owner.title = active ? `The controls act on ${s.joined ? `${sessionName(s)}, shared with everyone watching it: changing it asks first` : "your own replay"}` : "No session";
  const restartBtn = $("#restart-btn");
  restartBtn.disabled = !active || live || !["playing", "paused", "finished"].includes(s.state);
  restartBtn.title = active && s.joined ? `Restart ${sessionName(s)} from zero (asks first: it is shared)` : "Restart the replay from zero";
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
  // The source box names the joined session with its speed: keep it the session's own.
  const listed = state.live.find((x) => x.id === s.id);
  if (listed && s.speed !== null && listed.speed !== s.speed) {
    listed.speed = s.speed;
    fillSources();
  }
  st.textContent = `${s.state}${s.speed !== null ? ` · ${s.speed === 0 ? "max" : `${s.speed}×`}` : ""}`;
  st.className = `pill state-${s.state}`;
  // The speed box shows the session's speed (a joined session may run at any speed).
  const sp = $("#speed-select");
  if (s.speed !== null && Number(sp.value) !== s.speed && document.activeElement !== sp) {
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
  renderDropped();
}

/** What takes keys itself: a key pressed there is the control's, not a shortcut. */
const CONTROLS = "button, input, select, textarea, a[href], summary, [tabindex], [contenteditable]";

/**
 * Space plays or pauses, the arrows seek (shift: 10x), only when the focus is on no control:
 * Space on a focused button presses that button, the arrows on the slider move the slider.
 */
function onKey(ev) {
  const t = ev.target;
  if ((t instanceof Element && t !== document.body && t.closest(CONTROLS)) || $("#alarm-dialog").open || $("#shared-dialog").open) return;
  if (ev.key === " " || ev.code === "Space") {
    ev.preventDefault();
    togglePlay();
  } else if ((ev.key === "ArrowLeft" || ev.key === "ArrowRight") && state.session) {
    ev.preventDefault();
    const step = ev.shiftKey ? 600 : 60;
    seekTo((state.session.position_s ?? 0) + (ev.key === "ArrowLeft" ? -step : step));
  }
}

/** Wire the bar; `frames` receives the session's decoded frames. */
export function wireSession(frames) {
  onFrame = frames;
  setConn("idle");
  $("#start-btn").addEventListener("click", startSession);
  $("#stop-btn").addEventListener("click", stopOrLeave);
  $("#restart-btn").addEventListener("click", restart);
  $("#play-btn").addEventListener("click", togglePlay);
  ownSpeed = $("#speed-select").value;
  $("#speed-select").addEventListener("change", (ev) => changeSpeed(ev.target));
  const seek = $("#seek");
  seek.addEventListener("input", () => {
    state.seeking = true;
    renderSession();
  });
  seek.addEventListener("change", () => {
    state.seeking = false;
    seekTo(Number(seek.value));
  });
  $("#source-select").addEventListener("change", () => {
    sourceTitle();
    const rec = state.recordings.find((r) => r.id === $("#source-select").value);
    if (!rec || !rec.suspension) return;
    for (const m of state.models.values()) {
      if (!m.suspension || m.suspension === rec.suspension) state.use.add(m.id);
      else state.use.delete(m.id);
    }
    mark("models");
  });
  document.addEventListener("keydown", onKey);
}
