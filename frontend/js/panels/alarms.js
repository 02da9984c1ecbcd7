// The Alarms panel: the active list after ISA-18.2 / EEMUA 191 (firing first, then cleared
// and unacknowledged, newest first within a severity; each state its own shape and word),
// acknowledge and shelve (alarm_dialog.js), the history (alarm_history.js), the audible and
// title-bar cue. One click or Enter on an alarm opens its mode and trend.

import { api, ApiError } from "../api.js";
import { applyAlarm } from "../frames.js";
import { mark } from "../scheduler.js";
import { SEV_RANK, keyOf, state } from "../state.js";
import { $, el, errorText, onEnter, reconcile, sevBadge, toast } from "../ui.js";
import { openAlarmDialog, wireAlarmDialog } from "./alarm_dialog.js";
import { historyStale, loadAlarmHistory, updateModeFilter, wireAlarmHistory } from "./alarm_history.js";
import { ISA, ackText, alarmTags, alarmText, byPriority, isActive, isaChip, raisedText, shelfText, tagsText } from "./alarm_view.js";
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

/** The ISA states the server is asked for when the whole active list is read again. */
const ACTIVE_STATES = ["firing_unacknowledged", "firing_acknowledged", "cleared_unacknowledged", "pending", "shelved", "suppressed"];

/** Read the session's active alarms (frames sent before this tab connected are not replayed). */
export async function refreshAlarms() {
  if (!state.session) return;
  try {
    const { alarms } = await api.alarms(state.session.id, { state: ACTIVE_STATES, limit: 1000 });
    for (const a of alarms) applyChange(applyAlarm(state, a));
    mark("alarms"); // a session with no alarm yet says so (the list read "no session" before)
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`alarms: ${errorText(err)}`);
  }
  historyStale();
}

export function updateTitle() {
  const unacked = [...state.alarms.values()].filter((a) => a.isa_state === "firing_unacknowledged");
  if ($("#cue-toggle").checked && unacked.length) {
    const worst = unacked.reduce((w, a) => (SEV_RANK[a.severity] > SEV_RANK[w.severity] ? a : w));
    document.title = `⚠ ${worst.severity} (${unacked.length}) · modescope`;
  } else {
    document.title = "modescope";
  }
}

/** alarm id -> its item in the active list, kept across updates (its buttons keep the focus). */
const items = new Map();
const noneItem = el("li", { class: "none" });

/** An alarm opens its mode (its row and trend), or its model when it is the model's own. */
export function openAlarm(id) {
  const a = state.alarms.get(id);
  if (!a) return;
  const key = a.mode === null ? null : keyOf(a.model, a.mode);
  if (key && state.modeRows.has(key)) {
    selectMode(key);
    document.querySelector(`#mode-table tr[data-key="${CSS.escape(key)}"]`)?.scrollIntoView({ block: "nearest" });
    $("#trend-card").scrollIntoView({ block: "nearest" });
  } else if (a.model !== "*") focusOn(a.model);
}

function makeItem(id) {
  const open = () => openAlarm(id);
  // After the server took the operator's word the focus comes back to the row (its Ack
  // button is disabled by then, and a disabled button drops the focus).
  const back = async () => {
    await refreshAlarms();
    items.get(id)?.li.focus();
  };
  const dialog = (action) => () => openAlarmDialog(state.alarms.get(id), action, back);
  const it = {
    li: el("li", { "data-alarm": id, tabindex: "0", onkeydown: onEnter(open), onclick: (ev) => ev.target.closest("button") || open() }),
    isa: el("span"),
    isaKey: "",
    badge: el("span"),
    badgeKey: "",
    tags: el("span", { class: "tags", hidden: true }),
    tagsKey: "",
    what: el("span", { class: "what" }),
    when: el("span", { class: "when clock" }),
    note: el("span", { class: "note" }),
    ack: el("button", { "data-testid": "ack", title: "Acknowledge, with a reason", onclick: dialog("ack") }),
    shelve: el("button", { "data-testid": "shelve", title: "Shelve for a time, with a reason", onclick: dialog("shelve"), text: "Shelve" }),
  };
  it.li.append(it.isa, it.badge, it.tags, it.what, it.when, it.note, it.ack, it.shelve);
  return it;
}

/** The alarm's item in the active list, updated in place. */
function activeItem(a) {
  let it = items.get(a.id);
  if (!it) {
    it = makeItem(a.id);
    items.set(a.id, it);
  }
  it.li.className = `alarm isa-row-${a.isa_state}${a.acknowledged ? " acked" : ""}`;
  Object.assign(it.li.dataset, { model: a.model, state: a.state, isa: a.isa_state, severity: a.severity });
  if (it.isaKey !== a.isa_state) {
    const fresh = isaChip(a);
    it.isa.replaceWith(fresh);
    it.isa = fresh;
    it.isaKey = a.isa_state;
  }
  const badgeKey = `${a.severity}|${a.state === "pending"}|${a.isa_state === "firing_unacknowledged"}`;
  if (badgeKey !== it.badgeKey) {
    const fresh = sevBadge(a.severity, { pending: a.state === "pending", unacked: a.isa_state === "firing_unacknowledged" });
    it.badge.replaceWith(fresh);
    it.badge = fresh;
    it.badgeKey = badgeKey;
  }
  const tagsKey = tagsText(a);
  if (tagsKey !== it.tagsKey) {
    it.tags.replaceChildren(...alarmTags(a));
    it.tags.hidden = !tagsKey;
    it.tagsKey = tagsKey;
  }
  it.what.textContent = alarmText(a);
  it.what.title = alarmText(a, { model: true, message: true });
  it.when.textContent = raisedText(a);
  it.when.title = `first raised at ${raisedText(a)} of session time; its state since ${a.since_utc ? a.since_utc.replace("T", " ").replace("Z", " UTC") : "?"}`;
  const shelved = a.isa_state === "shelved";
  const note = shelved ? shelfText(a) : a.isa_state === "suppressed" ? "suppressed by its model's alarm" : ackText(a);
  it.note.textContent = note;
  it.note.hidden = !note;
  it.note.className = `note pill${shelved ? " shelf" : ""}`;
  it.note.title = shelved ? `shelved by ${a.shelved_by}: ${a.shelve_reason}` : note;
  it.ack.disabled = a.acknowledged;
  it.ack.textContent = a.acknowledged ? "acked" : "Ack";
  it.li.setAttribute("aria-label", `${ISA[a.isa_state].word}, ${a.severity}${tagsKey ? `, ${tagsKey}` : ""}: ${alarmText(a, { model: true })}, raised ${raisedText(a)}`);
  return it.li;
}

/** Forget the rows of the list (a new session: its alarms are others). */
function prune(map, keep) {
  for (const id of map.keys()) if (!keep.has(id)) map.delete(id);
}

export function renderAlarms() {
  const all = [...state.alarms.values()];
  const active = all.filter(isActive).sort(byPriority);
  prune(items, new Set(active.map((a) => a.id)));
  noneItem.textContent = state.session ? "no active alarms" : "no session";
  reconcile($("#alarm-active"), active.length ? active.map(activeItem) : [noneItem]);
  const firing = active.filter((a) => a.state === "firing" && a.isa_state !== "shelved" && a.isa_state !== "suppressed").length;
  const cleared = active.filter((a) => a.isa_state === "cleared_unacknowledged").length;
  const aside = active.length - firing - cleared;
  $("#alarm-count").textContent = all.length ? `${firing} firing · ${cleared} cleared unacked${aside ? ` · ${aside} other` : ""}` : "";
  if (!state.session) loadAlarmHistory();
  else historyStale();
  updateModeFilter();
  updateTitle();
}

/** Wire the dialog, the history's filters; `apply` carries out a reducer change (main.js). */
export function wireAlarms(apply) {
  applyChange = apply;
  wireAlarmDialog();
  wireAlarmHistory();
  $("#cue-toggle").addEventListener("change", () => {
    if ($("#cue-toggle").checked) primeAudio();
    updateTitle();
  });
}
