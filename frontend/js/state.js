// What the dashboard knows, every field declared here. The frame reducer (frames.js) writes
// the session stream's fields; the panels read them and write only the operator's choices.
// Nothing here touches the page: a test builds a state with createState() and reduces frames
// into it.

/** The quantities of a mode's trend, as the server's trend series name them. */
export const QUANTITIES = ["amplitude", "frequency_hz", "damping_ratio"];

/** A mode's samples (the live buffer, the points not yet drawn, a server trend): columns. */
export const emptySeries = () => ({ t_s: [], amplitude: [], frequency_hz: [], damping_ratio: [] });

/**
 * The data of one session's stream: what a new session (or Stop) starts again from. One
 * factory, so that a reset forgets nothing.
 */
export function freshStream() {
  return {
    /** "model:index" -> the latest decoded mode sample of that mode, with its `t` (s). */
    modeRows: new Map(),
    /** "model:index" -> the live buffer {t_s, amplitude, frequency_hz, damping_ratio}, an hour at most. */
    buffers: new Map(),
    /** "model:index" -> samples of the selected mode not yet drawn (the trend extends in place). */
    pending: new Map(),
    /** "model:index" whose live buffer was filled from the server's 1 s bins (at most once). */
    seeded: new Set(),
    /** The server's trend bins for the "history" views: {resolution, series: Map}, or null. */
    history: null,
    /** alarm id -> the latest decoded alarm. */
    alarms: new Map(),
    /** alarm ids already seen firing (the audible cue plays once per alarm). */
    firingSeen: new Set(),
    /** model -> the latest decoded `bode` frame, static parts (model, modal) kept from earlier ones. */
    bode: new Map(),
    /** model -> {model, values}: its Hankel singular values from the stream. */
    hsv: new Map(),
    /** model -> the latest decoded `health` frame (NIS and whiteness). */
    health: new Map(),
    /** "<lvdt model>+<acc model>" -> the latest decoded `agreement` frame (LVDT vs accelerometer observers). */
    agreement: new Map(),
    /** Frames the server said it dropped for this tab (`dropped` frames' counts). */
    dropped: 0,
    /** Sequence numbers this tab never received (gaps in `seq`). */
    gaps: 0,
    /** The largest of dropped and gaps when last shown, and when it last grew (performance.now()). */
    droppedSeen: 0,
    droppedAt: null,
    /** The mode whose trend is shown, "model:index", or null. */
    selected: null,
    /** Whether `selected` was picked by the dashboard (the first mode), not by the operator. */
    autoSelected: false,
  };
}

export function createState() {
  return {
    // ---------------------------------------------------------------- the server's catalogue
    /** Decoded recordings (GET /api/recordings). */
    recordings: [],
    /** Running sessions that can be joined (GET /api/sessions, neither finished nor failed). */
    live: [],
    /** model id -> decoded model summary. */
    models: new Map(),
    /** Model ids ticked to observe the next session. */
    use: new Set(),
    /** model id -> its own responses (GET /api/models/{id}/response); they never change. */
    modelResp: new Map(),
    /** Model ids whose responses are being fetched. */
    respLoading: new Set(),
    /** Whether the demo was still being prepared at the last health poll. */
    demoWasBusy: false,

    // ---------------------------------------------------------------- the session
    /** The session on show: decoded session state plus `joined` (another's session), or null. */
    session: null,
    /** The websocket handle of connectSession, or null. */
    conn: null,
    /** "idle" | "connecting" | "open" | "closed". */
    connState: "idle",

    // ---------------------------------------------------------------- the operator's choices
    /** The model the HSV and Fig. 6 panels (and the models list highlight) show, or null. */
    focusModel: null,
    /** What the Bode matrix draws: "magnitude" | "phase_deg" | "coherence". */
    bodeQuantity: "magnitude",
    /** A mode picked in Fig. 6's legend that has no table row: {model, index}, or null. */
    modalPick: null,
    /** Whether the seek slider is being dragged (the clock then follows the slider). */
    seeking: false,

    // ---------------------------------------------------------------- the stream
    ...freshStream(),
  };
}

/** Forget the session's stream (a new session, or Stop). */
export function resetStream(state) {
  Object.assign(state, freshStream());
}

export const keyOf = (model, index) => `${model}:${index}`;

/** A model's name as the operator knows it (its id until the list has loaded). */
export const modelName = (state, id) => state.models.get(id)?.name || id;

export const SEV_RANK = { NO_ALARM: 0, MINOR: 1, MAJOR: 2, INVALID: 3 };

/** Whether an alarm is active: not resolved, or fired and nobody acknowledged it. */
export function isActive(a) {
  return a.state !== "resolved" || (a.fired_s !== null && !a.acknowledged);
}

/** The worst active alarm of a model's mode (ownOnly: not the model-wide ones). */
export function worstAlarm(state, model, index, { ownOnly = false } = {}) {
  let worst = null;
  for (const a of state.alarms.values()) {
    if (a.model !== model || !isActive(a)) continue;
    const modelWide = a.mode === null;
    if ((modelWide && ownOnly) || (!modelWide && a.mode !== index)) continue;
    if (!worst || SEV_RANK[a.severity] > SEV_RANK[worst.severity] || (a.state === "firing" && worst.state !== "firing")) worst = a;
  }
  return worst;
}

/** The dashboard's state (tests build their own with createState()). */
export const state = createState();
