// The recordings drop zone of the Models panel: an .mcap recording, or a frame file (.gwf,
// .h5, .hdf5) the server converts into one, uploaded to POST /api/recordings after its kind
// and size were checked here; the new recording joins the source and identification lists.

import { api, ApiError } from "../api.js";
import { $, errorText } from "../ui.js";
import { kindOf, sizeRefusal, uploadLimit, wireDropZone } from "../uploads.js";
import { loadRecordings } from "./session.js";

function say(cls, text, status = "") {
  const msg = $("#rec-msg");
  msg.className = cls;
  msg.dataset.status = status;
  msg.textContent = text;
}

async function uploadOne(file) {
  const kind = kindOf(file.name);
  if (kind === "model") {
    say("msg error", `${file.name} is a model file: drop it on the model zone above`);
    return;
  }
  if (kind !== "recording" && kind !== "frame") {
    say("msg error", `${file.name} is not a recording: drop an .mcap file, or a frame file (.gwf, .h5, .hdf5)`);
    return;
  }
  const suspension = $("#rec-suspension").value.trim();
  if (kind === "frame" && !suspension) {
    say("msg error", `${file.name} is a frame file: type its suspension (e.g. WE) beside the zone, then drop it again`);
    $("#rec-suspension").focus();
    return;
  }
  const tooBig = sizeRefusal(file, await uploadLimit());
  if (tooBig) {
    say("msg error", tooBig, "413");
    return;
  }
  say("msg", `uploading ${file.name}…`);
  try {
    const rec = await api.uploadRecordingFile(file, { suspension: kind === "frame" ? suspension : null });
    await loadRecordings();
    // What was just uploaded is what comes next: to identify, or to replay.
    for (const o of $("#ident-recordings").options) if (o.value === rec.id) o.selected = true;
    const src = $("#source-select");
    if (!src.value.startsWith("live:") && [...src.options].some((o) => o.value === rec.id)) src.value = rec.id;
    const dur = rec.duration_s ? `, ${Math.round(rec.duration_s)} s` : "";
    say("msg ok", `${file.name}: recording ${rec.name} added (${rec.suspension || "no suspension"}${dur})`);
  } catch (err) {
    // The server's words, verbatim.
    say("msg error", errorText(err), err instanceof ApiError ? String(err.status) : "");
  }
}

export async function uploadRecordings(files) {
  for (const file of files) await uploadOne(file);
}

export function wireRecordings() {
  wireDropZone($("#rec-dropzone"), $("#rec-file"), uploadRecordings);
}
