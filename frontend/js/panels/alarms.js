// The Alarms panel: the active list with acknowledge and shelve, the history table, the
// acknowledge / shelve dialog, the audible and title-bar cue.

import { api, ApiError } from "../api.js";
import { applyAlarm } from "../frames.js";
import { SEV_RANK, isActive, keyOf, modelName, state } from "../state.js";
import { $, el, errorText, fmt, fmtClock, onEnter, reconcile, sevBadge, toast } from "../ui.js";
import { selectMode } from "./modes.js";
import { focusOn } from "./models.js";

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

/** alarm id -> its item in the active list {li, badge, badgeKey, pill, what, shelf, ack}, kept across updates. */
const items = new Map();
/** alarm id -> its row in the history table. */
const historyRows = new Map();
const noneItem = el("li", { class: "none" });

/** An alarm opens its mode (its row and trend), or its model when it is the model's own. */
function openAlarm(id) {
  const a = state.alarms.get(id);
  if (!a) return;
  const key = a.mode === null ? null : keyOf(a.model, a.mode);
  if (key && state.modeRows.has(key)) selectMode(key);
  else focusOn(a.model);
}

function makeItem(id) {
  const open = () => openAlarm(id);
  const it = {
    li: el("li", { "data-alarm": id, tabindex: "0", onkeydown: onEnter(open), onclick: (ev) => ev.target.closest("button") || open() }),
    badge: el("span"),
    badgeKey: "",
    pill: el("span", { class: "pill" }),
    what: el("span", { class: "what" }),
    shelf: el("span", { class: "pill" }),
    ack: el("button", { "data-testid": "ack", title: "Acknowledge", onclick: () => openAlarmDialog(state.alarms.get(id), "ack") }),
    shelve: el("button", { "data-testid": "shelve", title: "Shelve with a reason", onclick: () => openAlarmDialog(state.alarms.get(id), "shelve"), text: "Shelve" }),
  };
  it.li.append(it.badge, it.pill, it.what, it.shelf, it.ack, it.shelve);
  return it;
}

/** The alarm's item in the active list, updated in place (its buttons keep the focus). */
function activeItem(a) {
  let it = items.get(a.id);
  if (!it) {
    it = makeItem(a.id);
    items.set(a.id, it);
  }
  const shelved = a.shelved_until_s !== null && a.shelved_until_s > (state.session?.position_s ?? 0);
  it.li.className = `alarm ${a.acknowledged ? "acked" : ""}`;
  Object.assign(it.li.dataset, { model: a.model, state: a.state, severity: a.severity });
  const badge = { pending: a.state === "pending", unacked: a.state === "firing" && !a.acknowledged && !shelved };
  const badgeKey = `${a.severity}|${badge.pending}|${badge.unacked}`;
  if (badgeKey !== it.badgeKey) {
    const fresh = sevBadge(a.severity, badge);
    it.badge.replaceWith(fresh);
    it.badge = fresh;
    it.badgeKey = badgeKey;
  }
  it.pill.textContent = a.state;
  it.what.textContent = alarmText(a);
  it.what.title = alarmText(a, { model: true, message: true });
  it.shelf.hidden = !shelved;
  it.shelf.title = a.shelve_reason;
  it.shelf.textContent = shelved ? `shelved to ${fmtClock(a.shelved_until_s)}` : "";
  it.ack.disabled = a.acknowledged;
  it.ack.textContent = a.acknowledged ? "acked" : "Ack";
  it.li.setAttribute("aria-label", `${a.severity} ${a.state}: ${alarmText(a, { model: true })}`);
  return it.li;
}

function historyRow(a) {
  let tr = historyRows.get(a.id);
  if (!tr) {
    tr = el("tr", { "data-alarm": a.id });
    historyRows.set(a.id, tr);
  }
  const utc = a.since_utc ? `, ${a.since_utc.replace("T", " ").replace("Z", " UTC")}` : "";
  const unit = ALARM_UNIT[a.kind];
  tr.dataset.pass = String(a.pass_number);
  tr.replaceChildren(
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
  return tr;
}

/** Forget the rows of the lists (a new session: its alarms are others). */
function prune(map, keep) {
  for (const id of map.keys()) if (!keep.has(id)) map.delete(id);
}

export function renderAlarms() {
  const all = [...state.alarms.values()];
  const active = all.filter(isActive).sort((a, b) => SEV_RANK[b.severity] - SEV_RANK[a.severity] || byRecency(a, b));
  prune(items, new Set(active.map((a) => a.id)));
  noneItem.textContent = state.session ? "no active alarms" : "no session";
  reconcile($("#alarm-active"), active.length ? active.map(activeItem) : [noneItem]);
  const firing = active.filter((a) => a.state === "firing").length;
  $("#alarm-count").textContent = all.length ? `${firing} firing · ${active.length} active · ${all.length} total` : "";
  // One model alarming: its name is in the modes panel, not repeated on every row.
  $("#alarm-history").classList.toggle("one-model", alarmModels().size <= 1);
  const shown = all.sort(byRecency).slice(0, 200);
  prune(historyRows, new Set(shown.map((a) => a.id)));
  reconcile($("#alarm-history tbody"), shown.map(historyRow));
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
