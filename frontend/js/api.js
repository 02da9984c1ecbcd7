// The one module (with its parts api_alarms.js and api_ws.js) that knows the server's URLs and
// message shapes: the REST bodies of the OpenAPI document and the websocket frames of
// server/messages.py (pinned by tests/contract/messages.schema.json). It reads exactly those
// shapes, and nothing else: a frame of another type or version is refused (counted in
// `stats.refused`), not guessed at.

import { alarmQuery, decodeAlarm } from "./api_alarms.js";
import { decodeComparison } from "./api_compare.js";
import { QUANTITIES } from "./state.js";

export { decodeAlarm };
// The session's websocket lives in api_ws.js; its importers keep reading it from here.
export { connectSession, stats } from "./api_ws.js";

const API = "/api";
/** The message-format version this dashboard reads (messages.VERSION). */
export const VERSION = 1;

/** An HTTP error carrying the server's `detail` verbatim. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
  }
}

// The server's errors are {"detail": str}; FastAPI's request validation answers a list of
// {loc, msg} (HTTPValidationError).
function detailText(body, status) {
  const d = body && typeof body === "object" ? body.detail : undefined;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) return d.map((e) => `${e.loc.join(".")}: ${e.msg}`).join("; ");
  return `HTTP ${status}`;
}

let token = null;
try {
  token = window.localStorage.getItem("modescope.token");
} catch {
  token = null; // no storage (private mode, or no window at all)
}

/** The bearer token this browser keeps (localStorage "modescope.token"), or null. */
export const authToken = () => token;

async function request(method, path, body, { form = false, total = false } = {}) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  const init = { method, headers };
  if (body !== undefined) {
    if (form) {
      init.body = body;
    } else {
      headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
  }
  const res = await fetch(`${API}${path}`, init);
  if (res.status === 204) return null;
  const text = await res.text();
  let parsed = null;
  try {
    parsed = text ? JSON.parse(text) : null;
  } catch {
    parsed = text; // a proxy's HTML error page: shown as it is
  }
  if (!res.ok) throw new ApiError(res.status, typeof parsed === "string" && parsed ? parsed : detailText(parsed, res.status));
  // A paged list says how many match in X-Total-Count.
  return total ? { body: parsed, total: Number(res.headers.get("X-Total-Count")) } : parsed;
}

/** A number the wire writes as null when it is NaN or infinite. */
const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);

// ------------------------------------------------------------------ REST bodies

/** ModelSummary (POST/GET /api/models) as the dashboard uses it. */
export function decodeModel(m) {
  return {
    id: m.id,
    name: m.name || m.id,
    suspension: m.suspension,
    order: m.order,
    inputs: m.inputs,
    outputs: m.outputs,
    modes: m.modes.map((md) => ({ index: md.index, frequency_hz: num(md.frequency_hz), damping_ratio: num(md.damping_ratio), is_real: Boolean(md.is_real) })),
    // null for a model that is not stable (observer.document.summarize_model)
    hsv: m.hankel_singular_values || [],
    // identified models only: the subspace singular values and why the order was chosen
    singular_values: m.singular_values || null,
    order_reason: m.order_reason || null,
    observable: m.observable,
    stable: m.stable,
  };
}

/** RecordingSummary. */
export function decodeRecording(r) {
  const metadata = r.metadata || {};
  return {
    id: r.id,
    name: r.name || r.id,
    suspension: r.suspension,
    duration_s: num(r.duration_s),
    description: metadata.description || "",
    excitation: metadata.excitation || "",
    demo: r.demo,
  };
}

/** SessionState (REST) or a `status` frame: the fields they share. */
export function decodeSession(s, id = s.id) {
  return {
    id,
    state: s.state,
    kind: s.kind,
    position_s: num(s.position_s),
    duration_s: num(s.duration_s),
    speed: num(s.speed),
    recording: s.recording,
    suspension: s.suspension,
    models: s.models,
    loop: s.loop,
    detail: s.detail,
    startup: s.startup ? { phase: s.startup.phase, fraction: num(s.startup.fraction), detail: s.startup.detail } : null,
  };
}

/** A ComplexMatrix {re, im}, (n_outputs, n_inputs, n_freq), as magnitude and phase. */
function magPhase(r) {
  if (!r) return null;
  const map3 = (f) => r.re.map((row, i) => row.map((col, j) => col.map((re, k) => f(re, r.im[i][j][k]))));
  return {
    magnitude: map3((re, im) => Math.hypot(re, im)),
    phase_deg: map3((re, im) => (Math.atan2(im, re) * 180) / Math.PI),
  };
}

/**
 * ModelResponse (GET /api/models/{id}/response): the model's own Bode matrix and Fig. 6, in
 * the shape of a decoded `bode` frame (no measured part), with each mode's modal states.
 */
export function decodeModelResponse(body) {
  const freq = body.freq_hz;
  return {
    model: body.model,
    freq_hz: freq,
    inputs: body.inputs,
    outputs: body.outputs,
    model_response: magPhase(body.response),
    model_freq_hz: freq,
    measured: null,
    coherence: null,
    measured_freq_hz: null,
    modal: magPhase(body.modal_response),
    modal_freq_hz: freq,
    modes: body.modes.map((md) => ({ index: md.index, frequency_hz: num(md.frequency_hz), damping_ratio: num(md.damping_ratio), is_real: md.is_real, states: md.states })),
    source: "model",
  };
}

/**
 * Trend series {name: [TrendPoint]}, a name `{model}/{index}/{quantity}` (server/services/
 * sessions.py; `{model}/nis` is not a mode's and is skipped). Returns Map "model:index" ->
 * {model, index, t_s, amplitude, frequency_hz, damping_ratio, band: {q: {min, max}}}.
 */
function decodeSeries(series) {
  const out = new Map();
  for (const [name, points] of Object.entries(series)) {
    const parts = name.split("/");
    const q = parts.pop();
    const idx = parts.pop();
    if (!QUANTITIES.includes(q) || !/^\d+$/.test(idx)) continue;
    const index = Number(idx);
    const model = parts.join("/");
    const key = `${model}:${index}`;
    if (!out.has(key)) out.set(key, { model, index, byT: new Map() });
    const byT = out.get(key).byT;
    for (const p of points) {
      if (!byT.has(p.t_s)) byT.set(p.t_s, {});
      byT.get(p.t_s)[q] = { mean: num(p.mean), min: num(p.min), max: num(p.max) };
    }
  }
  const res = new Map();
  for (const [key, e] of out) {
    const ts = [...e.byT.keys()].sort((a, b) => a - b);
    const col = (q, f) => ts.map((x) => e.byT.get(x)[q]?.[f] ?? null);
    const s = { model: e.model, index: e.index, t_s: ts, band: {} };
    for (const q of QUANTITIES) {
      s[q] = col(q, "mean");
      s.band[q] = { min: col(q, "min"), max: col(q, "max") };
    }
    res.set(key, s);
  }
  return res;
}

/** Trends (GET /api/sessions/{id}/trends). */
export function decodeTrends(body) {
  return { resolution: body.resolution, series: decodeSeries(body.series) };
}

// ------------------------------------------------------------------ websocket frames

/**
 * Whether a mode is tracked, from ModeSample.tracking_state: {tracked: true | false | null,
 * untracked_reason, warming_up, warmup_left_s}; tracked is null while the mode warms up (its
 * tracking window still fills, `warmup_left_s` session seconds to go).
 */
function trackingOf(md) {
  const warming = md.tracking_state === "warming_up";
  const tracked = warming ? null : md.tracking_state === "tracked";
  return {
    tracked,
    untracked_reason: tracked === false ? md.untracked_reason || "not tracked" : null,
    warming_up: warming,
    warmup_left_s: warming ? num(md.warmup_left_s) : null,
  };
}

function decodeModeSample(model, md) {
  return {
    model,
    index: md.index,
    amplitude: num(md.amplitude),
    frequency_hz: num(md.frequency_hz),
    damping_ratio: num(md.damping_ratio),
    reference_frequency_hz: num(md.reference_frequency_hz),
    reference_damping_ratio: num(md.reference_damping_ratio),
    ...trackingOf(md),
    drift_sigma: num(md.drift_sigma),
    frequency_sigma_hz: num(md.frequency_sigma_hz),
    damping_sigma: num(md.damping_sigma),
    // Alarm set limits, {MINOR: [lo, hi], MAJOR: [lo, hi]} per quantity, once calibrated.
    limits: { frequency_hz: md.frequency_limits_hz, damping_ratio: md.damping_limits },
  };
}

/** One decoder per message type of server/messages.py: wire frame -> the reducer's frame. */
const DECODERS = {
  status: (m) => ({ session: decodeSession(m, m.session || null), worker_restarts: m.worker_restarts }),
  modes: (m) => ({ model: m.model, rows: m.modes.map((md) => decodeModeSample(m.model, md)) }),
  bode: (m) => {
    const measured = magPhase(m.measured_response);
    const modal = magPhase(m.modal_response);
    // Every array of one frame is on its freq_hz; each keeps its own grid here because the
    // reducer keeps the static parts (model, modal) of earlier frames.
    return {
      model: m.model,
      freq_hz: m.freq_hz,
      inputs: m.inputs,
      outputs: m.outputs,
      model_response: magPhase(m.model_response),
      model_freq_hz: m.freq_hz,
      measured,
      coherence: m.coherence,
      measured_freq_hz: measured || m.coherence ? m.freq_hz : null,
      modal,
      modal_freq_hz: modal ? m.freq_hz : null,
    };
  },
  hsv: (m) => ({ model: m.model, values: m.values }),
  alarm: (m) => ({ alarm: decodeAlarm(m.alarm) }),
  trend: (m) => ({ resolution: m.resolution, series: decodeSeries(m.series) }),
  health: (m) => ({ model: m.model, ok: m.ok, nis: num(m.nis), nis_expected: num(m.nis_expected), whiteness: num(m.whiteness) }),
  dropped: (m) => ({ count: m.count, first_seq: m.first_seq, last_seq: m.last_seq }),
  agreement: (m) => ({
    model: m.model,
    lvdt_model: m.lvdt_model,
    acc_model: m.acc_model,
    k_sigma: m.k_sigma,
    modes: m.modes.map((e) => ({ ...e, frequency_sigmas: num(e.frequency_sigmas), damping_sigmas: num(e.damping_sigmas), amplitude_sigmas: num(e.amplitude_sigmas), amplitude_ratio: num(e.amplitude_ratio) })),
  }),
};

/** The message types this module reads: exactly those of the pinned schema. */
export const FRAME_TYPES = Object.freeze(Object.keys(DECODERS));

/** Turn one websocket frame into {type, t, seq, ...payload}; throws on a frame of another shape. */
export function decodeFrame(msg) {
  if (!msg || msg.v !== VERSION) throw new TypeError(`not a version-${VERSION} frame: v=${msg && msg.v}`);
  const decode = Object.hasOwn(DECODERS, msg.type) ? DECODERS[msg.type] : null;
  if (!decode) throw new TypeError(`unknown frame type ${JSON.stringify(msg.type)}`);
  return { type: msg.type, t: num(msg.t), seq: msg.seq, ...decode(msg) };
}

// ------------------------------------------------------------------ REST

const enc = encodeURIComponent;

export const api = {
  health: () => request("GET", "/health"),
  listModels: async () => (await request("GET", "/models")).map(decodeModel),
  /** The model's own responses (no session needed). */
  modelResponse: async (id, { n = null } = {}) => decodeModelResponse(await request("GET", `/models/${enc(id)}/response${n === null ? "" : `?n=${n}`}`)),
  deleteModel: (id) => request("DELETE", `/models/${enc(id)}`),
  /** Where a model downloads (GET /api/models/{id}: document and summary, which uploads again). */
  modelUrl: (id) => `${API}/models/${enc(id)}`,
  uploadModelFile: async (file) => {
    const fd = new FormData();
    fd.append("file", file, file.name);
    return decodeModel(await request("POST", "/models", fd, { form: true }));
  },
  listRecordings: async () => (await request("GET", "/recordings")).map(decodeRecording),
  /** POST /api/recordings: an .mcap, or a frame file converted into one (`suspension` needed). */
  uploadRecordingFile: async (file, { suspension = null } = {}) => {
    const fd = new FormData();
    fd.append("file", file, file.name);
    if (suspension) fd.append("suspension", suspension);
    return decodeRecording(await request("POST", "/recordings", fd, { form: true }));
  },
  /** `inputs`: the coils in the model's input order, or null for the recording's (all of them). */
  startIdentification: (recordings, order, name, inputs = null) => request("POST", "/identifications", { recordings, inputs, order, name }),
  /** IdentificationStatus: {id, state, progress, model, error}. */
  getIdentification: (id) => request("GET", `/identifications/${enc(id)}`),
  listSessions: async () => (await request("GET", "/sessions")).map((s) => decodeSession(s)),
  startSession: async ({ recording, models, speed }) => decodeSession(await request("POST", "/sessions", { recording, models, speed })),
  getSession: async (id) => decodeSession(await request("GET", `/sessions/${enc(id)}`)),
  control: async (id, action, extra = {}) => decodeSession(await request("POST", `/sessions/${enc(id)}/control`, { action, ...extra })),
  stopSession: (id) => request("DELETE", `/sessions/${enc(id)}`),
  /** One page of the session's alarms that pass `filters` (api_alarms.alarmQuery): {alarms, total}. */
  alarms: async (id, filters = {}) => {
    const { body, total } = await request("GET", `/sessions/${enc(id)}/alarms?${alarmQuery(filters)}`, undefined, { total: true });
    return { alarms: body.map(decodeAlarm), total };
  },
  ack: (id, alarm, { author, reason }) => request("POST", `/sessions/${enc(id)}/alarms/${enc(alarm)}/ack`, { author, reason }),
  shelve: (id, alarm, { author, reason, duration_s }) => request("POST", `/sessions/${enc(id)}/alarms/${enc(alarm)}/shelve`, { author, reason, duration_s }),
  /** AlarmStats (GET /api/sessions/{id}/alarm-stats): rates, chattering, stale, bad actors. */
  alarmStats: (id) => request("GET", `/sessions/${enc(id)}/alarm-stats`),
  /** Server trend bins; `series` (names) and `max_points` (the newest bins) narrow the answer. */
  trends: async (id, resolution, { series = null, max_points = null } = {}) => {
    const q = new URLSearchParams({ resolution });
    for (const name of series || []) q.append("series", name);
    if (max_points !== null) q.set("max_points", String(max_points));
    return decodeTrends(await request("GET", `/sessions/${enc(id)}/trends?${q}`));
  },
  /** ControllerDesign (POST /api/models/{id}/controller): used as the server answers it. */
  designController: (id, body) => request("POST", `/models/${enc(id)}/controller`, body),
  /** CompareResult (GET /api/compare?a=&b=): two models matched mode by mode, with their figures. */
  compareModels: async (a, b, { max_cost = null } = {}) => {
    const q = new URLSearchParams({ a, b });
    if (max_cost !== null) q.set("max_cost", String(max_cost));
    return decodeComparison(await request("GET", `/compare?${q}`));
  },
  /** The names of one mode's trend series, as the server's trend store calls them. */
  modeSeries: (model, index) => QUANTITIES.map((q) => `${model}/${index}/${q}`),
};
