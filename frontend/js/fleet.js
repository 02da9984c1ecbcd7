// The fleet page: one tile per suspension (GET /api/fleet, polled), each a link to that
// suspension's dashboard. Tiles are keyed by suspension and updated in place, so the focus
// stays on a tile across updates; a stale member says so in words and colour.

import { dashboardUrl, getFleet } from "./api_fleet.js";
import { el } from "./ui.js";

const POLL_MS = 2000;
const STATUS_WORDS = { alarm: "ALARM", drifting: "DRIFTING", ok: "OK", stale: "STALE", no_data: "NO DATA" };
const MODE_WORDS = { alarmed: "alarmed", drifting: "drifting", tracked: "tracked", warming_up: "warming up", untracked: "untracked" };

/** The page's own ?stale_after_s= (an operator's threshold), passed on to the server. */
function staleAfterParam() {
  const v = Number(new URLSearchParams(window.location.search).get("stale_after_s"));
  return Number.isFinite(v) && v > 0 ? v : null;
}

/** A duration in an operator's words: 0.4 s, 45 s, 12 min, 1 h 05 min. */
export function ageWords(s) {
  if (s === null) return "no sample yet";
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 120) return `${Math.round(s)} s`;
  if (s < 7200) return `${Math.round(s / 60)} min`;
  const m = Math.round(s / 60);
  return `${Math.floor(m / 60)} h ${String(m % 60).padStart(2, "0")} min`;
}

function line(label, value, testid) {
  return el("div", { class: "fleet-line" }, el("span", { class: "fleet-label", text: label }), el("span", { class: "fleet-value", "data-testid": testid, text: value }));
}

function modesText(m) {
  if (!m.modes.length) return m.primarySession ? "no mode estimate yet" : "no session";
  const order = ["alarmed", "drifting", "tracked", "warming_up", "untracked"];
  return order.filter((k) => m.modeCounts[k]).map((k) => `${m.modeCounts[k]} ${MODE_WORDS[k]}`).join(" · ");
}

function flaggedModes(m) {
  const bad = m.modes.filter((x) => x.state === "alarmed" || x.state === "drifting");
  if (!bad.length) return null;
  const items = bad.slice(0, 6).map((x) =>
    el("li", { class: `fleet-mode mode-${x.state}`, text: `mode ${x.index}${x.frequencyHz === null ? "" : ` ${x.frequencyHz.toPrecision(4)} Hz`}: ${MODE_WORDS[x.state]}${x.severity !== "NO_ALARM" ? ` ${x.severity}` : ""}` }),
  );
  if (bad.length > 6) items.push(el("li", { class: "fleet-mode", text: `and ${bad.length - 6} more` }));
  return el("ul", { class: "fleet-modes", "aria-label": "Modes drifting or in alarm" }, ...items);
}

function alarmsText(m) {
  const a = m.alarms;
  const n = a.MAJOR + a.MINOR + a.INVALID;
  const parts = n ? ["MAJOR", "MINOR", "INVALID"].filter((k) => a[k]).map((k) => `${a[k]} ${k}`) : ["none firing"];
  if (a.unacknowledged) parts.push(`${a.unacknowledged} unacknowledged`);
  return parts.join(" · ");
}

function observerText(m) {
  if (m.observerHealth === "unknown") return "unknown (no estimate yet)";
  const worst = m.observers.find((o) => !o.ok) || m.observers[0];
  const nis = worst && worst.nis !== null ? ` (NIS ${worst.nis.toFixed(2)} for ${worst.nisExpected})` : "";
  return `${m.observerHealth === "ok" ? "ok" : "poor"}${nis}`;
}

function sessionText(m) {
  const s = m.sessions.find((x) => x.id === m.primarySession);
  if (!s) return "none running";
  const more = m.sessions.length > 1 ? ` (+${m.sessions.length - 1} more)` : "";
  return `${s.kind === "live" ? "live" : "replay"} ${s.id}, ${s.state}${more}`;
}

/** The tile's content (the <a> stays, so a focused tile keeps its focus). */
function tileBody(m) {
  const word = STATUS_WORDS[m.status];
  const models = m.models.length ? m.models.map((x) => x.name).join(", ") : "none";
  const nodes = [
    el("div", { class: "fleet-head" }, el("h3", { class: "fleet-name", text: m.suspension }), el("span", { class: `fleet-status status-${m.status}`, "data-testid": "fleet-status", text: word })),
    el("p", { class: "fleet-text", "data-testid": "fleet-status-text", text: m.statusText }),
    line("modes", modesText(m), "fleet-modes"),
  ];
  const flagged = flaggedModes(m);
  if (flagged) nodes.push(flagged);
  nodes.push(
    line("alarms", alarmsText(m), "fleet-alarms"),
    line("observer", observerText(m), "fleet-observer"),
    line("data age", m.stale ? `${ageWords(m.dataAgeS)}: stale` : ageWords(m.dataAgeS), "fleet-age"),
    line("session", sessionText(m), "fleet-session"),
    line("models", models, "fleet-models"),
  );
  return nodes;
}

const tiles = new Map(); // suspension -> <li>

function render(fleet) {
  const list = document.querySelector("#fleet-tiles");
  const seen = new Set();
  fleet.members.forEach((m, i) => {
    seen.add(m.suspension);
    let li = tiles.get(m.suspension);
    if (!li) {
      const a = el("a", { class: "fleet-tile", "data-testid": "fleet-tile" });
      li = el("li", {}, a);
      tiles.set(m.suspension, li);
    }
    const a = li.firstChild;
    a.href = dashboardUrl(m);
    a.dataset.suspension = m.suspension;
    a.dataset.status = m.status;
    a.className = `fleet-tile status-${m.status}`;
    a.replaceChildren(...tileBody(m));
    if (list.children[i] !== li) list.insertBefore(li, list.children[i] || null);
  });
  for (const [name, li] of tiles) {
    if (!seen.has(name)) {
      li.remove();
      tiles.delete(name);
    }
  }
  document.querySelector("#fleet-empty").hidden = fleet.members.length > 0;
  const rule = fleet.staleAfterS === null ? "" : `data older than ${ageWords(fleet.staleAfterS)} is stale`;
  document.querySelector("#fleet-stale-rule").textContent = rule;
}

async function poll() {
  const status = document.querySelector("#fleet-updated");
  const error = document.querySelector("#fleet-error");
  try {
    const fleet = await getFleet({ staleAfterS: staleAfterParam() });
    render(fleet);
    error.hidden = true;
    status.textContent = `updated ${new Date().toLocaleTimeString()}`;
    status.className = "pill";
  } catch (err) {
    error.hidden = false;
    error.textContent = `The fleet could not be read: ${err.message || err}`;
    status.textContent = "not updated";
    status.className = "pill error";
  }
  document.body.dataset.ready = "1";
  window.setTimeout(poll, POLL_MS);
}

poll();
