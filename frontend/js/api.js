// The one module that knows the server's URLs and message shapes (CONTRACT sections 3-4).
// Everything else in the dashboard sees the normalised objects returned from here.

const API = "/api";
const OPERATOR = "dashboard";

/** An HTTP error carrying the server's `detail` verbatim. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
  }
}

function detailText(body, status) {
  if (body && typeof body === "object" && "detail" in body) {
    const d = body.detail;
    if (typeof d === "string") return d;
    // FastAPI's validation errors: a list of {loc, msg}
    if (Array.isArray(d)) {
      return d.map((e) => (e && e.msg ? `${(e.loc || []).join(".")}: ${e.msg}` : JSON.stringify(e))).join("; ");
    }
    return JSON.stringify(d);
  }
  return `HTTP ${status}`;
}

let token = null;
try {
  token = window.localStorage.getItem("modescope.token");
} catch {
  token = null;
}

async function request(method, path, body, { form = false } = {}) {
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
    parsed = text;
  }
  if (!res.ok) {
    throw new ApiError(res.status, typeof parsed === "string" && parsed ? parsed : detailText(parsed, res.status));
  }
  return parsed;
}

/**
 * Whether the server tracks a mode, and why not:
 * {tracked: true | false | null, untracked_reason, warming_up, warmup_left_s}.
 * tracked is null when the server does not say (an older server sends rows of tracked modes
 * only) and while the mode warms up (`tracking_state: "warming_up"`: its tracking window is
 * still filling, `warmup_left_s` session seconds to go; the server's `tracked` is false then).
 */
function trackedOf(md) {
  if (md.tracking_state === "warming_up") {
    return { tracked: null, untracked_reason: null, warming_up: true, warmup_left_s: num(md.warmup_left_s) };
  }
  const t = md.tracking_state === "tracked" ? true : md.tracking_state === "untracked" ? false : md.tracked;
  const tracked = t === undefined || t === null ? null : Boolean(t);
  const why = md.tracked_reason ?? md.untracked_reason ?? md.not_tracked_reason ?? md.reason ?? md.tracking?.reason ?? null;
  return { tracked, untracked_reason: tracked === false ? (why ? String(why) : "not tracked") : null, warming_up: false, warmup_left_s: null };
}

const asList = (x, key) => (Array.isArray(x) ? x : x && Array.isArray(x[key]) ? x[key] : x && Array.isArray(x.items) ? x.items : []);
const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : x === null || x === undefined ? null : Number.isFinite(Number(x)) ? Number(x) : null);

// ------------------------------------------------------------------ normalisers

/** A model summary as the dashboard uses it. */
export function normModel(m) {
  const modes = asList(m.modes, "modes").map((md, i) => ({
    index: md.index ?? i,
    frequency_hz: num(md.frequency_hz),
    damping_ratio: num(md.damping_ratio),
    is_real: Boolean(md.is_real),
    states: Array.isArray(md.states) ? md.states : null,
    ...trackedOf(md),
  }));
  return {
    ...m,
    id: String(m.id),
    name: m.name || String(m.id),
    suspension: m.suspension || "",
    order: m.order ?? m.n_states ?? null,
    inputs: m.inputs || m.input_names || [],
    outputs: m.outputs || m.output_names || [],
    modes,
    hsv: m.hankel_singular_values || [],
    singular_values: m.singular_values || m.identification?.singular_values || null,
    observable: m.observable,
    stable: m.stable,
  };
}

/** A recording entry. */
export function normRecording(r) {
  return {
    ...r,
    id: String(r.id),
    name: r.name || r.filename || r.description || String(r.id),
    suspension: r.suspension || (Array.isArray(r.suspensions) ? r.suspensions[0] : "") || "",
    duration_s: num(r.duration_s),
    scenario: r.scenario || r.excitation || r.metadata?.excitation || "",
    demo: Boolean(r.demo || r.bundled),
  };
}

/** An alarm (CONTRACT section 3). */
export function normAlarm(a) {
  const x = a && a.alarm && typeof a.alarm === "object" ? a.alarm : a;
  return {
    ...x,
    id: String(x.id),
    model: x.model == null ? "" : String(x.model),
    mode: x.mode,
    kind: x.kind,
    state: x.state,
    severity: x.severity || "NO_ALARM",
    since_s: num(x.since_s),
    fired_s: num(x.fired_s),
    value: num(x.value),
    reference: num(x.reference),
    acknowledged: Boolean(x.acknowledged),
    shelved_until_s: num(x.shelved_until_s),
    reason: x.reason || x.shelve_reason || x.ack_reason || "",
    message: x.message || "",
    // Which pass over the data (a looping replay starts session time again each pass).
    pass_number: num(x.pass_number),
    since_utc: typeof x.since_utc === "string" ? x.since_utc : null,
  };
}

/** Session state: {state, position_s, duration_s, speed, frames_dropped, ...}. */
export function normSession(s) {
  return {
    ...s,
    id: s.id == null ? null : String(s.id),
    state: s.state,
    position_s: num(s.position_s ?? s.t),
    duration_s: num(s.duration_s),
    speed: num(s.speed),
    frames_dropped: num(s.frames_dropped ?? s.dropped_frames ?? s.dropped) ?? 0,
    models: (s.models || []).map((m) => (typeof m === "object" ? String(m.id) : String(m))),
  };
}

// Complex responses arrive as magnitude/phase or re/im, shape (n_outputs, n_inputs, n_freq).
function magPhase(r) {
  if (!r) return null;
  if (r.magnitude || r.mag) {
    return { magnitude: r.magnitude || r.mag, phase_deg: r.phase_deg || r.phase || null, coherence: r.coherence || null };
  }
  if (r.re && r.im) {
    const map3 = (f) => r.re.map((row, i) => row.map((col, j) => col.map((re, k) => f(re, r.im[i][j][k]))));
    return {
      magnitude: map3((re, im) => Math.hypot(re, im)),
      phase_deg: map3((re, im) => (Math.atan2(im, re) * 180) / Math.PI),
      coherence: r.coherence || null,
    };
  }
  return null;
}

function normModeRows(msg) {
  // Accept {"models": [{"model", "modes": [...]}]} or {"modes": [{"model", "index"|"mode", ...}]}
  const rows = [];
  const push = (model, md) => {
    rows.push({
      model: String(model ?? md.model ?? ""),
      index: md.index ?? md.mode ?? 0,
      amplitude: num(md.amplitude ?? md.state_amplitude),
      frequency_hz: num(md.frequency_hz ?? md.tracked_frequency_hz),
      damping_ratio: num(md.damping_ratio ?? md.tracked_damping_ratio ?? md.damping),
      reference_frequency_hz: num(md.reference_frequency_hz ?? md.reference?.frequency_hz),
      reference_damping_ratio: num(md.reference_damping_ratio ?? md.reference?.damping_ratio),
      severity: md.severity || null,
      ...trackedOf(md),
      drift_sigma: num(md.drift_sigma),
      frequency_sigma_hz: num(md.frequency_sigma_hz),
      damping_sigma: num(md.damping_sigma),
      // Alarm limits, {MINOR: [lo, hi], MAJOR: [lo, hi]} per quantity, when the server sends them.
      limits: {
        frequency_hz: md.frequency_limits_hz || md.limits?.frequency_hz || null,
        damping_ratio: md.damping_limits || md.damping_ratio_limits || md.limits?.damping_ratio || null,
      },
    });
  };
  if (Array.isArray(msg.models)) {
    for (const m of msg.models) for (const md of m.modes || []) push(m.model ?? m.id, md);
  } else if (Array.isArray(msg.modes)) {
    for (const md of msg.modes) push(md.model ?? msg.model, md);
  } else if (msg.modes && typeof msg.modes === "object") {
    for (const [model, list] of Object.entries(msg.modes)) for (const md of list) push(model, md);
  }
  return rows;
}

/**
 * GET /api/models/{id}/response: the model's own Bode matrix and Fig. 6, in the shape of a
 * `bode` frame's item (no measured part), with each mode's modal states.
 */
export function normModelResponse(body) {
  const freq = body.freq_hz || [];
  return {
    model: String(body.model ?? ""),
    freq_hz: freq,
    inputs: body.inputs || [],
    outputs: body.outputs || [],
    model_response: magPhase(body.response),
    model_freq_hz: freq,
    measured: null,
    coherence: null,
    measured_freq_hz: null,
    modal: magPhase(body.modal_response),
    modal_freq_hz: freq,
    modes: (body.modes || []).map((md) => ({
      index: md.index,
      frequency_hz: num(md.frequency_hz),
      damping_ratio: num(md.damping_ratio),
      is_real: Boolean(md.is_real),
      states: Array.isArray(md.states) ? md.states : null,
    })),
    source: "model",
  };
}

/** Turn one websocket frame into {type, t, ...normalised payload}. */
export function normFrame(msg) {
  const t = num(msg.t);
  switch (msg.type) {
    case "status":
      return { type: "status", t, session: normSession({ position_s: t, ...msg, id: typeof msg.session === "string" && msg.session ? msg.session : null }) };
    case "modes":
    case "summary":
      // A summary frame (per model and mode, as modes) is read like a modes frame.
      return { type: "modes", t, summary: msg.type === "summary", rows: normModeRows(msg) };
    case "bode": {
      const list = Array.isArray(msg.models) ? msg.models : [msg];
      return {
        type: "bode",
        t,
        // Every array of one frame is on that frame's freq_hz; each keeps its own grid here
        // because later frames may carry only some of them (the measured ones).
        items: list.map((b) => {
          const freq = b.freq_hz || b.frequency_hz || [];
          const modelResponse = magPhase(b.model_response || b.model_H || b.H_model || b.modelled || b.predicted);
          const measured = magPhase(b.measured_response || b.measured || b.measured_H || b.H_measured || b.estimate);
          const modal = magPhase(b.modal_response || b.modal || null);
          const coherence = b.coherence || b.measured?.coherence || null;
          return {
            model: String(b.model ?? b.id ?? ""),
            freq_hz: freq,
            inputs: b.inputs || b.input_names || [],
            outputs: b.outputs || b.output_names || [],
            model_response: modelResponse,
            model_freq_hz: modelResponse ? freq : null,
            measured,
            coherence,
            measured_freq_hz: measured || coherence ? b.measured?.freq_hz || b.measured_freq_hz || freq : null,
            modal,
            modal_freq_hz: modal ? freq : null,
          };
        }),
      };
    }
    case "hsv": {
      const list = Array.isArray(msg.models) ? msg.models : [msg];
      return {
        type: "hsv",
        t,
        items: list.map((h) => ({
          model: String(h.model ?? h.id ?? ""),
          values: h.values || h.hankel_singular_values || h.hsv || [],
          order: h.order ?? null,
        })),
      };
    }
    case "dropped":
      return { type: "dropped", t, count: num(msg.count) ?? 0 };
    case "trend":
      return { type: "trend", t, resolution: msg.resolution, series: parseSeries(msg.series || {}) };
    case "health":
      return { type: "health", t, model: String(msg.model ?? ""), ok: msg.ok !== false, nis: num(msg.nis), nis_expected: num(msg.nis_expected), whiteness: num(msg.whiteness) };
    case "alarm":
      return { type: "alarm", t, alarm: normAlarm(msg.alarm && typeof msg.alarm === "object" ? msg.alarm : msg) };
    default:
      return { type: msg.type || "unknown", t, raw: msg };
  }
}

const QUANTITIES = ["amplitude", "frequency_hz", "damping_ratio"];

/**
 * Trend series arrive as {name: [{t_s, min, mean, max, n}]}; a name says model, mode and
 * quantity (e.g. "m1/3/frequency_hz"). Returns Map "model:index" -> {t_s, amplitude, ...}.
 */
function parseSeries(series) {
  const out = new Map();
  for (const [name, points] of Object.entries(series || {})) {
    const parts = name.split(/[/:|]/);
    const q = QUANTITIES.find((x) => parts.includes(x)) || QUANTITIES.find((x) => name.endsWith(x)) || (parts.includes("frequency") ? "frequency_hz" : parts.includes("damping") ? "damping_ratio" : null);
    if (!q) continue;
    const rest = parts.filter((x) => x !== q && x !== "frequency" && x !== "damping" && x !== "mode" && x !== "");
    const idxPos = rest.findLastIndex((x) => /^\d+$/.test(x));
    if (idxPos < 0) continue;
    const index = Number(rest[idxPos]);
    const model = rest.filter((_, i) => i !== idxPos).join("/");
    const key = `${model}:${index}`;
    if (!out.has(key)) out.set(key, { model, index, byT: new Map() });
    const entry = out.get(key);
    for (const p of points || []) {
      const tt = num(p.t_s);
      if (tt === null) continue;
      if (!entry.byT.has(tt)) entry.byT.set(tt, {});
      entry.byT.get(tt)[q] = { mean: num(p.mean), min: num(p.min), max: num(p.max) };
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

/**
 * Merge newer trend series (from a `trend` frame) into older ones, bin by bin: a bin already
 * held (the amplitude's, say) takes the quantities it lacked (the tracked frequency's, closed
 * in a later frame), a new bin is inserted in time order.
 */
export function mergeSeries(into, add) {
  for (const [key, s] of add) {
    const old = into.get(key);
    if (!old) {
      into.set(key, s);
      continue;
    }
    const at = new Map(old.t_s.map((t, i) => [t, i]));
    const fresh = [];
    s.t_s.forEach((t, i) => {
      const k = at.get(t);
      if (k === undefined) {
        fresh.push(i);
        return;
      }
      for (const q of QUANTITIES) {
        if (s[q][i] === null) continue;
        old[q][k] = s[q][i];
        old.band[q].min[k] = s.band[q].min[i];
        old.band[q].max[k] = s.band[q].max[i];
      }
    });
    if (!fresh.length) continue;
    const rows = old.t_s.map((t, i) => ({ t, src: old, i }));
    for (const i of fresh) rows.push({ t: s.t_s[i], src: s, i });
    rows.sort((a, b) => a.t - b.t);
    const merged = { ...old, t_s: rows.map((r) => r.t), band: {} };
    for (const q of QUANTITIES) {
      merged[q] = rows.map((r) => r.src[q][r.i]);
      merged.band[q] = { min: rows.map((r) => r.src.band[q].min[r.i]), max: rows.map((r) => r.src.band[q].max[r.i]) };
    }
    into.set(key, merged);
  }
  return into;
}

/** GET /api/sessions/{id}/trends at one resolution ("1s" or "1m"). */
export function normTrends(body) {
  return { resolution: body?.resolution || null, series: parseSeries(body?.series || {}) };
}

// ------------------------------------------------------------------ REST

let capabilities = null;

export const api = {
  /** "GET /api/sessions"-style keys of the routes the server documents in its OpenAPI schema. */
  capabilities: async () => {
    if (capabilities) return capabilities;
    const out = new Set();
    try {
      const res = await fetch("/openapi.json");
      const doc = res.ok ? await res.json() : {};
      for (const [path, ops] of Object.entries(doc.paths || {})) {
        for (const method of Object.keys(ops)) out.add(`${method.toUpperCase()} ${path}`);
      }
    } catch {
      /* an old server: the core contract only */
    }
    capabilities = out;
    return out;
  },
  has: (key) => Boolean(capabilities && capabilities.has(key)),
  /** Whether a documented route of this method ends with this path segment ("shelve"). */
  hasRoute: (method, last) => Boolean(capabilities && [...capabilities].some((k) => k.startsWith(`${method} `) && k.endsWith(`/${last}`))),
  setToken(t) {
    token = t || null;
    try {
      if (token) window.localStorage.setItem("modescope.token", token);
      else window.localStorage.removeItem("modescope.token");
    } catch {
      /* private mode */
    }
  },
  health: () => request("GET", "/health"),
  listModels: async () => asList(await request("GET", "/models"), "models").map(normModel),
  getModel: async (id) => {
    const body = await request("GET", `/models/${encodeURIComponent(id)}`);
    return normModel({ ...(body.summary || {}), ...body, document: body.document || null });
  },
  /** The model's own responses (no session needed); null from a server without the route. */
  modelResponse: async (id, { f_min_hz = null, f_max_hz = null, n = null } = {}) => {
    if (capabilities && !capabilities.has("GET /api/models/{model_id}/response")) return null;
    const q = new URLSearchParams();
    if (f_min_hz !== null) q.set("f_min_hz", String(f_min_hz));
    if (f_max_hz !== null) q.set("f_max_hz", String(f_max_hz));
    if (n !== null) q.set("n", String(n));
    const qs = q.toString();
    return normModelResponse(await request("GET", `/models/${encodeURIComponent(id)}/response${qs ? `?${qs}` : ""}`));
  },
  deleteModel: (id) => request("DELETE", `/models/${encodeURIComponent(id)}`),
  uploadModelFile: async (file) => {
    const fd = new FormData();
    fd.append("file", file, file.name);
    return normModel(await request("POST", "/models", fd, { form: true }));
  },
  listRecordings: async () => asList(await request("GET", "/recordings"), "recordings").map(normRecording),
  startIdentification: (recordings, order, name) =>
    request("POST", "/identifications", { recordings, order: order ?? null, ...(name ? { name } : {}) }),
  getIdentification: (id) => request("GET", `/identifications/${encodeURIComponent(id)}`),
  startSession: async ({ recording, models, speed }) => normSession(await request("POST", "/sessions", { recording, models, speed })),
  getSession: async (id) => normSession(await request("GET", `/sessions/${encodeURIComponent(id)}`)),
  control: async (id, action, extra = {}) =>
    normSession(await request("POST", `/sessions/${encodeURIComponent(id)}/control`, { action, ...extra })),
  stopSession: (id) => request("DELETE", `/sessions/${encodeURIComponent(id)}`),
  alarms: async (id) => asList(await request("GET", `/sessions/${encodeURIComponent(id)}/alarms`), "alarms").map(normAlarm),
  ack: (id, alarm, reason) =>
    request("POST", `/sessions/${encodeURIComponent(id)}/alarms/${encodeURIComponent(alarm)}/ack`, { author: OPERATOR, reason: reason || "" }),
  shelve: (id, alarm, reason, duration_s) =>
    request("POST", `/sessions/${encodeURIComponent(id)}/alarms/${encodeURIComponent(alarm)}/shelve`, { author: OPERATOR, reason, duration_s }),
  /** Server trend bins; `series` (names) and `max_points` (the newest bins) narrow the answer. */
  trends: async (id, resolution = "1s", { series = null, max_points = null } = {}) => {
    const q = new URLSearchParams({ resolution });
    for (const name of series || []) q.append("series", name);
    if (max_points !== null) q.set("max_points", String(max_points));
    return normTrends(await request("GET", `/sessions/${encodeURIComponent(id)}/trends?${q}`));
  },
  /** The names of one mode's trend series, as the server's trend store calls them. */
  modeSeries: (model, index) => ["amplitude", "frequency_hz", "damping_ratio"].map((q) => `${model}/${index}/${q}`),
  listSessions: async () => asList(await request("GET", "/sessions"), "sessions").map(normSession),
};

// ------------------------------------------------------------------ websocket

/**
 * Open the session's websocket; reconnects with back-off until `close()`.
 * onFrame receives normalised frames; onState receives "connecting" | "open" | "closed".
 */
/** Websocket frames received, bytes, and ms spent parsing and handling them. */
export const stats = { frames: 0, bytes: 0, ms: 0 };

export function connectSession(id, { onFrame, onState }) {
  let ws = null;
  let closed = false;
  let delay = 500;
  let timer = null;
  let lastSeq = null;
  let gaps = 0;
  const open = () => {
    if (closed) return;
    onState("connecting");
    const proto = window.location.protocol === "https:" ? "wss:" : "ws:";
    const q = token ? `?token=${encodeURIComponent(token)}` : "";
    ws = new WebSocket(`${proto}//${window.location.host}/ws/sessions/${encodeURIComponent(id)}${q}`);
    ws.onopen = () => {
      delay = 500;
      onState("open");
    };
    ws.onmessage = (ev) => {
      if (closed) return; // a frame of the previous session, still in flight
      let msg;
      const t0 = performance.now();
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return;
      }
      stats.frames += 1;
      stats.bytes += ev.data.length;
      if (typeof msg.seq === "number") {
        if (lastSeq !== null && msg.seq > lastSeq + 1) gaps += msg.seq - lastSeq - 1;
        // after a `dropped` frame the newest rows come again at its seq: never go back
        lastSeq = lastSeq === null ? msg.seq : Math.max(lastSeq, msg.seq);
      }
      const frame = normFrame(msg);
      frame.gaps = gaps;
      onFrame(frame);
      stats.ms += performance.now() - t0;
    };
    ws.onclose = (ev) => {
      ws = null;
      if (closed) return;
      // 4404-style or 1008 codes: the session is gone, stop retrying.
      if (ev.code === 4404 || ev.code === 1008 || ev.code === 4000) {
        onState("closed");
        return;
      }
      onState("connecting");
      timer = window.setTimeout(open, delay);
      delay = Math.min(delay * 2, 8000);
    };
    ws.onerror = () => {
      /* onclose follows */
    };
  };
  open();
  return {
    close() {
      closed = true;
      if (timer) window.clearTimeout(timer);
      if (ws) ws.close();
      onState("closed");
    },
  };
}
