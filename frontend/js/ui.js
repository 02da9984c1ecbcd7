// Small helpers every panel uses: elements, numbers and times as an operator reads them,
// severity badges and the toast.

import { ApiError } from "./api.js";

export const $ = (sel) => document.querySelector(sel);

export function fmt(x, digits = 4) {
  if (x === null || x === undefined || !Number.isFinite(x)) return "–";
  return Number(x).toPrecision(digits);
}

export function fmtClock(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "--:--:--";
  const t = Math.max(0, Math.floor(s));
  const h = String(Math.floor(t / 3600)).padStart(2, "0");
  const m = String(Math.floor((t % 3600) / 60)).padStart(2, "0");
  const sec = String(t % 60).padStart(2, "0");
  return `${h}:${m}:${sec}`;
}

/** A recording's length as an operator reads it: "2 h 00 min", "15 min", "45 s". */
export function fmtDuration(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "";
  const t = Math.round(s);
  if (t >= 3600) return `${Math.floor(t / 3600)} h ${String(Math.round((t % 3600) / 60)).padStart(2, "0")} min`;
  if (t >= 60) return t % 60 ? `${Math.floor(t / 60)} min ${t % 60} s` : `${t / 60} min`;
  return `${t} s`;
}

/**
 * The time a warming-up window still needs, as the operator waits for it: `leftS` is session
 * (data) time, so a replay at 10x fills 120 s of window in 12 s of wall time; at the maximum
 * speed (0) only the data time is known.
 */
export function warmupLeft(leftS, speed) {
  if (leftS === null || leftS === undefined || !Number.isFinite(leftS)) return "";
  if (speed === 0) return `${Math.ceil(leftS)} s of data left`;
  if (speed && speed > 1) return `${Math.ceil(leftS / speed)} s left at ${speed}×`;
  return `${Math.ceil(leftS)} s left`;
}

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined && v !== false) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) e.append(c);
  return e;
}

let toastTimer = null;
export function toast(text) {
  const t = $("#toast");
  t.textContent = text;
  t.classList.add("show");
  window.clearTimeout(toastTimer);
  toastTimer = window.setTimeout(() => t.classList.remove("show"), 6000);
}

export function errorText(err) {
  return err instanceof ApiError ? err.detail : String(err && err.message ? err.message : err);
}

export function sevBadge(severity, { pending = false, unacked = false } = {}) {
  const cls = ["sev", `sev-${severity}`];
  if (pending) cls.push("pending");
  if (unacked) cls.push("unacked");
  return el("span", { class: cls.join(" "), text: severity === "NO_ALARM" ? "OK" : severity });
}

/** Names in a preferred order (the Virgo signal names), others after them by name. */
export const sortNames = (names, order) =>
  [...names].sort((a, b) => {
    const ia = order.indexOf(a);
    const ib = order.indexOf(b);
    return (ia < 0 ? 99 : ia) - (ib < 0 ? 99 : ib) || a.localeCompare(b);
  });

/**
 * Whether a figure already shows `what` (then it is not redrawn). The root font is part of
 * what is drawn: text sizes follow it (a wall display, or a first draw before the style
 * sheet applied).
 */
export function unchanged(plot, what) {
  const key = `${what}|${getComputedStyle(document.documentElement).fontSize}`;
  if (plot.dataset.drawn === key) return true;
  plot.dataset.drawn = key;
  return false;
}

/**
 * Make `nodes` the children of `parent`, in this order, without moving the child that holds
 * the focus (moving a node blurs what it holds): a list updated in place keeps the operator's
 * focus through every update, even when it is re-sorted around the focused row.
 */
export function reconcile(parent, nodes) {
  const want = new Set(nodes);
  for (const c of [...parent.children]) if (!want.has(c)) c.remove();
  const kids = parent.children;
  if (kids.length === nodes.length && nodes.every((n, i) => kids[i] === n)) return;
  const active = document.activeElement;
  const k = active && active !== document.body ? nodes.findIndex((n) => n.parentNode === parent && n.contains(active)) : -1;
  if (k < 0) {
    parent.append(...nodes);
    return;
  }
  const fixed = nodes[k];
  for (let i = 0; i < k; i++) parent.insertBefore(nodes[i], fixed);
  for (let i = k + 1; i < nodes.length; i++) parent.append(nodes[i]);
}

/** Enter on the element itself (not on a control inside it) runs `act`: rows that act on click. */
export function onEnter(act) {
  return (ev) => {
    if (ev.key === "Enter" && ev.target === ev.currentTarget) {
      ev.preventDefault();
      act();
    }
  };
}
