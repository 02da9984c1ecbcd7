// How an alarm reads, shared by the active list, the history and the dialog: its ISA-18.2 state
// as a shape and a word (never colour alone), what it is about, when it was raised, who
// acknowledged or shelved it and until when.

import { ISA_STATES } from "../api_alarms.js";
import { SEV_RANK, modelName, state } from "../state.js";
import { el, fmt, fmtClock } from "../ui.js";

/**
 * The ISA-18.2 states (EEMUA 191's alarm display): each its own shape and word. The shapes
 * differ in fill (solid, outline, dotted), so they read in grey too.
 */
export const ISA = {
  firing_unacknowledged: { glyph: "▲", word: "firing, unack", help: "in alarm and not acknowledged: act on it" },
  firing_acknowledged: { glyph: "■", word: "firing, acked", help: "in alarm, acknowledged" },
  cleared_unacknowledged: { glyph: "○", word: "cleared, unack", help: "back to normal but not acknowledged: acknowledge it" },
  pending: { glyph: "◌", word: "pending", help: "above its threshold, not yet for the hold time" },
  shelved: { glyph: "‖", word: "shelved", help: "shelved by an operator for a time" },
  suppressed: { glyph: "⊘", word: "suppressed", help: "suppressed by design: its model's observer or data is in alarm" },
  normal: { glyph: "✓", word: "normal", help: "cleared and acknowledged" },
};

/** The active list's order: firing first, then cleared and unacknowledged, ... (ISA_STATES). */
export const ISA_RANK = Object.fromEntries(ISA_STATES.map((s, i) => [s, i]));

/** Whether an alarm is on the active list: any ISA state but normal. */
export const isActive = (a) => a.isa_state !== "normal";

/** The ISA chip: the shape and the word, with the state in its title. */
export function isaChip(a) {
  const s = ISA[a.isa_state];
  return el("span", { class: `isa isa-${a.isa_state}`, "data-isa": a.isa_state, title: s.help }, el("span", { class: "glyph", "aria-hidden": "true", text: s.glyph }), ` ${s.word}`);
}

// Newest first: a later pass, then a later session time (the first time it was raised).
export const byRecency = (a, b) => b.pass_number - a.pass_number || (b.raised_s ?? 0) - (a.raised_s ?? 0);

/** The active list's order: ISA state, then severity, then newest first. */
export const byPriority = (a, b) => ISA_RANK[a.isa_state] - ISA_RANK[b.isa_state] || SEV_RANK[b.severity] - SEV_RANK[a.severity] || byRecency(a, b);

// What an alarm's value is, and its unit: the tracked frequency in Hz, the damping ratio (no
// unit), the observer's mean NIS over its expected value.
export const ALARM_UNIT = { frequency: " Hz", damping: "", observer_health: " × expected NIS", no_data: "", sensor_disagreement: " σ" };
export const KIND_TEXT = { frequency: "frequency", damping: "damping ratio", observer_health: "observer health (NIS)", no_data: "no data", sensor_disagreement: "sensor disagreement (LVDT vs accelerometer)" };

const alarmPasses = () => new Set([...state.alarms.values()].map((a) => a.pass_number));
export const alarmModels = () => new Set([...state.alarms.values()].map((a) => a.model));

/** When it was first raised: "pass 3 · 0:12:00" when the session has seen several passes. */
export const raisedText = (a) => `${alarmPasses().size > 1 || a.pass_number > 1 ? `pass ${a.pass_number} · ` : ""}${fmtClock(a.raised_s)}`;

/** A wall-clock time of the server (ISO 8601 UTC) as the operator reads it: "12:34 UTC". */
export function utcText(iso, { seconds = false } = {}) {
  if (!iso) return "";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return `${d.toISOString().slice(11, seconds ? 19 : 16)} UTC`;
}

/**
 * What an alarm is about, most telling first (mode, quantity, value against reference), so a
 * narrow list still shows it; the model's name only when several models alarm.
 */
export function alarmText(a, { model = alarmModels().size > 1, message = false } = {}) {
  const mode = a.mode === null ? (a.model === "*" ? "session · " : "whole model · ") : `mode ${a.mode} · `;
  const unit = ALARM_UNIT[a.kind];
  const val = a.value !== null ? ` ${fmt(a.value)}${unit}` : "";
  const ref = a.reference !== null ? ` (ref ${fmt(a.reference)}${unit})` : "";
  const who = model && a.model !== "*" ? ` · ${modelName(state, a.model)}` : "";
  return `${mode}${KIND_TEXT[a.kind]}${val}${ref}${who}${message && a.message ? `\n${a.message}` : ""}`;
}

/** Who acknowledged it, why and when ("" when nobody did). */
export function ackText(a) {
  if (!a.acknowledged) return "";
  const why = a.ack_reason ? `: ${a.ack_reason}` : "";
  const when = a.acknowledged_utc ? ` at ${utcText(a.acknowledged_utc)}` : "";
  return `acked by ${a.acknowledged_by || "?"}${when}${why}`;
}

/**
 * Until when a shelve lasts, in both clocks for a replay: the wall clock it counts in, and the
 * session time it ends at (or that it outlasts the recording).
 */
export function shelfText(a) {
  const wall = `shelved until ${utcText(a.shelved_until_utc)}`;
  const s = state.session;
  if (!s || s.kind !== "replay") return wall;
  if (a.shelved_until_replay_s !== null) return `${wall} · replay ${fmtClock(a.shelved_until_replay_s)}`;
  return `${wall} · past the replay's end`;
}
