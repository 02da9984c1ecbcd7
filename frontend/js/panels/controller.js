// The LQG controller panel (issue 14): pick a model, set a target damping per mode and an
// effort limit per coil, Design; shows each mode's damping open, under the SISO velocity
// loops and under the LQG, the loop's margins, the band RMS per sensor LQG against SISO,
// and the exports for the real-time system (links the server answers).

import { api } from "../api.js";
import { state } from "../state.js";
import { $, el, errorText, fmt, reconcile } from "../ui.js";

/** Modes below this frequency (the IP's) get the default target damping. */
const IP_BELOW_HZ = 0.12;
const DEFAULT_TARGET = 0.15;

let shownModel = null;

function modelOptions() {
  const sel = $("#ctl-model");
  const ids = [...state.models.keys()];
  const keep = sel.value;
  const key = ids.join(",");
  if (sel.dataset.ids === key) return;
  sel.dataset.ids = key;
  reconcile(sel, [el("option", { value: "", text: "— model —" }), ...ids.map((id) => el("option", { value: id, text: state.models.get(id).name }))]);
  sel.value = ids.includes(keep) ? keep : "";
  if (!sel.value && ids.length) sel.value = ids[ids.length - 1];
  showWeights();
}

/** The weights form of the chosen model: one target per resonant mode, one limit per coil. */
function showWeights() {
  const m = state.models.get($("#ctl-model").value);
  if (!m || shownModel === m.id) return;
  shownModel = m.id;
  const rows = m.modes
    .filter((md) => !md.is_real)
    .map((md) =>
      el(
        "tr",
        { "data-index": String(md.index) },
        el("td", { text: String(md.index) }),
        el("td", { text: fmt(md.frequency_hz, 4) }),
        el("td", { text: fmt(md.damping_ratio, 3) }),
        el("td", {}, el("input", { type: "number", step: "0.01", min: "0", max: "1", class: "ctl-target", "aria-label": `target damping of mode ${md.index}`, value: md.frequency_hz !== null && md.frequency_hz < IP_BELOW_HZ ? String(DEFAULT_TARGET) : "" })),
      ),
    );
  reconcile($("#ctl-weights tbody"), rows);
  const limits = (m.inputs || []).map((name) => el("label", {}, `${name} `, el("input", { type: "number", step: "any", min: "0", value: "1", class: "ctl-limit", "data-coil": name, "aria-label": `effort limit of ${name}` })));
  reconcile($("#ctl-limits"), limits);
  $("#ctl-result").hidden = true;
}

function request(m) {
  const byIndex = new Map();
  for (const tr of $("#ctl-weights tbody").children) {
    const v = tr.querySelector(".ctl-target").value.trim();
    if (v !== "") byIndex.set(Number(tr.dataset.index), Number(v));
  }
  const body = { target_damping: m.modes.map((md) => (byIndex.has(md.index) ? byIndex.get(md.index) : null)) };
  const limits = [...document.querySelectorAll("#ctl-limits .ctl-limit")].map((i) => Number(i.value));
  if (limits.length) body.effort_limits = limits;
  const rate = $("#ctl-rate").value.trim();
  if (rate !== "") body.export_rate_hz = Number(rate);
  return body;
}

async function design() {
  const m = state.models.get($("#ctl-model").value);
  const msg = $("#ctl-msg");
  if (!m) {
    msg.textContent = "Choose a model first.";
    msg.classList.add("error");
    return;
  }
  msg.classList.remove("error");
  msg.textContent = "designing…";
  $("#ctl-btn").disabled = true;
  try {
    renderDesign(await api.designController(m.id, request(m)));
    msg.textContent = "";
  } catch (err) {
    msg.textContent = errorText(err);
    msg.classList.add("error");
    $("#ctl-result").hidden = true;
  } finally {
    $("#ctl-btn").disabled = false;
  }
}

const zeta = (x) => (x === null ? "–" : fmt(x, 3));

function renderDesign(d) {
  const targeted = d.modes.filter((md) => md.target_damping !== null || (md.siso_damping !== null && md.siso_damping > 1.5 * md.open_damping));
  reconcile(
    $("#ctl-modes tbody"),
    targeted.map((md) => {
      const hit = md.target_damping === null ? null : Math.abs(md.lqg_damping / md.target_damping - 1) <= 0.1;
      return el(
        "tr",
        {},
        el("td", { text: String(md.index) }),
        el("td", { text: fmt(md.frequency_hz, 4) }),
        el("td", { text: zeta(md.open_damping) }),
        el("td", { text: zeta(md.siso_damping) }),
        el("td", { text: zeta(md.target_damping) }),
        el("td", { text: zeta(md.lqg_damping), class: hit === false ? "bad" : "" }),
      );
    }),
  );
  const r = d.robustness;
  $("#ctl-margins").textContent = `disk margin ${fmt(r.disk_margin, 3)} (coils ${fmt(r.disk_margin_coils, 3)}, sensors ${fmt(r.disk_margin_sensors, 3)}; SISO loops ${r.siso_disk_margin === null ? "–" : fmt(r.siso_disk_margin, 3)}) · peak σ(S) ${fmt(r.sensitivity_peak, 3)} · ${d.iterations} iterations`;
  const b = d.band_rms;
  $("#ctl-rms-title").textContent = b ? `${b.band_hz[0]}–${b.band_hz[1]} Hz RMS per sensor (${b.basis})` : "no SISO comparison: the model lacks the loops' LVDT → coil pairs";
  reconcile(
    $("#ctl-rms tbody"),
    b
      ? b.outputs.map((name, i) =>
          el(
            "tr",
            {},
            el("td", { class: "l", text: name }),
            el("td", { text: fmt(b.open[i], 3) }),
            el("td", { text: fmt(b.siso[i], 3) }),
            el("td", { text: fmt(b.lqg[i], 3) }),
            el("td", { text: b.siso[i] ? fmt(b.lqg[i] / b.siso[i], 3) : "–", class: b.siso[i] && b.lqg[i] >= b.siso[i] ? "bad" : "" }),
          ),
        )
      : [],
  );
  $("#ctl-ss").href = d.exports.statespace;
  $("#ctl-sos").href = d.exports.sos;
  $("#ctl-rate-shown").textContent = `${fmt(d.exports.rate_hz, 6)} Hz`;
  $("#ctl-result").hidden = false;
}

export function wireController() {
  $("#ctl-model").addEventListener("change", () => {
    shownModel = null;
    showWeights();
  });
  $("#ctl-btn").addEventListener("click", design);
  modelOptions();
  window.setInterval(modelOptions, 2000);
}
