// The acknowledge / shelve dialog: who (remembered in this browser), why, and for a shelve how
// long (presets or any duration), stating when it ends on the wall clock and, for a replay,
// where the replay will be then.

import { api } from "../api.js";
import { state } from "../state.js";
import { $, el, errorText, fmtClock, fmtDuration } from "../ui.js";
import { TAGS, alarmTags, alarmText, utcText } from "./alarm_view.js";

/** The longest shelve the server takes (schemas.ShelveRequest): 7 days. */
const MAX_SHELVE_S = 7 * 86400;
const AUTHOR_KEY = "modescope.operator";

const dialog = { alarm: null, action: "ack", done: null };

function rememberedAuthor() {
  try {
    return window.localStorage.getItem(AUTHOR_KEY) || "";
  } catch {
    return "";
  }
}

function remember(author) {
  try {
    window.localStorage.setItem(AUTHOR_KEY, author);
  } catch {
    /* no storage: asked again next time */
  }
}

/** The shelve's duration in seconds from the amount and unit fields (NaN when unreadable). */
function shelveSeconds() {
  return Number($("#shelve-amount").value) * Number($("#shelve-unit").value);
}

/** When the shelve would end, on the wall clock and, for a replay, in session time. */
function shelveUntilText(duration_s) {
  if (!(duration_s > 0)) return "Enter how long to shelve it.";
  if (duration_s > MAX_SHELVE_S) return "At most 7 days.";
  const wall = `until ${utcText(new Date(Date.now() + duration_s * 1000).toISOString())} (${fmtDuration(duration_s)} of wall-clock time)`;
  const s = state.session;
  if (!s || s.kind !== "replay") return wall;
  if (!s.speed) return `${wall}; the replay runs as fast as it can, so no replay time is promised`;
  const end = (s.position_s ?? 0) + duration_s * s.speed;
  if (s.duration_s !== null && end > s.duration_s) return `${wall}; at ${s.speed}× that is past the recording's end (${fmtClock(s.duration_s)})`;
  return `${wall}; at ${s.speed}× the replay will be at ${fmtClock(end)}`;
}

function updateUntil() {
  $("#shelve-until").textContent = shelveUntilText(shelveSeconds());
}

/** Open the dialog for alarm `a`; `done` runs after the server took the operator's word. */
export function openAlarmDialog(a, action, done) {
  Object.assign(dialog, { alarm: a, action, done });
  $("#alarm-dialog-title").textContent = action === "ack" ? "Acknowledge alarm" : "Shelve alarm";
  // what it is, then its chattering latch and episodes, each with what it means
  const tags = alarmTags(a).map((t) => el("span", { class: "tag-line" }, t, ` ${TAGS[t.dataset.tag].help.replace(/^\w+: /, "— ")}`));
  $("#alarm-dialog-what").replaceChildren(alarmText(a, { model: true, message: true }), ...tags);
  $("#shelve-fields").hidden = action !== "shelve";
  $("#alarm-reason").placeholder = action === "shelve" ? "required: why is it shelved?" : "why (stored with the alarm)";
  $("#alarm-reason").value = "";
  $("#alarm-author").value = rememberedAuthor();
  $("#alarm-dialog-error").textContent = "";
  updateUntil();
  $("#alarm-dialog").showModal();
  ($("#alarm-author").value ? $("#alarm-reason") : $("#alarm-author")).focus();
}

async function confirm(ev) {
  ev.preventDefault();
  const a = dialog.alarm;
  if (!a || !state.session) return;
  const author = $("#alarm-author").value.trim();
  const reason = $("#alarm-reason").value.trim();
  const error = $("#alarm-dialog-error");
  if (!author) {
    error.textContent = "Say who you are: your name is stored with the alarm.";
    $("#alarm-author").focus();
    return;
  }
  const duration_s = shelveSeconds();
  if (dialog.action === "shelve") {
    if (!reason) {
      error.textContent = "Shelving needs a reason.";
      $("#alarm-reason").focus();
      return;
    }
    if (!(duration_s > 0 && duration_s <= MAX_SHELVE_S)) {
      error.textContent = "Shelve for more than nothing and at most 7 days.";
      $("#shelve-amount").focus();
      return;
    }
  }
  try {
    if (dialog.action === "ack") await api.ack(state.session.id, a.id, { author, reason });
    else await api.shelve(state.session.id, a.id, { author, reason, duration_s });
  } catch (err) {
    error.textContent = errorText(err);
    return;
  }
  remember(author);
  $("#alarm-dialog").close();
  if (dialog.done) await dialog.done();
}

export function wireAlarmDialog() {
  $("#alarm-form").addEventListener("submit", confirm);
  $("#alarm-cancel").addEventListener("click", () => $("#alarm-dialog").close());
  for (const b of document.querySelectorAll("#shelve-presets button")) {
    b.addEventListener("click", () => {
      const s = Number(b.dataset.s);
      const unit = s % 86400 === 0 ? 86400 : s % 3600 === 0 ? 3600 : 60;
      $("#shelve-amount").value = String(s / unit);
      $("#shelve-unit").value = String(unit);
      updateUntil();
    });
  }
  $("#shelve-amount").addEventListener("input", updateUntil);
  $("#shelve-unit").addEventListener("change", updateUntil);
}
