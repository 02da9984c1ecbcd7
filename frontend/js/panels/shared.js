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

/** A session being started or joined: its progress until the first estimates arrive. */
let progressTimer = null;
/** null, "opening" (the request is out) or "streaming" (shown, no estimate yet). */
let phase = null;

export function showProgress(words) {
  const pill = $("#session-progress");
  const t0 = performance.now();
  window.clearInterval(progressTimer);
  const tick = () => {
    const s = state.session;
    const secs = Math.floor((performance.now() - t0) / 1000);
    let text = words;
    if (s && phase === "streaming") {
      if (state.modeRows.size > 0 || !s.models.length || ["failed", "finished"].includes(s.state)) {
        endProgress();
        return;
      }
      text = `${s.joined ? "joined" : "started"}: waiting for the first estimates`;
    }
    pill.hidden = false;
    pill.textContent = `${text} · ${secs} s`;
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
  $("#modes-empty").textContent = "Start a session to see the observer's modes.";
}

/** The session asked for is shown: the progress now waits for its first estimates. */
export function progressShown() {
  if (phase) phase = "streaming";
}
