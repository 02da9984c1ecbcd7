// The alarm shapes of the server (messages.AlarmInfo; GET /api/sessions/{id}/alarms and its
// query parameters), split from api.js, which imports them: this module knows no other URL.

/** A number the wire writes as null when it is NaN or infinite. */
const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);

/** The ISA-18.2 states the server computes (messages.ISA_STATES), in the active list's order. */
export const ISA_STATES = ["firing_unacknowledged", "firing_acknowledged", "cleared_unacknowledged", "pending", "shelved", "suppressed", "normal"];

/** AlarmInfo (CONTRACT section 3; the `alarm` frame carries the same). */
export function decodeAlarm(a) {
  return {
    id: a.id,
    model: a.model,
    mode: a.mode,
    kind: a.kind,
    state: a.state,
    // The operator's state, computed by the server at the time it sent the alarm.
    isa_state: ISA_STATES.includes(a.isa_state) ? a.isa_state : "normal",
    severity: a.severity,
    since_s: num(a.since_s),
    fired_s: num(a.fired_s),
    // Session time (of its pass) it was first raised: a loop or a state change keeps it.
    raised_s: num(a.raised_s) ?? num(a.since_s),
    value: num(a.value),
    reference: num(a.reference),
    acknowledged: a.acknowledged,
    acknowledged_by: a.acknowledged_by || "",
    ack_reason: a.ack_reason || "",
    acknowledged_utc: a.acknowledged_utc || "",
    // A shelve ends on the wall clock; a replay also says the session time it ends at (or null
    // when that is past the recording's end).
    shelved_until_utc: a.shelved_until_utc || "",
    shelved_until_replay_s: num(a.shelved_until_replay_s),
    shelved_by: a.shelved_by || "",
    shelve_reason: a.shelve_reason || "",
    suppressed_by: a.suppressed_by || "",
    message: a.message,
    // How many times it went pending (blips that resolved without firing are counted here, not
    // given rows), and whether it chatters (fired and cleared 3 times in 10 min: latched firing
    // until acknowledged).
    episodes: Number.isInteger(a.episodes) && a.episodes > 0 ? a.episodes : 1,
    chattering: a.chattering === true,
    // Which pass over the data raised it (a looping replay starts session time again each pass).
    pass_number: a.pass_number,
    since_utc: a.since_utc,
  };
}

/**
 * The query string of the alarm list: {model, mode, kind, severity, state: [values] or one
 * value, order, offset, limit}; empty filters are left out (any value).
 */
export function alarmQuery(filters = {}) {
  const q = new URLSearchParams();
  for (const name of ["model", "mode", "kind", "severity", "state"]) {
    const v = filters[name];
    for (const x of Array.isArray(v) ? v : v === undefined || v === null || v === "" ? [] : [v]) q.append(name, String(x));
  }
  for (const name of ["order", "offset", "limit"]) if (filters[name] !== undefined) q.set(name, String(filters[name]));
  return q.toString();
}
