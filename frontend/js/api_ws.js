// The session's websocket (GET /ws/sessions/{id}): frames decoded by api.js's decodeFrame
// (the pinned schema), sequence gaps counted, reconnection with back-off until closed. Split
// from api.js, which re-exports it; this module knows no REST URL.

import { authToken, decodeFrame } from "./api.js";

const REFUSED = new Set([4401, 4404]);

/** Websocket frames received, bytes, frames refused (not of the schema), ms spent on them. */
export const stats = { frames: 0, bytes: 0, refused: 0, ms: 0 };

/**
 * Open the session's websocket; reconnects with back-off until `close()`.
 * onFrame receives decoded frames with `gaps` (sequence numbers missed on this connection);
 * onState receives "connecting" | "open" | "closed".
 */
export function connectSession(id, { onFrame, onState }) {
  let ws = null;
  let closed = false;
  let delay = 500;
  let timer = null;
  let lastSeq = null;
  let gaps = 0;
  const receive = (ev) => {
    if (closed) return; // a frame of the previous session, still in flight
    const t0 = performance.now();
    let frame;
    try {
      frame = decodeFrame(JSON.parse(ev.data));
    } catch (err) {
      stats.refused += 1;
      console.warn("refused a websocket frame:", err.message);
      return;
    }
    stats.frames += 1;
    stats.bytes += ev.data.length;
    if (lastSeq !== null && frame.seq > lastSeq + 1) gaps += frame.seq - lastSeq - 1;
    // after a `dropped` frame the newest rows come again at its seq: never go back
    lastSeq = lastSeq === null ? frame.seq : Math.max(lastSeq, frame.seq);
    frame.gaps = gaps;
    onFrame(frame);
    stats.ms += performance.now() - t0;
  };
  const open = () => {
    if (closed) return;
    onState("connecting");
    const proto = window.location.protocol === "https:" ? "wss:" : "ws:";
    const token = authToken();
    const q = token ? `?token=${encodeURIComponent(token)}` : "";
    ws = new WebSocket(`${proto}//${window.location.host}/ws/sessions/${encodeURIComponent(id)}${q}`);
    ws.onopen = () => {
      delay = 500;
      onState("open");
    };
    ws.onmessage = receive;
    ws.onclose = (ev) => {
      ws = null;
      if (closed) return;
      // The server's final refusals (server/routes/ws.py): no such session (4404), a token
      // refused (4401). Retrying would not change the answer; anything else is retried.
      if (REFUSED.has(ev.code)) {
        onState("closed");
        return;
      }
      onState("connecting");
      timer = window.setTimeout(open, delay);
      delay = Math.min(delay * 2, 8000);
    };
  };
  open();
  return {
    close() {
      closed = true;
      if (timer) window.clearTimeout(timer);
      if (ws) ws.close();
      onState("closed");
    },
  };
}
