// The Alarms panel: the active list with acknowledge and shelve, the history table, the
// acknowledge / shelve dialog, the audible and title-bar cue.

import { api, ApiError } from "../api.js";
import { applyAlarm } from "../frames.js";
import { modelName, state } from "../state.js";
import { $, SEV_RANK, el, errorText, fmt, fmtClock, sevBadge, toast } from "../ui.js";

/** Whether an alarm is active: not resolved, or fired and nobody acknowledged it. */
export function isActive(a) {
  return a.state !== "resolved" || (a.fired_s !== null && !a.acknowledged);
}

/** The worst active alarm of a model's mode (ownOnly: not the model-wide ones). */
export function worstAlarm(model, index, { ownOnly = false } = {}) {
  let worst = null;
  for (const a of state.alarms.values()) {
    if (a.model !== model || !isActive(a)) continue;
    const modelWide = a.mode === null;
    if ((modelWide && ownOnly) || (!modelWide && a.mode !== index)) continue;
    if (!worst || SEV_RANK[a.severity] > SEV_RANK[worst.severity] || (a.state === "firing" && worst.state !== "firing")) worst = a;
  }
  return worst;
}

let audioCtx = null;
/** Carries out a reducer change (main.js's `apply`), set by wireAlarms. */
let applyChange = null;

/** Create the audio context on the operator's gesture (ticking the cue), so it may play later. */
export function primeAudio() {
  if (audioCtx) return;
  try {
    audioCtx = new AudioContext();
  } catch {
    audioCtx = null;
  }
}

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

/** The cue for a newly firing alarm, when the operator asked for it. */
export function cue() {
  if ($("#cue-toggle").checked) beep();
}

/** Read the session's whole alarm list (frames sent before this tab connected are not replayed). */
export async function refreshAlarms() {
  if (!state.session) return;
  try {
    for (const a of await api.alarms(state.session.id)) applyChange(applyAlarm(state, a));
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`alarms: ${errorText(err)}`);
  }
}

export function updateTitle() {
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
const ALARM_UNIT = { frequency: " Hz", damping: "", observer_health: " × expected NIS", no_data: "" };
const KIND_TEXT = { frequency: "frequency", damping: "damping ratio", observer_health: "observer health (NIS)", no_data: "no data" };

const alarmPasses = () => new Set([...state.alarms.values()].map((a) => a.pass_number));
const alarmModels = () => new Set([...state.alarms.values()].map((a) => a.model));
/** "pass 3 · " when the session's alarms come from several passes over the data (a looping replay). */
const passText = (a) => (alarmPasses().size > 1 ? `pass ${a.pass_number} · ` : "");
// Newest first: a later pass, then a later session time.
const byRecency = (a, b) => b.pass_number - a.pass_number || (b.since_s ?? 0) - (a.since_s ?? 0);

/**
 * What an alarm is about, most telling first (mode, quantity, value against reference), so a
 * narrow list still shows it; the model's name only when several models alarm.
 */
function alarmText(a, { model = alarmModels().size > 1, message = false } = {}) {
  const mode = a.mode === null ? "" : `mode ${a.mode} · `;
  const unit = ALARM_UNIT[a.kind];
  const val = a.value !== null ? ` ${fmt(a.value)}${unit}` : "";
  const ref = a.reference !== null ? ` (ref ${fmt(a.reference)}${unit})` : "";
  const who = model ? ` · ${modelName(state, a.model)}` : "";
  return `${mode}${KIND_TEXT[a.kind]}${val}${ref} · since ${passText(a)}${fmtClock(a.since_s)}${who}${message && a.message ? `\n${a.message}` : ""}`;
}

function activeItem(a) {
  const shelved = a.shelved_until_s !== null && a.shelved_until_s > (state.session?.position_s ?? 0);
  const li = el(
    "li",
    { class: `alarm ${a.acknowledged ? "acked" : ""}`, "data-alarm": a.id, "data-model": a.model, "data-state": a.state, "data-severity": a.severity },
    sevBadge(a.severity, { pending: a.state === "pending", unacked: a.state === "firing" && !a.acknowledged && !shelved }),
    el("span", { class: "pill", text: a.state }),
    el("span", { class: "what", title: alarmText(a, { model: true, message: true }), text: alarmText(a) }),
  );
  if (shelved) li.append(el("span", { class: "pill", title: a.shelve_reason, text: `shelved to ${fmtClock(a.shelved_until_s)}` }));
  li.append(
    el("button", { "data-testid": "ack", disabled: a.acknowledged, title: "Acknowledge", onclick: () => openAlarmDialog(a, "ack"), text: a.acknowledged ? "acked" : "Ack" }),
    el("button", { "data-testid": "shelve", title: "Shelve with a reason", onclick: () => openAlarmDialog(a, "shelve"), text: "Shelve" }),
  );
  return li;
}

function historyRow(a) {
  const utc = a.since_utc ? `, ${a.since_utc.replace("T", " ").replace("Z", " UTC")}` : "";
  const unit = ALARM_UNIT[a.kind];
  return el(
    "tr",
    { "data-pass": a.pass_number },
    el("td", { class: "clock", title: `${fmt(a.since_s, 6)} s of session time of pass ${a.pass_number}${utc}`, text: `${passText(a)}${fmtClock(a.since_s)}` }),
    el("td", { class: "l name col-model", title: modelName(state, a.model), text: modelName(state, a.model) }),
    el("td", { text: a.mode ?? "–" }),
    el("td", { class: "l", title: KIND_TEXT[a.kind], text: a.kind === "observer_health" ? "health" : a.kind }),
    el("td", { class: "l", text: a.state }),
    el("td", {}, sevBadge(a.severity, { pending: a.state === "pending" })),
    el("td", { title: `${fmt(a.value, 6)}${unit}`, text: fmt(a.value) }),
    el("td", { title: `${fmt(a.reference, 6)}${unit}`, text: fmt(a.reference) }),
    el("td", { text: a.acknowledged ? "✓" : "" }),
  );
}

export function renderAlarms() {
  const all = [...state.alarms.values()];
  const active = all.filter(isActive).sort((a, b) => SEV_RANK[b.severity] - SEV_RANK[a.severity] || byRecency(a, b));
  const ul = $("#alarm-active");
  ul.replaceChildren();
  if (!active.length) ul.append(el("li", { class: "none", text: state.session ? "no active alarms" : "no session" }));
  for (const a of active) ul.append(activeItem(a));
  const firing = active.filter((a) => a.state === "firing").length;
  $("#alarm-count").textContent = all.length ? `${firing} firing · ${active.length} active · ${all.length} total` : "";
  // One model alarming: its name is in the modes panel, not repeated on every row.
  $("#alarm-history").classList.toggle("one-model", alarmModels().size <= 1);
  $("#alarm-history tbody").replaceChildren(...all.sort(byRecency).slice(0, 200).map(historyRow));
  updateTitle();
}

// ------------------------------------------------------------------ the dialog

const dialog = { alarm: null, action: "ack" };

function openAlarmDialog(a, action) {
  dialog.alarm = a;
  dialog.action = action;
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
  if (!dialog.alarm || !state.session) return;
  const reason = $("#alarm-reason").value.trim();
  if (dialog.action === "shelve" && !reason) {
    $("#alarm-dialog-error").textContent = "Shelving needs a reason.";
    return;
  }
  try {
    if (dialog.action === "ack") await api.ack(state.session.id, dialog.alarm.id, reason);
    else await api.shelve(state.session.id, dialog.alarm.id, reason, Number($("#shelve-duration").value));
  } catch (err) {
    $("#alarm-dialog-error").textContent = errorText(err);
    return;
  }
  $("#alarm-dialog").close();
  await refreshAlarms();
}

/** Wire the dialog; `apply` carries out a reducer change (main.js). */
export function wireAlarms(apply) {
  applyChange = apply;
  $("#alarm-form").addEventListener("submit", (ev) => {
    if (ev.submitter && ev.submitter.value === "cancel") return;
    confirmAlarmDialog(ev);
  });
  $("#cue-toggle").addEventListener("change", () => {
    if ($("#cue-toggle").checked) primeAudio();
    updateTitle();
  });
}
