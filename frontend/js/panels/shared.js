// Shared sessions made explicit (issue 15): what a session is called and whose it is, the
// question asked before changing a joined one (it changes for everyone watching it), and
// the progress of a session being started or joined until its first estimates arrive.

import { state } from "../state.js";
import { $ } from "../ui.js";

/** What a session is called in the sentences of the bar and the dialog. */
export function sessionName(s) {
  if (s.kind === "live" || s.state === "live") return `the live session of ${s.suspension || s.id.replace(/^live-/, "")}`;
  return s.id === "demo" ? "the demo's replay" : `replay ${s.id}`;
}

/** Whose session the controls act on, as the owner pill says it. */
export function ownerText(s) {
  if (!s) return "no session";
  if (!s.joined) return "your replay";
  if (s.kind === "live" || s.state === "live") return `shared: live ${s.suspension || s.id.replace(/^live-/, "")}`;
  return s.id === "demo" ? "shared: the demo" : "shared: joined replay";
}

/**
 * Ask before changing a joined session (it changes for everyone watching it); resolves
 * true to go ahead. One's own session is changed at once.
 */
export function confirmShared(what) {
  const s = state.session;
  if (!s || !s.joined) return Promise.resolve(true);
  const dlg = $("#shared-dialog");
  if (dlg.open) return Promise.resolve(false); // one question at a time
  $("#shared-dialog-title").textContent = `${sessionName(s)} is shared`.replace(/^./, (c) => c.toUpperCase());
  $("#shared-confirm").textContent = `${what} for everyone`;
  $("#shared-dialog-what").textContent =
    `You joined ${sessionName(s)}: everyone watching it sees what you change. ${what} for everyone? ` +
    "To replay at your own pace, pick a recording as the source and press Start.";
  return new Promise((resolve) => {
    dlg.addEventListener("close", () => resolve(dlg.returnValue === "ok"), { once: true });
    dlg.returnValue = "";
    dlg.showModal();
  });
}

/**
 * A session being started or joined: its progress until the first estimates arrive. While
 * the request is out the pill says what was asked and counts seconds; from the first
 * answer or status frame on it shows the server's start-up phase (worker, observers,
 * warm-up) in the server's words, with the share of the start done.
 */
let progressTimer = null;
/** null, "opening" (the request is out) or "streaming" (shown, the server tells the phase). */
let phase = null;

export function showProgress(words) {
  const pill = $("#session-progress");
  const t0 = performance.now();
  window.clearInterval(progressTimer);
  const tick = () => {
    const s = state.session;
    let text = `${words} · ${Math.floor((performance.now() - t0) / 1000)} s`;
    if (s && phase === "streaming") {
      const up = s.startup;
      if ((up && up.phase === "running") || !s.models.length || ["failed", "finished"].includes(s.state)) {
        endProgress();
        return;
      }
      // a server without start-up phases: the rows of the first frame end the wait
      if (!up && state.modeRows.size > 0) {
        endProgress();
        return;
      }
      const who = s.joined ? "joined" : "started";
      text = up ? `${who}: ${up.detail} · ${Math.round(100 * (up.fraction ?? 0))} %` : `${who}: waiting for the first estimates`;
      pill.dataset.phase = up ? up.phase : "";
    }
    pill.hidden = false;
    pill.textContent = text;
    $("#modes-empty").textContent = `${text}…`;
  };
  phase = "opening";
  tick();
  progressTimer = window.setInterval(tick, 250);
}

export function endProgress() {
  window.clearInterval(progressTimer);
  progressTimer = null;
  phase = null;
  $("#session-progress").hidden = true;
  $("#session-progress").dataset.phase = "";
  $("#modes-empty").textContent = "Start a session to see the observer's modes.";
}

/** The session asked for is shown: the progress now waits for its first estimates. */
export function progressShown() {
  if (phase) phase = "streaming";
}
