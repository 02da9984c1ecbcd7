// The Bode matrix (Fig. 3: model lines, measured dots, coherence) and Fig. 6 (actuator to
// estimated mode, with its legend that picks a mode).

import { color, drawBode, drawMessage, drawModal } from "../plots.js";
import { urgent } from "../scheduler.js";
import { keyOf, modelName, state } from "../state.js";
import { $, el, errorText, fmt, reconcile, sortNames, toast, unchanged } from "../ui.js";
import { selectMode } from "./modes.js";

/**
 * The diaggui reference drawn as the third trace (GET /api/references/{id}), picked in the
 * panel's list: {id, name, suspension, cells: Map "input|output" -> {freq_hz, magnitude,
 * phase_deg, coherence}}, or null. Only this panel reads it.
 */
let reference = null;

const INPUT_ORDER = ["xCorr", "zCorr", "tyCorr"];
/** "model:index" -> Fig. 6's legend chip of that mode. */
const chips = new Map();
const OUTPUT_ORDER = ["xLvdt", "zLvdt", "tyLvdt"];

/**
 * The cells of the grid, "input|output" -> {freq_hz, model, measured, coherence, ...}, and how
 * many carry a measurement.
 */
function bodeCells(q) {
  const inputs = new Set();
  const outputs = new Set();
  const cells = new Map();
  const sessionModels = state.session ? state.session.models : [];
  const frames = sessionModels.map((m) => state.bode.get(m)).filter(Boolean);
  for (const b of state.bode.values()) if (!frames.includes(b)) frames.push(b);
  // Lines: the model chosen in the list (or the session's first), from its own response (a log
  // grid of 120 points; the measured frames carry the model on the Welch grid, thousands of
  // linear points that cost a redraw dearly and crowd the top decade), else from its frames.
  // Dots: what the session measured for that excitation and sensor, whichever model's frame
  // carried it (the measured transfer function belongs to the recording, not to a model).
  const lineId = state.focusModel || sessionModels[0] || null;
  const own = (id) => state.modelResp.get(id) || state.bode.get(id);
  const lineItems = [lineId, ...sessionModels].map((id) => id && own(id)).concat(frames).filter((b) => b && b.model_response);
  const pick = (resp, o, i) => (resp && resp[q] ? resp[q][o]?.[i] ?? null : null);
  for (const b of lineItems) {
    b.inputs.forEach((inp, i) => {
      b.outputs.forEach((out, o) => {
        inputs.add(inp);
        outputs.add(out);
        const key = `${inp}|${out}`;
        if (cells.has(key)) return;
        cells.set(key, { freq_hz: b.model_freq_hz || b.freq_hz, model: q === "coherence" ? null : pick(b.model_response, o, i), lineModel: b.model });
      });
    });
  }
  let measured = 0;
  for (const b of frames) {
    if (!b.measured && !b.coherence) continue;
    b.inputs.forEach((inp, i) => {
      b.outputs.forEach((out, o) => {
        const key = `${inp}|${out}`;
        const cell = cells.get(key) || { freq_hz: b.measured_freq_hz || b.freq_hz, model: null };
        if (cell.measured || cell.coherence) return;
        inputs.add(inp);
        outputs.add(out);
        cell.measured_freq_hz = b.measured_freq_hz || b.freq_hz;
        cell.measured = q === "coherence" ? null : pick(b.measured, o, i);
        cell.coherence = b.coherence ? b.coherence[o]?.[i] ?? null : null;
        cells.set(key, cell);
        measured += 1;
      });
    });
  }
  if (reference) {
    for (const [key, r] of reference.cells) {
      const [inp, out] = key.split("|");
      inputs.add(inp);
      outputs.add(out);
      const cell = cells.get(key) || { freq_hz: r.freq_hz, model: null };
      cell.reference = { name: reference.name, freq_hz: r.freq_hz, values: r[q] };
      cells.set(key, cell);
    }
  }
  return { inputs, outputs, cells, measured };
}

export function renderBode() {
  const plot = $("#bode-plot");
  const q = state.bodeQuantity;
  const { inputs, outputs, cells, measured } = bodeCells(q);
  // Every model that drew a line (a session of one model per excitation fills one row each).
  const lineName = [...new Set([...cells.values()].map((c) => c.lineModel).filter(Boolean))].map((id) => modelName(state, id)).join(", ");
  $("#bode-title").textContent = !cells.size
    ? "rows excitations, columns sensors"
    : `lines: ${lineName || "no model"}${measured ? " · dots: measured (Welch H1)" : state.session ? " · no measured dots yet (they need an excited input and a minute of data)" : " · start a session for the measured dots"}${reference ? ` · dashed: reference ${reference.name}` : ""}`;
  plot.dataset.measured = String(measured);
  // The paper's full 3x3 grid whenever the names are the Virgo ones; missing excitations stay empty.
  const full = (names, order) => (names.size && [...names].every((n) => order.includes(n)) ? new Set(order) : names);
  drawBode(plot, sortNames(full(inputs, INPUT_ORDER), INPUT_ORDER), sortNames(full(outputs, OUTPUT_ORDER), OUTPUT_ORDER), cells, q);
}

/**
 * Fig. 6's traces: one per mode, the magnitude of its block of modal states
 * sqrt(|H_a|^2 + |H_b|^2), or one per state when the modes cannot be mapped to states.
 */
function modalTraces(b, own, highlight) {
  const nStates = b.modal.magnitude.length;
  const m = state.models.get(state.focusModel);
  // Each mode's modal states: from the response itself, else by size (a 2x2 block per
  // oscillating mode, a 1x1 block per real one, in the order of the mode table).
  const withStates = (list) => (list && list.length && list.every((md) => md.states && md.states.every((x) => x < nStates)) ? list : null);
  const modes = withStates(b.modes) || withStates(own?.modes) || m?.modes || [];
  const explicit = Boolean(withStates(modes));
  const sizes = modes.map((md) => (md.is_real ? 1 : 2));
  const mapped = explicit || sizes.reduce((x, y) => x + y, 0) === nStates;
  if (!mapped || !modes.length) {
    const magnitude = b.modal.magnitude;
    return { magnitude, labels: magnitude.map((_, s) => `state ${s}`), indices: magnitude.map((_, s) => s), selectedTrace: null };
  }
  const out = { magnitude: [], labels: [], indices: [], selectedTrace: null };
  let s0 = 0;
  modes.forEach((md, k) => {
    const idx = explicit ? md.states : Array.from({ length: sizes[k] }, (_, i) => s0 + i);
    const rows = idx.map((i) => b.modal.magnitude[i]);
    s0 += sizes[k];
    out.magnitude.push(rows[0].map((col, j) => col.map((_, f) => Math.hypot(...rows.map((r) => r[j][f])))));
    if (md.index === highlight) out.selectedTrace = out.labels.length;
    out.labels.push(`mode ${md.index}  ${fmt(md.frequency_hz, 3)} Hz${md.is_real ? " (real)" : ""}`);
    out.indices.push(md.index);
  });
  return out;
}

export function renderModal() {
  const plot = $("#modal-plot");
  const id = state.focusModel;
  const frame = id ? state.bode.get(id) : null;
  const own = id ? state.modelResp.get(id) : null;
  // The model's own responses when loaded, else the session's frame (the same numbers).
  const b = own && own.modal ? own : frame && frame.modal ? frame : null;
  const sel = state.selected ? state.modeRows.get(state.selected) : null;
  const highlight = sel && sel.model === id ? sel.index : state.modalPick && state.modalPick.model === id ? state.modalPick.index : null;
  if (unchanged(plot, `${id}|${Boolean(state.session)}|${b ? `${b.source || "frame"}:${b.modal_freq_hz.length}` : 0}|${state.models.has(id)}|${highlight}`)) return;
  const legend = $("#modal-legend");
  if (!b) {
    legend.replaceChildren();
    drawMessage(plot, !id ? "Select a model to see actuator → mode responses." : state.respLoading.has(id) ? "Loading the model's responses…" : "No modal transfer functions for this model.");
    $("#modal-title").textContent = id ? modelName(state, id) : "";
    return;
  }
  const { magnitude, labels, indices, selectedTrace } = modalTraces(b, own, highlight);
  drawModal(plot, { freq_hz: b.modal_freq_hz, inputs: b.inputs, magnitude }, labels, selectedTrace);
  // A compact legend that doubles as a mode picker: 15 modes in Plotly's legend took half the
  // panel. Its chips are kept across redraws, so the one the operator pressed keeps the focus.
  for (const k of chips.keys()) if (!k.startsWith(`${id}:`)) chips.delete(k);
  const nodes = labels.map((text, k) => {
    const key = `${id}:${indices[k]}`;
    let chip = chips.get(key);
    if (!chip) {
      chip = el("button", { "data-mode": indices[k], onclick: () => pickModalMode(id, indices[k]) }, el("span", { class: "swatch" }), el("span"));
      chips.set(key, chip);
    }
    chip.className = `chip${k === selectedTrace ? " on" : ""}`;
    chip.title = k === selectedTrace ? `${text} (selected)` : `show ${text} in bold`;
    chip.setAttribute("aria-pressed", String(k === selectedTrace));
    chip.firstChild.style.background = color(k);
    chip.lastChild.textContent = text;
    return chip;
  });
  reconcile(legend, nodes);
  $("#modal-title").textContent = `${modelName(state, id)} · |H| from each actuator to each estimated mode`;
}

/** A mode chosen in Fig. 6's legend: the table's row when it has one, else only in Fig. 6. */
function pickModalMode(model, index) {
  const key = keyOf(model, index);
  if (state.modeRows.has(key)) {
    selectMode(key);
    return;
  }
  state.modalPick = { model, index };
  if (state.selected && state.modeRows.get(state.selected)?.model === model) state.selected = null;
  urgent("modal");
}

/** A ReferenceDetail's cells as magnitude, phase and coherence, "input|output" -> arrays. */
function decodeReference(body) {
  const cells = new Map();
  const num = (v) => (v === null || v === undefined ? null : v);
  for (const c of body.cells) {
    const h = c.re.map((re, k) => (re === null || c.im[k] === null ? null : [re, c.im[k]]));
    cells.set(`${c.input}|${c.output}`, {
      freq_hz: c.freq_hz,
      magnitude: h.map((z) => (z ? Math.hypot(z[0], z[1]) : null)),
      phase_deg: h.map((z) => (z ? (Math.atan2(z[1], z[0]) * 180) / Math.PI : null)),
      coherence: c.coherence ? c.coherence.map(num) : null,
    });
  }
  const s = body.summary;
  return { id: s.id, name: s.name, suspension: s.suspension, cells };
}

async function getJson(path) {
  const r = await fetch(`/api${path}`, { headers: { Accept: "application/json" } });
  const body = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(body.detail || `${path}: HTTP ${r.status}`);
  return body;
}

/** Fill the reference list from GET /api/references, keeping the one picked. */
async function loadReferences(pick) {
  let list;
  try {
    list = await getJson("/references");
  } catch (err) {
    pick.title = `the references could not be listed: ${errorText(err)}`;
    return;
  }
  const current = pick.value;
  const options = [el("option", { value: "" }, "no reference")];
  for (const r of list) options.push(el("option", { value: r.id, "data-suspension": r.suspension }, `${r.name} (${r.suspension})`));
  pick.replaceChildren(...options);
  pick.value = list.some((r) => r.id === current) ? current : "";
}

/** The operator picked a reference (or none): fetch its transfer functions and redraw. */
async function pickReference(pick) {
  const id = pick.value;
  if (!id) {
    reference = null;
    urgent("bode");
    return;
  }
  try {
    const next = decodeReference(await getJson(`/references/${encodeURIComponent(id)}`));
    if (pick.value === id) reference = next;
  } catch (err) {
    toast(`reference ${id}: ${errorText(err)}`);
    pick.value = reference ? reference.id : "";
  }
  urgent("bode");
}

/** The quantity buttons of the Bode matrix (magnitude, phase, coherence) and its reference list. */
export function wireBode() {
  const pick = el("select", { id: "bode-reference", "data-testid": "bode-reference", "aria-label": "diaggui reference drawn as a third trace", title: "a diaggui reference to draw beside model and measurement" }, el("option", { value: "" }, "no reference"));
  pick.addEventListener("focus", () => loadReferences(pick));
  pick.addEventListener("change", () => pickReference(pick));
  $("#bode-h").insertBefore(pick, $("#bode-h .seg"));
  loadReferences(pick);
  for (const btn of document.querySelectorAll(".seg button")) {
    btn.addEventListener("click", () => {
      for (const o of document.querySelectorAll(".seg button")) o.classList.toggle("on", o === btn);
      state.bodeQuantity = btn.dataset.q;
      urgent("bode"); // the operator's click: now, not after the panel's throttling
    });
  }
}
