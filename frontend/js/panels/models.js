// The Models panel (list, upload, identification from recordings) and Fig. 4, the HSV panel,
// which shows the model in focus.

import { api, ApiError } from "../api.js";
import { color, drawHsv } from "../plots.js";
import { mark, urgent } from "../scheduler.js";
import { modelName, state } from "../state.js";
import { $, el, errorText, fmt, onEnter, reconcile, toast, unchanged } from "../ui.js";
import { kindOf, sizeRefusal, uploadLimit, wireDropZone } from "../uploads.js";

/** The model the HSV and Fig. 6 panels (and the models list highlight) show. */
export function focusOn(id) {
  const changed = state.focusModel !== id;
  state.focusModel = id;
  mark("hsv", "modal", "models");
  // A change of model is the operator's doing (or a new session's): show it at the next frame,
  // not after the panels' throttling periods, so the HSV, Fig. 6 and the list never disagree.
  if (changed) urgent("hsv", "modal", "bode");
  if (id) loadModelResponse(id);
}

/** Fetch a model's own Bode matrix and Fig. 6 once (they never change for a stored model). */
export async function loadModelResponse(id) {
  if (state.modelResp.has(id) || state.respLoading.has(id)) return;
  state.respLoading.add(id);
  try {
    state.modelResp.set(id, await api.modelResponse(id, { n: 120 }));
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) toast(`model response: ${errorText(err)}`);
  } finally {
    state.respLoading.delete(id);
  }
  if (state.focusModel === id || state.session?.models.includes(id)) urgent("bode", "modal");
}

export async function loadModels() {
  let list;
  try {
    list = await api.listModels();
  } catch (err) {
    toast(`models: ${errorText(err)}`);
    return;
  }
  const fresh = new Map(list.map((m) => [m.id, m]));
  for (const id of fresh.keys()) if (!state.models.has(id)) state.use.add(id);
  for (const id of [...state.use]) if (!fresh.has(id)) state.use.delete(id);
  state.models = fresh;
  if (!state.focusModel || !fresh.has(state.focusModel)) focusOn(list[0]?.id ?? null);
  mark("models", "hsv");
}

const tick = (x) => (x === undefined || x === null ? "–" : x ? "✓" : "✗");

/** model id -> its row {tr, use, cells}, kept across updates (the list is read every 5 s). */
const rows = new Map();
const emptyRow = el("tr", {}, el("td", { class: "l empty", colspan: "8", text: "no models yet: upload one or identify one" }));

function makeRow(id) {
  const show = () => focusOn(id);
  const use = el("input", {
    type: "checkbox",
    onclick: (ev) => ev.stopPropagation(),
    onchange: (ev) => {
      if (ev.target.checked) state.use.add(id);
      else state.use.delete(id);
    },
  });
  const del = el("button", {
    title: "Delete this model",
    "data-testid": "delete-model",
    onclick: (ev) => {
      ev.stopPropagation();
      deleteModel(id);
    },
    text: "×",
  });
  // What downloads here uploads again as it is (a round trip: issue 15).
  const save = el("a", {
    href: api.modelUrl(id),
    download: `model-${id}.json`,
    class: "save",
    "data-testid": "download-model",
    onclick: (ev) => ev.stopPropagation(),
    text: "⤓",
  });
  const cells = {};
  const tr = el("tr", { "data-model": id, tabindex: "0", onclick: show, onkeydown: onEnter(show) }, el("td", {}, use));
  for (const [name, cls] of [["name", "l name"], ["suspension", "l"], ["order", ""], ["modes", ""], ["observable", ""], ["stable", ""]]) {
    cells[name] = el("td", { class: cls });
    tr.append(cells[name]);
  }
  tr.append(el("td", { class: "acts" }, save, del));
  return { tr, use, del, save, cells };
}

export function renderModels() {
  for (const id of rows.keys()) if (!state.models.has(id)) rows.delete(id);
  const trs = [];
  for (const m of state.models.values()) {
    let row = rows.get(m.id);
    if (!row) {
      row = makeRow(m.id);
      rows.set(m.id, row);
    }
    const c = row.cells;
    row.tr.classList.toggle("selected", m.id === state.focusModel);
    row.use.checked = state.use.has(m.id);
    row.use.title = "observe the next session with this model";
    row.use.setAttribute("aria-label", `observe the next session with ${m.name}`);
    row.del.setAttribute("aria-label", `delete ${m.name}`);
    row.save.setAttribute("aria-label", `download ${m.name} (uploads again as it is)`);
    row.save.title = `Download ${m.name}: the document and its summary, which upload again as they are`;
    row.save.download = `${m.name.replace(/[^\w.-]+/g, "_") || m.id}.json`;
    c.name.textContent = m.name;
    c.name.title = `${m.name} (${m.id})`;
    c.suspension.textContent = m.suspension || "–";
    c.order.textContent = String(m.order ?? "–");
    c.modes.textContent = String(m.modes.length);
    c.modes.title = m.modes.map((d) => `${fmt(d.frequency_hz, 3)} Hz ζ=${fmt(d.damping_ratio, 2)}`).join("\n");
    c.observable.textContent = tick(m.observable);
    c.stable.textContent = tick(m.stable);
    trs.push(row.tr);
  }
  reconcile($("#model-list tbody"), trs.length ? trs : [emptyRow]);
}

async function deleteModel(id) {
  try {
    await api.deleteModel(id);
  } catch (err) {
    toast(`delete: ${errorText(err)}`);
  }
  await loadModels();
}

/** Why the model zone refuses a file before sending it (a recording, too large), or null. */
async function refusal(file) {
  const kind = kindOf(file.name);
  if (kind === "recording" || kind === "frame") return `${file.name} is a recording, not a model: drop it on the recordings zone below`;
  return sizeRefusal(file, await uploadLimit());
}

export async function uploadFiles(files) {
  const msg = $("#upload-msg");
  for (const file of files) {
    const no = await refusal(file);
    if (no) {
      msg.className = "msg error";
      msg.dataset.status = "";
      msg.textContent = no;
      continue;
    }
    msg.className = "msg";
    msg.textContent = `uploading ${file.name}…`;
    try {
      const m = await api.uploadModelFile(file);
      msg.className = "msg ok";
      msg.textContent = `${file.name}: model ${m.name} accepted, order ${m.order}, ${m.modes.length} modes`;
      focusOn(m.id);
      await loadModels();
    } catch (err) {
      msg.className = "msg error";
      msg.dataset.status = err instanceof ApiError ? String(err.status) : "";
      // The server's words, verbatim.
      msg.textContent = errorText(err);
    }
  }
}

export async function startIdentification() {
  const recs = [...$("#ident-recordings").selectedOptions].map((o) => o.value);
  const msg = $("#ident-msg");
  const say = (cls, text) => {
    msg.className = cls;
    msg.textContent = text;
  };
  if (!recs.length) {
    say("msg error", "Select one or more recordings.");
    return;
  }
  const orderText = $("#ident-order").value.trim();
  const order = orderText ? Number(orderText) : null;
  // the inputs in the order given (the model's, and Fig. 6's columns); none: the recording's
  const inputs = $("#ident-inputs").value.split(/[\s,]+/).filter(Boolean);
  const names = recs.map((id) => state.recordings.find((r) => r.id === id)?.name || id);
  const name = `N4SID ${order ? `order ${order}` : "auto order"} · ${names.join(" + ")}${inputs.length ? ` · ${inputs.join(", ")}` : ""}`;
  let job;
  try {
    job = await api.startIdentification(recs, order, name, inputs.length ? inputs : null);
  } catch (err) {
    say("msg error", errorText(err));
    return;
  }
  say("msg", `${job.state}…`);
  const btn = $("#ident-btn");
  btn.disabled = true;
  const poll = async () => {
    let s;
    try {
      s = await api.getIdentification(job.id);
    } catch (err) {
      say("msg error", errorText(err));
      btn.disabled = false;
      return;
    }
    $("#ident-progress").value = s.progress;
    if (s.state === "done") {
      btn.disabled = false;
      await loadModels();
      focusOn(s.model);
      const m = state.models.get(s.model);
      say("msg ok", m ? `done: ${m.name}, order ${m.order} (${m.order_reason || "chosen"}); its singular values: the HSV panel's identification view` : `done: model ${s.model}`);
      return;
    }
    if (s.state === "failed" || s.state === "cancelled") {
      say("msg error", s.error || s.state);
      btn.disabled = false;
      return;
    }
    msg.textContent = `${s.state} ${Math.round(100 * s.progress)} %`;
    window.setTimeout(poll, 500);
  };
  poll();
}

/** "hankel": the Hankel singular values of the compared models; "identification": the subspace ones. */
let hsvView = "hankel";

/** The models the HSV panel compares: the one in focus, then the session's others. */
function comparedModels() {
  const ids = state.focusModel ? [state.focusModel] : [];
  for (const id of state.session?.models || []) if (!ids.includes(id)) ids.push(id);
  return ids.filter((id) => state.models.has(id) || state.hsv.has(id));
}

/** A model's colour in the comparisons: its place in the models list, the same in every view. */
export function modelColor(id) {
  const i = [...state.models.keys()].indexOf(id);
  return color(Math.max(0, i));
}

/** A model's Hankel singular values: the session's frame, or the stored summary's. */
function hankelOf(id) {
  const live = state.hsv.get(id);
  return live?.values?.length ? live.values : state.models.get(id)?.hsv || [];
}

/**
 * Fig. 4, in two labelled views: the Hankel singular values of the model in focus and of the
 * session's other models, each in its colour (always these by default, whatever the model's
 * origin), or the identification's singular values the focused model's order was chosen from.
 */
export function renderHsv() {
  const plot = $("#hsv-plot");
  const id = state.focusModel;
  const m = id ? state.models.get(id) : null;
  const ident = Boolean(m?.singular_values?.length);
  const view = hsvView === "identification" && ident ? "identification" : "hankel";
  for (const b of document.querySelectorAll("#hsv-view button")) {
    const on = b.dataset.view === view;
    b.classList.toggle("on", on);
    b.setAttribute("aria-pressed", String(on));
    if (b.dataset.view === "identification") {
      b.disabled = !ident;
      b.title = ident ? "The subspace (N4SID) singular values the order was chosen from" : "Only for a model identified here: its subspace singular values";
    }
  }
  const ids = comparedModels();
  const key = `${view}|${ids.join(",")}|${ids.map((i) => hankelOf(i).length).join(",")}|${m?.order}|${state.models.size}`;
  if (unchanged(plot, key)) return;
  $("#hsv-name").textContent = view === "hankel" ? "Hankel singular values" : "Identification singular values";
  if (!ids.length) {
    drawHsv(plot, []);
    $("#hsv-title").textContent = "";
    return;
  }
  if (view === "identification") {
    drawHsv(plot, [{ name: modelName(state, id), values: m.singular_values, color: modelColor(id) }], { order: m.order, label: "index (subspace singular values)" });
    $("#hsv-title").textContent = `${modelName(state, id)} · N4SID, order ${m.order} chosen${m.order_reason ? `: ${m.order_reason}` : ""}`;
    return;
  }
  const series = ids.map((i) => ({ name: modelName(state, i), values: hankelOf(i), color: modelColor(i) }));
  drawHsv(plot, series, { label: "index (Hankel singular values)", ytitle: "Hankel singular value" });
  $("#hsv-title").textContent = ids.length === 1 ? `${modelName(state, id)} · order ${hankelOf(id).length}` : `${ids.length} models compared`;
}

/** Wire the model drop zone, its file input and the Identify button. */
export function wireModels() {
  wireDropZone($("#dropzone"), $("#model-file"), uploadFiles);
  // A file dropped outside the zones must not navigate away from the dashboard.
  window.addEventListener("dragover", (ev) => ev.preventDefault());
  window.addEventListener("drop", (ev) => ev.preventDefault());
  $("#ident-btn").addEventListener("click", startIdentification);
  for (const b of document.querySelectorAll("#hsv-view button")) {
    b.addEventListener("click", () => {
      hsvView = b.dataset.view;
      mark("hsv");
      urgent("hsv");
    });
  }
}
