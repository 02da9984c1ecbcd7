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

/**
 * The active list's order: ISA state, then severity, then a chattering alarm after the others,
 * then newest first. A chattering alarm keeps its state and severity (a chattering MAJOR is
 * still above a MINOR), but within them it goes below the alarms that fired once: it is latched
 * firing by the chattering rule, a known nuisance (EEMUA 191) that must not sit above the
 * alarm that needs the operator now, and its word and glyph say why it is still there.
 */
export const byPriority = (a, b) =>
  ISA_RANK[a.isa_state] - ISA_RANK[b.isa_state] || SEV_RANK[b.severity] - SEV_RANK[a.severity] || Number(a.chattering) - Number(b.chattering) || byRecency(a, b);

/** The chattering latch and the pending episodes, each a glyph and a word (not colour alone). */
export const TAGS = {
  chattering: { glyph: "≋", help: "chattering: it fired and cleared 3 times within 10 min of session time, so it stays firing (latched) until acknowledged and clear" },
  episodes: { glyph: "↻", help: "episodes: how many times it went pending; blips that cleared before the hold time are counted here, not given rows of their own" },
};

/** "3 episodes" when it went pending more than once ("" when once). */
export const episodesText = (a) => (a.episodes > 1 ? `${a.episodes} episodes` : "");

/** The alarm's tags: the chattering latch and its episodes, as the list, history and dialog show them. */
export function alarmTags(a) {
  const out = [];
  if (a.chattering) out.push(el("span", { class: "tag chatter", "data-tag": "chattering", title: TAGS.chattering.help }, el("span", { class: "glyph", "aria-hidden": "true", text: TAGS.chattering.glyph }), " chattering"));
  if (a.episodes > 1) out.push(el("span", { class: "tag episodes", "data-tag": "episodes", title: TAGS.episodes.help }, el("span", { class: "glyph", "aria-hidden": "true", text: TAGS.episodes.glyph }), ` ${episodesText(a)}`));
  return out;
}

/** The tags as words, for an aria-label or a tooltip ("" when none). */
export const tagsText = (a) => [a.chattering ? "chattering" : "", episodesText(a)].filter(Boolean).join(", ");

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
 * What an alarm is about, most telling first, so a narrow list still shows it: the model's name
 * when several models alarm (two models watching one plant raise the same mode's alarm: the
 * name tells their rows apart, and at the end it was cut off), then mode, quantity, value
 * against reference.
 */
export function alarmText(a, { model = alarmModels().size > 1, message = false } = {}) {
  const mode = a.mode === null ? (a.model === "*" ? "session · " : "whole model · ") : `mode ${a.mode} · `;
  const unit = ALARM_UNIT[a.kind];
  const val = a.value !== null ? ` ${fmt(a.value)}${unit}` : "";
  const ref = a.reference !== null ? ` (ref ${fmt(a.reference)}${unit})` : "";
  const who = model && a.model !== "*" ? `${modelName(state, a.model)} · ` : "";
  return `${who}${mode}${KIND_TEXT[a.kind]}${val}${ref}${message && a.message ? `\n${a.message}` : ""}`;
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
