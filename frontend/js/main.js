// The dashboard's entry point: wires the panels, feeds the session's frames through the
// reducer (frames.js) and carries out what it asks for, starts the render loop.

import { api, stats as wsStats } from "./api.js";
import { reduce } from "./frames.js";
import { drawMessage } from "./plots.js";
import { mark, start, timings, urgent } from "./scheduler.js";
import { state } from "./state.js";
import { $, toast } from "./ui.js";
import { fleetRoute } from "./fleet_route.js";
import { wireAlarmStats } from "./panels/alarm_stats.js";
import { cue, refreshAlarms, renderAlarms, wireAlarms } from "./panels/alarms.js";
import { wireCompare } from "./panels/compare.js";
import { wireController } from "./panels/controller.js";
import { renderBode, renderModal, wireBode } from "./panels/bode.js";
import { renderTable } from "./panels/modes.js";
import { loadModels, renderHsv, renderModels, wireModels } from "./panels/models.js";
import { wireRecordings } from "./panels/recordings.js";
import { joinLive, loadRecordings, renderSession, wireSession } from "./panels/session.js";
import { loadHistory, renderTrend, seedFromHistory } from "./panels/trend.js";

/** What a reducer change asks of the page (frames.js says why each is asked). */
const EFFECTS = {
  renderSession: () => renderSession(),
  refreshAlarms: () => refreshAlarms(),
  toast: (e) => toast(e.text),
  seed: (e) => seedFromHistory(e.key),
  cue: () => cue(),
};

/** Carry out a reducer change: mark its panels, run its effects. */
function apply(c) {
  if (c.dirty.length) mark(...c.dirty);
  if (c.urgent.length) urgent(...c.urgent);
  for (const e of c.effects) EFFECTS[e.kind](e);
}

const onFrame = (frame) => apply(reduce(state, frame));

function wire() {
  wireSession(onFrame);
  wireAlarms(apply);
  wireAlarmStats();
  wireBode();
  wireModels();
  wireController();
  wireCompare();
  wireRecordings();
  $("#trend-view").addEventListener("change", async (ev) => {
    if (ev.target.value.startsWith("history")) await loadHistory();
    mark("trendFull");
    urgent("table");
  });
  // The root font grows with the window (wall displays): redraw the figures' text to match.
  let rootFont = getComputedStyle(document.documentElement).fontSize;
  window.addEventListener("resize", () => {
    const now = getComputedStyle(document.documentElement).fontSize;
    if (now === rootFont) return;
    rootFont = now;
    for (const id of ["#hsv-plot", "#modal-plot"]) delete $(id).dataset.drawn;
    mark("trendFull");
    urgent("table", "bode", "hsv", "modal"); // not after the throttling
  });
  window.setInterval(async () => {
    // Demo recordings and identified models appear in the background; keep the lists fresh.
    await loadModels();
    if (!state.session) await loadRecordings();
  }, 5000);
  window.setInterval(() => {
    if (state.session) refreshAlarms();
  }, 10000);
}

/** The demo's preparation (GET /api/health `demo`): a pill with its progress while it lasts. */
async function pollHealth() {
  let h;
  try {
    h = await api.health();
  } catch {
    return;
  }
  const demo = h.demo || null;
  const pill = $("#demo-state");
  const busy = demo && !["off", "ready", "done", "running", "failed"].includes(demo.state);
  pill.hidden = !busy && !(demo && demo.state === "failed");
  if (demo && !pill.hidden) {
    pill.textContent = demo.state === "failed" ? `demo failed: ${demo.detail || ""}` : `demo: ${demo.state} · ${Math.round(100 * (demo.progress || 0))} %`;
    pill.title = demo.detail || "";
  }
  if (busy) window.setTimeout(pollHealth, 3000);
  else if (state.demoWasBusy) await Promise.all([loadRecordings(), loadModels()]);
  state.demoWasBusy = Boolean(busy);
}

async function main() {
  const route = await fleetRoute(); // several suspensions: `/` is the fleet page
  if (route.redirected) return;
  wire();
  drawMessage($("#trend-plot"), "Start a session, then pick a mode in the table.");
  await Promise.all([loadModels(), pollHealth()]);
  await loadRecordings();
  // Open on the suspension's session (from the fleet), else on the demo's replay when it
  // runs, so the first look shows a live dashboard.
  if (route.error) toast(route.error);
  const demo = state.live.find((x) => x.id === (route.session ?? "demo"));
  if (demo && !state.session) {
    $("#source-select").value = `live:${demo.id}`;
    joinLive(demo.id);
  }
  start({ table: renderTable, session: renderSession, trend: renderTrend, alarms: renderAlarms, bode: renderBode, hsv: renderHsv, modal: renderModal, models: renderModels });
  // A read-only handle for operators' consoles and the end-to-end tests.
  window.modescope = {
    sessionId: () => state.session?.id ?? null,
    connection: () => state.connState,
    /** Session time of the latest sample of a mode row ("model:index"). */
    modeTime: (key) => state.modeRows.get(key)?.t ?? null,
    stats: () => JSON.parse(JSON.stringify({ ...timings(), ws: wsStats })),
  };
  document.body.dataset.ready = "1";
}

main();
