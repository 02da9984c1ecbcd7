// The Compare panel (issue 14): two models side by side as the paper sets WE beside WI —
// their Hankel singular values on one plot (Fig. 4), their Bode matrices overlaid (Fig. 3),
// their actuator-to-mode responses (Fig. 6) and the mode table matched one to one by the
// server (GET /api/compare). Reached from the Models panel's "Compare…" button.

import { api } from "../api.js";
import { color, drawHsv, drawMessage } from "../plots.js";
import { state } from "../state.js";
import { $, el, errorText, fmt, reconcile } from "../ui.js";
import { drawCompareBode, drawCompareModal, SIDE_COLOR } from "./compare_plots.js";

/** The comparison on show (the last answer), and the quantity of its Bode overlay. */
let shown = null;
let quantity = "magnitude";
/** Answers arrive out of order when the pickers change quickly: only the newest is drawn. */
let ticket = 0;

function modelOptions() {
  const ids = [...state.models.keys()];
  const key = ids.map((id) => `${id}=${state.models.get(id).name}`).join(",");
  for (const [sel, fallback] of [
    [$("#cmp-a"), 0],
    [$("#cmp-b"), 1],
  ]) {
    if (sel.dataset.ids === key) continue;
    sel.dataset.ids = key;
    const keep = sel.value;
    reconcile(sel, [el("option", { value: "", text: "— model —" }), ...ids.map((id) => el("option", { value: id, text: state.models.get(id).name }))]);
    sel.value = ids.includes(keep) ? keep : ids[Math.min(fallback, ids.length - 1)] || "";
  }
  if (shown && (!state.models.has(shown.a.id) || !state.models.has(shown.b.id))) clear("A compared model was deleted: choose two models.");
}

function say(text, error = false) {
  const msg = $("#cmp-msg");
  msg.textContent = text;
  msg.classList.toggle("error", error);
}

function clear(text) {
  shown = null;
  $("#cmp-result").hidden = true;
  say(text);
}

async function compare() {
  const a = $("#cmp-a").value;
  const b = $("#cmp-b").value;
  if (!a || !b) {
    clear("Choose two models (the same one twice compares a model with itself).");
    return;
  }
  const mine = ++ticket;
  say("comparing…");
  $("#cmp-btn").disabled = true;
  try {
    const gate = $("#cmp-gate").value.trim();
    const cmp = await api.compareModels(a, b, { max_cost: gate === "" ? null : Number(gate) });
    if (mine !== ticket) return;
    shown = cmp;
    say("");
    render();
  } catch (err) {
    if (mine !== ticket) return;
    shown = null;
    $("#cmp-result").hidden = true;
    say(errorText(err), true);
  } finally {
    if (mine === ticket) $("#cmp-btn").disabled = false;
  }
}

const pct = (x) => (x === null ? "–" : `${x >= 0 ? "+" : ""}${fmt(x, 2)}`);
const signed = (x, d) => (x === null ? "–" : `${x >= 0 ? "+" : ""}${fmt(x, d)}`);

/** The matched mode table: one row per pair (A's order), then each side's unmatched modes. */
function renderTable(cmp) {
  const ma = cmp.a.modes;
  const mb = cmp.b.modes;
  const rows = cmp.pairs.map((p, k) =>
    el(
      "tr",
      { "data-testid": "cmp-pair", "data-pair": `${ma[p.a].index}:${mb[p.b].index}` },
      el("td", {}, el("span", { class: "swatch", style: `background:${color(k)}`, title: "its colour in the actuator → mode figure" }), String(ma[p.a].index)),
      el("td", { text: fmt(p.frequency_a_hz, 4) }),
      el("td", { text: fmt(p.damping_a, 3) }),
      el("td", { text: String(mb[p.b].index) }),
      el("td", { text: fmt(p.frequency_b_hz, 4) }),
      el("td", { text: fmt(p.damping_b, 3) }),
      el("td", { text: pct(p.frequency_difference_percent) }),
      el("td", { text: signed(p.damping_difference, 3) }),
      el("td", { text: fmt(p.mac, 3), class: p.mac !== null && p.mac < 0.8 ? "bad" : "" }),
    ),
  );
  const dash = () => el("td", { text: "—" });
  for (const u of cmp.unmatched_a) {
    rows.push(el("tr", { class: "unmatched", "data-testid": "cmp-unmatched-a" }, el("td", { text: String(u.index) }), el("td", { text: fmt(u.frequency_hz, 4) }), el("td", { text: fmt(u.damping_ratio, 3) }), dash(), dash(), dash(), el("td", { class: "l", colspan: "3", text: `only in A${u.is_real ? " (real pole)" : ""}` })));
  }
  for (const u of cmp.unmatched_b) {
    rows.push(el("tr", { class: "unmatched", "data-testid": "cmp-unmatched-b" }, dash(), dash(), dash(), el("td", { text: String(u.index) }), el("td", { text: fmt(u.frequency_hz, 4) }), el("td", { text: fmt(u.damping_ratio, 3) }), el("td", { class: "l", colspan: "3", text: `only in B${u.is_real ? " (real pole)" : ""}` })));
  }
  reconcile($("#cmp-table tbody"), rows);
  $("#cmp-table-title").textContent = `${cmp.pairs.length} matched, ${cmp.unmatched_a.length} only in A, ${cmp.unmatched_b.length} only in B (cost = relative Δf + 1 − MAC ≤ ${fmt(cmp.max_cost, 2)})`;
}

function render() {
  const cmp = shown;
  if (!cmp) return;
  $("#cmp-result").hidden = false;
  const same = cmp.a.id === cmp.b.id;
  $("#cmp-title").textContent = same ? `${cmp.a.name} with itself` : `A ${cmp.a.name} (${cmp.a.suspension || "–"}, order ${cmp.a.order}) · B ${cmp.b.name} (${cmp.b.suspension || "–"}, order ${cmp.b.order})`;
  reconcile($("#cmp-differences"), cmp.differences.map((d) => el("li", { text: d })));
  const series = [
    { name: `A: ${cmp.a.name}`, values: cmp.a.hsv, color: SIDE_COLOR.a },
    { name: `B: ${cmp.b.name}`, values: cmp.b.hsv, color: SIDE_COLOR.b },
  ];
  drawHsv($("#cmp-hsv"), series, { label: "index (Hankel singular values)", ytitle: "Hankel singular value" });
  if (cmp.inputs.length && cmp.outputs.length) {
    drawCompareBode($("#cmp-bode"), cmp, quantity);
    drawCompareModal($("#cmp-modal"), cmp);
  } else {
    drawMessage($("#cmp-bode"), "No shared channels.");
  }
  renderTable(cmp);
}

/** Open the panel from the Models panel: A the model in focus, the focus on B's picker. */
function open() {
  modelOptions();
  const card = $("#compare-card");
  if (state.focusModel && state.models.has(state.focusModel)) $("#cmp-a").value = state.focusModel;
  card.scrollIntoView({ block: "start" });
  $("#cmp-b").focus();
  compare();
}

export function wireCompare() {
  $("#cmp-btn").addEventListener("click", compare);
  for (const id of ["#cmp-a", "#cmp-b", "#cmp-gate"]) $(id).addEventListener("change", compare);
  $("#compare-open").addEventListener("click", open);
  for (const b of document.querySelectorAll("#cmp-quantity button")) {
    b.addEventListener("click", () => {
      quantity = b.dataset.q;
      for (const o of document.querySelectorAll("#cmp-quantity button")) {
        o.classList.toggle("on", o === b);
        o.setAttribute("aria-pressed", String(o === b));
      }
      if (shown) drawCompareBode($("#cmp-bode"), shown, quantity);
    });
  }
  modelOptions();
  window.setInterval(modelOptions, 2000);
}
