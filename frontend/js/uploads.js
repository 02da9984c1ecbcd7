// What a dropped file is (a model, a recording, a frame file) and whether the server takes
// its size: both known before a byte is sent, so a wrong or too large file is refused at once.

import { api } from "./api.js";

export const MODEL_EXT = [".json", ".mat", ".npz"];
/** Frame files (GWF, HDF5) the server converts into an MCAP recording (they need a suspension). */
export const FRAME_EXT = [".gwf", ".h5", ".hdf5"];
export const RECORDING_EXT = [".mcap", ...FRAME_EXT];

/** The file's extension, lower case, with its dot ("" when it has none). */
export function extOf(name) {
  const m = /\.[^./\\]+$/.exec(String(name).toLowerCase());
  return m ? m[0] : "";
}

/** What a file name says the file is: "model", "recording", "frame" or null. */
export function kindOf(name) {
  const ext = extOf(name);
  if (MODEL_EXT.includes(ext)) return "model";
  if (FRAME_EXT.includes(ext)) return "frame";
  if (ext === ".mcap") return "recording";
  return null;
}

/** Bytes as an operator reads them: "812 kB", "3.4 MB". */
export function fmtBytes(n) {
  if (!Number.isFinite(n)) return "?";
  if (n >= 1e9) return `${(n / 1e9).toPrecision(3)} GB`;
  if (n >= 1e6) return `${(n / 1e6).toPrecision(3)} MB`;
  if (n >= 1e3) return `${(n / 1e3).toPrecision(3)} kB`;
  return `${n} B`;
}

let limit = null;

/** The server's upload limit (GET /api/health `max_upload_bytes`), read once; null if unknown. */
export async function uploadLimit() {
  if (limit === null) {
    try {
      const h = await api.health();
      limit = Number.isFinite(h.max_upload_bytes) ? h.max_upload_bytes : null;
    } catch {
      limit = null; // the server will say it itself (413)
    }
  }
  return limit;
}

/** The sentence refusing a file above the limit, or null when it may be sent. */
export function sizeRefusal(file, max) {
  if (max === null || file.size <= max) return null;
  return `${file.name} has ${fmtBytes(file.size)}, above this server's upload limit of ${fmtBytes(max)} (MODESCOPE_MAX_UPLOAD_BYTES): it was not sent`;
}

/**
 * Wire a drop zone and its file input: drag-over styling, a drop, Enter on the zone (which
 * opens the file picker) and a picked file all hand the files to `onFiles`.
 */
export function wireDropZone(zone, input, onFiles) {
  zone.addEventListener("dragover", (ev) => {
    ev.preventDefault();
    zone.classList.add("over");
  });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (ev) => {
    ev.preventDefault();
    zone.classList.remove("over");
    if (ev.dataTransfer && ev.dataTransfer.files.length) onFiles([...ev.dataTransfer.files]);
  });
  zone.addEventListener("keydown", (ev) => {
    if (ev.key === "Enter" && ev.target === zone) input.click();
  });
  input.addEventListener("change", (ev) => {
    onFiles([...ev.target.files]);
    ev.target.value = "";
  });
}
