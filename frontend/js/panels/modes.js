// The Modes panel: one row per mode of the session's models (reference and tracked frequency
// and damping, amplitude sparkline, LVDT/accelerometer agreement, severity), updated in place;
// a click selects its trend.

import { mark, urgent } from "../scheduler.js";
import { SEV_RANK, keyOf, modelName, state } from "../state.js";
import { $, el, fmt, onEnter, reconcile, sevBadge, warmupLeft } from "../ui.js";
import { ISA, KIND_TEXT, isaChip } from "./alarm_view.js";
import { focusOn } from "./models.js";
import { seedFromHistory } from "./trend.js";

const SPARK_POINTS = 120;

/** "model:index" -> {tr, cells, sev}: the rows on the page, kept across redraws. */
const rowEls = new Map();

function sparkPath(values) {
  const v = values.slice(-SPARK_POINTS).filter((x) => x !== null && Number.isFinite(x));
  if (v.length < 2) return "";
  let lo = Math.min(...v);
  let hi = Math.max(...v);
  if (hi - lo < 1e-300) {
    hi += 1;
    lo -= 1;
  }
  return v.map((x, i) => `${((i / (v.length - 1)) * 100).toFixed(1)},${(18 - ((x - lo) / (hi - lo)) * 16).toFixed(1)}`).join(" ");
}

function makeRow(key, r) {
  const cells = {};
  const select = () => selectMode(key);
  const tr = el("tr", { "data-key": key, "data-model": r.model, "data-mode": r.index, tabindex: "0", onclick: select, onkeydown: onEnter(select) });
  for (const [name, cls] of [["model", "l name col-model"], ["index", ""], ["fref", ""], ["f", ""], ["df", ""], ["zref", ""], ["z", ""], ["amp", ""], ["agree", "l col-agree"], ["sev", "l"]]) {
    cells[name] = el("td", { class: cls });
    tr.append(cells[name]);
  }
  const svg = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  svg.setAttribute("class", "spark");
  svg.setAttribute("viewBox", "0 0 100 20");
  svg.setAttribute("preserveAspectRatio", "none");
  const pl = document.createElementNS("http://www.w3.org/2000/svg", "polyline");
  svg.append(pl);
  cells.amp.append(svg);
  cells.poly = pl;
  cells.model.textContent = modelName(state, r.model);
  cells.model.title = modelName(state, r.model);
  cells.index.textContent = String(r.index);
  return { tr, cells, sev: null };
}

/** The ISA states a mode row shows, most telling first: a shelved or suppressed alarm is not
 * annunciated (no colour, no severity), but the row says it is there. */
const ROW_RANK = { firing_unacknowledged: 0, firing_acknowledged: 0, cleared_unacknowledged: 1, pending: 1, shelved: 2, suppressed: 2 };
const QUIET = new Set(["shelved", "suppressed"]);

/**
 * The worst alarm of this mode itself, firing before cleared: the model-wide alarms (observer
 * health, no data) show once, at the model (renderModelAlarms), never on every mode row.
 */
function worstOwn(model, index) {
  let worst = null;
  for (const a of state.alarms.values()) {
    if (a.model !== model || a.mode !== index || !(a.isa_state in ROW_RANK)) continue;
    const d = worst ? ROW_RANK[a.isa_state] - ROW_RANK[worst.isa_state] : -1;
    if (d < 0 || (d === 0 && SEV_RANK[a.severity] > SEV_RANK[worst.severity])) worst = a;
  }
  return worst;
}

/** The severity cell: the worst alarm's badge, or why there is none (untracked, warming up). */
function updateSeverity(row, r) {
  const c = row.cells;
  const a = worstOwn(r.model, r.index);
  const leftText = warmupLeft(r.warmup_left_s, state.session?.speed ?? null);
  const left = leftText ? ` (${leftText})` : "";
  const sevKey = a ? `${a.severity}|${a.isa_state}` : r.tracked === false ? "UNTRACKED" : r.warming_up ? `WARMING${left}` : "NO_ALARM";
  if (row.sev !== sevKey) {
    row.sev = sevKey;
    const quiet = a && QUIET.has(a.isa_state);
    const sev = a && !quiet ? a.severity : "NO_ALARM";
    c.sev.replaceChildren(
      quiet
        ? isaChip(a)
        : sevKey === "UNTRACKED"
        ? el("span", { class: "sev sev-untracked", text: "untracked" })
        : sevKey.startsWith("WARMING")
          ? el("span", { class: "sev sev-warming", "data-testid": "warming", text: `warming up${left}` })
          : sevBadge(sev, { pending: a?.state === "pending", unacked: a?.isa_state === "firing_unacknowledged" }),
    );
    c.sev.title = a ? `${ISA[a.isa_state].word}: ${KIND_TEXT[a.kind]}` : "";
    row.tr.classList.remove("row-MINOR", "row-MAJOR", "row-INVALID");
    if (a && !quiet && a.state === "firing") row.tr.classList.add(`row-${sev}`);
    row.tr.dataset.severity = sev;
    c.df.className = a && !quiet && a.kind === "frequency" ? `delta-${sev}` : "";
  }
  return left;
}

/** The word and glyph of an agreement state (never colour alone). */
const AGREE = { agree: ["✓", "agree"], disagree: ["✗", "disagree"], warming_up: ["…", "warming up"] };

/** This mode's entry in the agreement frames (LVDT against accelerometer observer), or null. */
function agreementOf(model, index) {
  for (const f of state.agreement.values()) {
    for (const e of f.modes) {
      if (f.lvdt_model === model && e.lvdt_mode === index) return { f, e, other: f.acc_model };
      if (f.acc_model === model && e.acc_mode === index) return { f, e, other: f.lvdt_model };
    }
  }
  return null;
}

const sig = (x) => (x === null ? "–" : `${x.toFixed(1)} σ`);

/** The sensors cell: do the two observers of this mode agree (frequency, damping, amplitude)? */
function updateAgreement(row, r) {
  const c = row.cells;
  const hit = agreementOf(r.model, r.index);
  const st = hit ? hit.e.state : "none";
  const text = hit ? `${AGREE[st][0]} ${AGREE[st][1]}` : "–";
  if (c.agree.textContent !== text) c.agree.textContent = text;
  c.agree.dataset.agreement = st;
  c.agree.className = `l col-agree agree-${st}`;
  if (!hit) {
    c.agree.title = state.agreement.size ? "no matching mode in the other sensor's model" : "";
    return;
  }
  const e = hit.e;
  const ratio = e.amplitude_ratio === null ? "–" : e.amplitude_ratio.toPrecision(3);
  c.agree.title = `with ${modelName(state, hit.other)} (mode ${hit.other === hit.f.acc_model ? e.acc_mode : e.lvdt_mode}): frequency ${sig(e.frequency_sigmas)}, damping ${sig(e.damping_sigmas)}, amplitude ratio ${ratio} (${sig(e.amplitude_sigmas)}); over ${hit.f.k_sigma} σ disagrees. ${e.message}`;
}

function updateRow(key, row, r) {
  const c = row.cells;
  // The session time of the values this row shows (the state moves on between redraws).
  row.tr.dataset.t = r.t === null || r.t === undefined ? "" : String(r.t);
  c.fref.textContent = fmt(r.reference_frequency_hz);
  c.f.textContent = fmt(r.frequency_hz);
  const df = r.frequency_hz !== null && r.reference_frequency_hz ? (100 * (r.frequency_hz - r.reference_frequency_hz)) / r.reference_frequency_hz : null;
  c.df.textContent = df === null ? "–" : `${df >= 0 ? "+" : ""}${df.toFixed(2)}`;
  // Alarms are statistical (sigma from the reference period), not a fixed percentage.
  c.df.title = r.drift_sigma === null ? "" : `${r.drift_sigma >= 0 ? "+" : ""}${r.drift_sigma.toFixed(1)} σ from the reference`;
  c.zref.textContent = fmt(r.reference_damping_ratio, 3);
  c.z.textContent = fmt(r.damping_ratio, 3);
  c.amp.title = `amplitude ${fmt(r.amplitude)}`;
  const b = state.buffers.get(key);
  c.poly.setAttribute("points", b ? sparkPath(b.amplitude) : "");
  updateAgreement(row, r);
  const left = updateSeverity(row, r);
  row.tr.classList.toggle("selected", key === state.selected);
  // A mode the server does not track (a real pole, a heavily damped pair): greyed, with why.
  const untracked = r.tracked === false;
  row.tr.classList.toggle("untracked", untracked);
  row.tr.dataset.tracked = r.tracked === null ? "" : String(r.tracked);
  row.tr.dataset.trackingState = r.warming_up ? "warming_up" : r.tracked === false ? "untracked" : "tracked";
  if (untracked) row.tr.title = `not tracked: ${r.untracked_reason}`;
  else if (r.warming_up) row.tr.title = `warming up: the mode's tracking window is still filling${left ? `, ${Math.ceil(r.warmup_left_s)} s of session time left` : ""}`;
  else row.tr.removeAttribute("title");
}

/** The panel's hint: the session's models, modes warming up or not tracked, observer health. */
function renderHint(keys) {
  const hint = $("#models-in-session");
  if (!state.session) {
    hint.textContent = "";
    hint.title = "";
    return;
  }
  const speed = state.session.speed;
  const notes = [];
  const untracked = [];
  for (const id of state.session.models) {
    const m = state.models.get(id);
    if (!m || !m.modes.length || !keys.some((k) => state.modeRows.get(k).model === id)) continue;
    const rowOf = (md) => state.modeRows.get(keyOf(id, md.index));
    const missing = m.modes.filter((md) => !rowOf(md) || rowOf(md).tracked === false);
    // A mode whose window is still filling is not yet either (every mode, at a pass's start).
    const warming = m.modes.map(rowOf).filter((row) => row?.warming_up);
    if (warming.length) {
      const lefts = warming.map((row) => row.warmup_left_s).filter((x) => x !== null);
      const left = lefts.length ? ` (${warmupLeft(Math.max(...lefts), speed)})` : "";
      notes.push(`${warming.length} of ${m.modes.length} modes warming up${left}`);
    }
    if (!missing.length) continue;
    notes.push(`${m.modes.length - missing.length - warming.length} of ${m.modes.length} modes tracked`);
    for (const md of missing) {
      const why = rowOf(md)?.untracked_reason || (md.is_real ? "real pole" : `ζ = ${fmt(md.damping_ratio, 2)}`);
      untracked.push(`${modelName(state, id)} mode ${md.index}: ${fmt(md.frequency_hz, 3)} Hz, ${why}`);
    }
  }
  const bad = [...state.health.values()].filter((h) => !h.ok);
  if (bad.length) notes.push(`observer health: ${bad.map((h) => modelName(state, h.model)).join(", ")} out of bounds`);
  hint.textContent = [state.session.models.map((id) => modelName(state, id)).join(", "), ...notes].join(" · ");
  hint.title = untracked.length ? `Only resonances are tracked (oscillating, lightly damped, well below Nyquist). Not tracked:\n${untracked.join("\n")}` : "";
}

/** A model-wide alarm (observer health; the session's no data) shown once, above the rows. */
const modelAlarmEls = new Map();

function renderModelAlarms() {
  const wide = [...state.alarms.values()].filter((a) => a.mode === null && a.isa_state !== "normal");
  wide.sort((a, b) => SEV_RANK[b.severity] - SEV_RANK[a.severity] || a.model.localeCompare(b.model));
  const nodes = wide.map((a) => {
    let e = modelAlarmEls.get(a.id);
    if (!e) {
      e = el("div", { class: "model-alarm", "data-alarm": a.id, "data-model": a.model });
      modelAlarmEls.set(a.id, e);
    }
    const who = a.model === "*" ? "session" : modelName(state, a.model);
    const key = `${a.isa_state}|${a.severity}|${who}`;
    if (e.dataset.key !== key) {
      e.dataset.key = key;
      e.dataset.isa = a.isa_state;
      e.replaceChildren(sevBadge(a.severity, { pending: a.state === "pending", unacked: a.isa_state === "firing_unacknowledged" }), isaChip(a), el("span", { class: "what", text: `${who}: ${KIND_TEXT[a.kind]}` }));
      e.title = a.message || "";
    }
    return e;
  });
  for (const id of modelAlarmEls.keys()) if (!wide.some((a) => a.id === id)) modelAlarmEls.delete(id);
  reconcile($("#model-alarms"), nodes);
}

export function renderTable() {
  renderModelAlarms();
  const tbody = $("#mode-table tbody");
  const keys = [...state.modeRows.keys()].sort((a, b) => {
    const ra = state.modeRows.get(a);
    const rb = state.modeRows.get(b);
    return ra.model.localeCompare(rb.model) || ra.index - rb.index;
  });
  $("#modes-empty").classList.toggle("hidden", keys.length > 0);
  let prev = null;
  for (const key of keys) {
    let row = rowEls.get(key);
    if (!row) {
      row = makeRow(key, state.modeRows.get(key));
      rowEls.set(key, row);
      if (prev) prev.tr.after(row.tr);
      else tbody.prepend(row.tr);
    }
    prev = row;
    updateRow(key, row, state.modeRows.get(key));
  }
  const shown = new Set(keys.map((k) => state.modeRows.get(k).model));
  $("#mode-table").classList.toggle("one-model", shown.size <= 1);
  $("#mode-table").classList.toggle("no-agreement", state.agreement.size === 0);
  renderHint(keys);
}

/** Forget the rows on the page (a new session). */
export function clearTable() {
  $("#mode-table tbody").replaceChildren();
  rowEls.clear();
}

/** The operator picks a mode: its trend, its model in the HSV and Fig. 6 panels. */
export function selectMode(key) {
  state.selected = key;
  state.autoSelected = false;
  state.modalPick = null;
  seedFromHistory(key);
  const r = state.modeRows.get(key);
  if (r) focusOn(r.model);
  state.pending.delete(key);
  mark("trendFull", "hsv");
  urgent("table", "modal");
}
