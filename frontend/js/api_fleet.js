// The fleet's shapes (server/schemas_fleet.py; GET /api/fleet), split from api.js like
// api_alarms.js: this module knows no other URL.

import { ApiError } from "./api.js";

/** A number the wire writes as null when it is NaN or infinite. */
const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);

const MODE_STATES = ["alarmed", "drifting", "tracked", "warming_up", "untracked"];
const STATUSES = ["alarm", "drifting", "ok", "stale", "no_data"];

/** FleetMember: one suspension's tile. */
export function decodeMember(m) {
  const alarms = m.alarms || {};
  return {
    suspension: String(m.suspension),
    status: STATUSES.includes(m.status) ? m.status : "no_data",
    statusText: String(m.status_text || ""),
    primarySession: m.primary_session || null,
    sessions: (m.sessions || []).map((s) => ({ id: s.id, kind: s.kind, state: s.state, recording: s.recording || null, dataAgeS: num(s.data_age_s) })),
    models: (m.models || []).map((x) => ({ id: x.id, name: x.name || x.id, order: x.order ?? null, sensors: x.sensors || "" })),
    recordings: m.recordings || 0,
    modes: (m.modes || []).map((x) => ({ model: x.model, index: x.index, frequencyHz: num(x.frequency_hz), state: MODE_STATES.includes(x.state) ? x.state : "untracked", severity: x.severity })),
    modeCounts: { ...(m.mode_counts || {}) },
    alarms: { MAJOR: alarms.MAJOR || 0, MINOR: alarms.MINOR || 0, INVALID: alarms.INVALID || 0, unacknowledged: alarms.unacknowledged || 0 },
    observerHealth: m.observer_health || "unknown",
    observers: (m.observers || []).map((o) => ({ model: o.model, ok: Boolean(o.ok), nis: num(o.nis), nisExpected: num(o.nis_expected) })),
    dataAgeS: num(m.data_age_s),
    stale: Boolean(m.stale),
  };
}

/** GET /api/fleet: {staleAfterS, members}. */
export async function getFleet({ staleAfterS = null } = {}) {
  const q = staleAfterS === null ? "" : `?stale_after_s=${encodeURIComponent(staleAfterS)}`;
  const res = await fetch(`/api/fleet${q}`);
  const body = await res.json().catch(() => null);
  if (!res.ok) throw new ApiError(res.status, (body && typeof body.detail === "string" && body.detail) || `HTTP ${res.status}`);
  return { staleAfterS: num(body.stale_after_s), members: (body.members || []).map(decodeMember) };
}

/** Where a suspension's dashboard is (the tile's link): index.html with the suspension. */
export function dashboardUrl(member) {
  const q = new URLSearchParams({ suspension: member.suspension });
  if (member.primarySession) q.set("session", member.primarySession);
  return `/?${q}`;
}
