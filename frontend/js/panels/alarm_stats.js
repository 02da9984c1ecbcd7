// The Alarm statistics panel: how the session's alarm system performs (EEMUA 191 /
// ISA-18.2), from GET /api/sessions/{id}/alarm-stats: alarms per hour and per 10 min (mean
// and peak) of session time, pending episodes that never fired, chattering and stale alarms,
// and the bad actors. Polled while a session is on show; rows are rebuilt only when the
// answer changed, so the panel holds still between updates.

import { api } from "../api.js";
import { modelName, state } from "../state.js";
import { $, el, errorText, fmt } from "../ui.js";

const POLL_MS = 3000;
let last = "";

const keyText = (a) => `${modelName(state, a.model)} · ${a.mode === null ? "model" : `mode ${a.mode}`} · ${a.kind}`;

function figure(label, value, testid, title) {
  return el("div", { class: "astat", title }, el("span", { class: "astat-v", "data-testid": testid, text: value }), el("span", { class: "astat-l", text: label }));
}

/** Draw one answer of the endpoint into the panel. */
export function renderAlarmStats(s) {
  const box = $("#alarm-stats");
  const sig = JSON.stringify(s);
  if (sig === last) return;
  last = sig;
  const hours = s.observed_s / 3600;
  const figures = el(
    "div",
    { class: "astats" },
    figure("alarms / h", fmt(s.per_hour, 2), "astat-per-hour", `${s.alarms} alarms fired in ${fmt(hours, 3)} h of session time (EEMUA 191: about 1 per hour is very likely acceptable)`),
    figure("per 10 min, mean", fmt(s.per_10min_mean, 2), "astat-mean", "Mean alarms per 10 min of session time (EEMUA 191: at most 1 is manageable)"),
    figure("per 10 min, peak", String(s.per_10min_peak), "astat-peak", "Most alarms that fired in one 10 min bin"),
    figure("fired", String(s.alarms), "astat-alarms", "Alarms that fired (pending episodes that resolved without firing are not alarms)"),
    figure("pending episodes", String(s.episodes), "astat-episodes", "Times an alarm went pending, counted on its row"),
    figure("chattering", String(s.chattering.length), "astat-chattering", s.chattering.map(keyText).join("\n") || "No alarm fired and cleared 3 times within 10 min"),
    figure("stale", String(s.stale.length), "astat-stale", s.stale.map(keyText).join("\n") || "No alarm firing for more than 24 h"),
  );
  const rows = s.bad_actors.map((b) => el("tr", {}, el("td", { class: "l", text: keyText(b) }), el("td", { text: String(b.count) }), el("td", { text: String(b.episodes) })));
  const table = el(
    "table",
    { "data-testid": "alarm-bad-actors" },
    el("caption", { text: "Bad actors" }),
    el("thead", {}, el("tr", {}, el("th", { class: "l", text: "alarm" }), el("th", { text: "fired", title: "times it fired" }), el("th", { text: "episodes", title: "times it went pending" }))),
    el("tbody", {}, ...(rows.length ? rows : [el("tr", {}, el("td", { class: "l none", colspan: "3", text: "no alarm so far" }))])),
  );
  box.replaceChildren(figures, table);
  box.dataset.alarms = String(s.alarms);
  box.dataset.observed = String(Math.round(s.observed_s));
}

async function refresh() {
  const id = state.session?.id;
  const box = $("#alarm-stats");
  if (!id) {
    if (last !== "none") box.replaceChildren(el("p", { class: "empty", text: "Start a session to see its alarm rates." }));
    last = "none";
    return;
  }
  try {
    renderAlarmStats(await api.alarmStats(id));
  } catch (err) {
    box.title = errorText(err); // the next poll tries again
  }
}

/** Poll the statistics of the session on show. */
export function wireAlarmStats() {
  window.setInterval(refresh, POLL_MS);
  refresh();
}
