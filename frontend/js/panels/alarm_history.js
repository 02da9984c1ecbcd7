// The alarm history: the server's list, newest first, filtered (mode, kind, severity, ISA
// state) and paged on the server (GET /api/sessions/{id}/alarms?...&offset=&limit=).

import { api, ApiError } from "../api.js";
import { modelName, state } from "../state.js";
import { $, el, errorText, fmt, reconcile, sevBadge, toast } from "../ui.js";
import { ALARM_UNIT, KIND_TEXT, ackText, alarmModels, alarmTags, isaChip, raisedText } from "./alarm_view.js";

/** Rows per page of the history. */
export const PAGE = 50;

const view = { offset: 0, total: 0, rows: [], session: null, timer: null, lastLoad: 0, seq: 0 };
/** alarm id -> its row, kept across pages and updates (focus stays on a row that stays). */
const rowEls = new Map();

function filters() {
  const f = {};
  for (const name of ["mode", "kind", "severity", "state"]) {
    const v = $(`#hf-${name}`).value;
    if (v !== "") f[name] = v;
  }
  return f;
}

function historyRow(a) {
  let tr = rowEls.get(a.id);
  if (!tr) {
    tr = el("tr", { "data-alarm": a.id });
    rowEls.set(a.id, tr);
  }
  const utc = a.since_utc ? `, state since ${a.since_utc.replace("T", " ").replace("Z", " UTC")}` : "";
  const unit = ALARM_UNIT[a.kind];
  const ack = ackText(a);
  tr.dataset.pass = String(a.pass_number);
  tr.dataset.isa = a.isa_state;
  const name = a.model === "*" ? "session" : modelName(state, a.model);
  tr.replaceChildren(
    el("td", { class: "clock", title: `raised at ${fmt(a.raised_s, 6)} s of session time of pass ${a.pass_number}${utc}`, text: raisedText(a) }),
    el("td", { class: "l name col-model", title: name, text: name }),
    el("td", { text: a.mode ?? "–" }),
    el("td", { class: "l", title: KIND_TEXT[a.kind], text: a.kind === "observer_health" ? "health" : a.kind === "no_data" ? "no data" : a.kind }),
    // the state, then its chattering latch and pending episodes (not a column of their own:
    // the wall shows every column)
    el("td", { class: "l state" }, isaChip(a), ...alarmTags(a)),
    el("td", {}, sevBadge(a.severity, { pending: a.state === "pending" })),
    el("td", { title: `${fmt(a.value, 6)}${unit}`, text: fmt(a.value) }),
    el("td", { title: `${fmt(a.reference, 6)}${unit}`, text: fmt(a.reference) }),
    el("td", { class: "l ack", "data-testid": "history-ack", title: ack, text: a.acknowledged ? `✓ ${a.acknowledged_by}` : "" }),
  );
  return tr;
}

function render() {
  const n = view.rows.length;
  $("#history-count").textContent = view.total ? `${view.offset + 1}–${view.offset + n} of ${view.total}` : state.session ? "none" : "";
  $("#hf-prev").disabled = view.offset === 0;
  $("#hf-next").disabled = view.offset + n >= view.total;
  $("#alarm-history").classList.toggle("one-model", alarmModels().size <= 1);
  const keep = new Set(view.rows.map((a) => a.id));
  for (const id of rowEls.keys()) if (!keep.has(id)) rowEls.delete(id);
  reconcile($("#alarm-history tbody"), view.rows.map(historyRow));
}

/** Fetch the page on show from the server (a newer request wins over an older one). */
export async function loadAlarmHistory() {
  const s = state.session;
  if (!s) {
    Object.assign(view, { rows: [], total: 0, offset: 0, session: null });
    render();
    return;
  }
  if (view.session !== s.id) Object.assign(view, { session: s.id, offset: 0 });
  const seq = ++view.seq;
  view.lastLoad = performance.now();
  let page;
  try {
    page = await api.alarms(s.id, { ...filters(), order: "newest", offset: view.offset, limit: PAGE });
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`alarm history: ${errorText(err)}`);
    return;
  }
  if (seq !== view.seq) return;
  Object.assign(view, { rows: page.alarms, total: page.total });
  render();
}

/** The alarms changed: fetch the page again, at most every 2 s. */
export function historyStale() {
  if (view.timer !== null) return;
  const wait = Math.max(0, 2000 - (performance.now() - view.lastLoad));
  view.timer = window.setTimeout(() => {
    view.timer = null;
    loadAlarmHistory();
  }, wait);
}

/** The modes the mode filter offers: those of the session's rows and of its alarms. */
export function updateModeFilter() {
  const modes = new Set([...state.modeRows.values()].map((r) => r.index));
  for (const a of state.alarms.values()) if (a.mode !== null) modes.add(a.mode);
  const sel = $("#hf-mode");
  const have = [...sel.options].slice(1).map((o) => Number(o.value));
  const want = [...modes].sort((a, b) => a - b);
  if (have.length === want.length && have.every((m, i) => m === want[i])) return;
  const v = sel.value;
  sel.replaceChildren(el("option", { value: "", text: "any" }), ...want.map((m) => el("option", { value: String(m), text: String(m) })));
  sel.value = want.includes(Number(v)) && v !== "" ? v : "";
}

export function wireAlarmHistory() {
  // The history scrolls inside its box and its rows take no focus: the box does, so the
  // keyboard can scroll it (axe-core's scrollable-region-focusable).
  const box = $("#alarm-history-box");
  box.tabIndex = 0;
  box.setAttribute("role", "region");
  box.setAttribute("aria-label", "Alarm history, newest first");
  for (const name of ["mode", "kind", "severity", "state"]) {
    $(`#hf-${name}`).addEventListener("change", () => {
      view.offset = 0;
      loadAlarmHistory();
    });
  }
  $("#hf-prev").addEventListener("click", () => {
    view.offset = Math.max(0, view.offset - PAGE);
    loadAlarmHistory();
  });
  $("#hf-next").addEventListener("click", () => {
    view.offset += PAGE;
    loadAlarmHistory();
  });
}
