"""Dashboard responsiveness at 100x with every panel open: long tasks, frames per second, JS heap.

Run by hand (it takes about two minutes, plus the first start's demo build in a fresh data
directory)::

    .venv/bin/python bench/ui.py [--seconds 60] [--speed 100] [--wall] [--data-dir DIR]

It starts the real server (``modescope serve`` on a free loopback port), opens the dashboard
in Debian chromium through Playwright, pauses the demo's own looping replay, starts a replay
of the demo's ambient recording at ``--speed`` from the session bar with the demo model, and
samples the page every 5 s: main-thread long tasks (``PerformanceObserver('longtask')``, each
over 50 ms), frames drawn (``requestAnimationFrame`` count), the JS heap
(``performance.memory``), websocket frames and bytes and the frames the server dropped for this
tab; at the end the per-panel drawing costs from ``window.modescope.stats()``. Numbers only;
nothing here asserts a timing. The server and the browser it starts are stopped at the end.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--enable-precise-memory-info",
]

# Installed before the page's own scripts: long tasks and animation frames from the start.
PROBE = """
(() => {
  const probe = { longtasks: [], frames: 0 };
  window.__bench = probe;
  try {
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) probe.longtasks.push([e.startTime, e.duration]);
    }).observe({ type: "longtask", buffered: true });
  } catch (e) { probe.error = String(e); }
  const tick = () => { probe.frames += 1; requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
})();
"""

SAMPLE = """() => {
  const b = window.__bench;
  const m = performance.memory || {};
  const s = window.modescope ? window.modescope.stats() : {};
  return {
    now: performance.now(),
    frames: b.frames,
    longtasks: b.longtasks.length,
    longtask_ms: b.longtasks.reduce((a, x) => a + x[1], 0),
    longtask_max: b.longtasks.reduce((a, x) => Math.max(a, x[1]), 0),
    heap_mb: (m.usedJSHeapSize || 0) / 1e6,
    heap_total_mb: (m.totalJSHeapSize || 0) / 1e6,
    ws: s.ws || {},
    dropped: document.querySelector("[data-testid=dropped]").textContent,
    clock: Number(document.querySelector("[data-testid=clock]").dataset.position),
    error: b.error || null,
  };
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_ready(http: httpx.Client, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    """Wait for the demo: its recordings and its identified model."""
    t0 = time.monotonic()
    last = ""
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited with {proc.returncode}")
        try:
            demo = http.get("/api/health").json().get("demo") or {}
            models = http.get("/api/models").json()
            recs = http.get("/api/recordings").json()
        except (httpx.TransportError, ValueError):
            time.sleep(0.5)
            continue
        state = f"demo {demo.get('state')} {100 * (demo.get('progress') or 0):.0f} %"
        if state != last:
            print(f"  {time.monotonic() - t0:5.1f} s  {state}", flush=True)
            last = state
        if models and any(r["id"] == "demo-ambient" for r in recs):
            return
        time.sleep(1.0)
    raise SystemExit(f"the demo was not ready within {timeout_s:.0f} s")


def _rate(a: dict[str, Any], b: dict[str, Any], key: str) -> float:
    dt = (b["now"] - a["now"]) / 1000
    return (b[key] - a[key]) / dt if dt > 0 else float("nan")


def run(args: argparse.Namespace) -> None:
    """Start the server and the browser, replay, sample, print, stop both."""
    data_dir = Path(args.data_dir or tempfile.mkdtemp(prefix="modescope-ui-bench-"))
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    log = (data_dir.parent / f"ui-bench-{port}.log").open("wb")
    cmd = [str(ROOT / ".venv" / "bin" / "modescope"), "serve", "--port", str(port)]
    cmd += ["--data-dir", str(data_dir)]
    print(f"server: {' '.join(cmd)} (log {log.name})", flush=True)
    env = {k: v for k, v in os.environ.items() if k != "MODESCOPE_TOKEN"}
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    http = httpx.Client(base_url=base, timeout=30.0)
    try:
        _wait_ready(http, proc, args.ready_timeout)
        # Only this bench's replay runs: the demo's own loop is paused.
        if http.get("/api/sessions/demo").status_code == 200:
            http.post("/api/sessions/demo/control", json={"action": "pause"})
        size = {"width": 2560, "height": 1440} if args.wall else {"width": 1280, "height": 800}
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                _measure(browser, base, size, args)
            finally:
                browser.close()
    finally:
        http.close()
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()
        if not args.data_dir:
            shutil.rmtree(data_dir, ignore_errors=True)


def _measure(browser: Any, base: str, size: dict[str, int], args: argparse.Namespace) -> None:
    ctx = browser.new_context(viewport=size)
    ctx.add_init_script(PROBE)
    page = ctx.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"uncaught: {e}"))
    page.goto(base + "/?suspension=WE")  # the demo has two suspensions: / is the fleet
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(
        "[data-testid=source-select] option[value='demo-ambient']", state="attached"
    )
    page.select_option("[data-testid=source-select]", "demo-ambient")
    page.select_option("[data-testid=speed-select]", str(args.speed))
    page.click("[data-testid=start]")
    page.wait_for_selector("[data-testid=connection]:text('connected')")
    # Every panel open and drawing: a tracked mode's trend, Fig. 6 with it in bold.
    page.wait_for_selector("[data-testid=mode-table] tr[data-mode]", timeout=60_000)
    page.click("[data-testid=mode-table] tr[data-mode]:nth-child(5)")
    samples = [page.evaluate(SAMPLE)]
    print(f"\nreplay of demo-ambient at {args.speed}x, {size['width']}x{size['height']}:")
    print("   t/s  fps  longtasks  lt-ms/s  heap MB  ws frames/s  ws MB/s  session s  dropped")
    t_end = time.monotonic() + args.seconds
    while time.monotonic() < t_end:
        time.sleep(5.0)
        s = page.evaluate(SAMPLE)
        a = samples[-1]
        print(
            f"{(s['now'] - samples[0]['now']) / 1000:6.0f} {_rate(a, s, 'frames'):4.0f}"
            f" {s['longtasks'] - a['longtasks']:10d} {_rate(a, s, 'longtask_ms'):8.0f}"
            f" {s['heap_mb']:8.1f} {_frames_rate(a, s):12.0f} {_bytes_rate(a, s):8.2f}"
            f" {s['clock']:10.0f}  {s['dropped']}",
            flush=True,
        )
        samples.append(s)
    first, last = samples[0], samples[-1]
    wall = (last["now"] - first["now"]) / 1000
    fps = [_rate(a, b, "frames") for a, b in itertools.pairwise(samples)]
    n_lt = last["longtasks"] - first["longtasks"]
    lt_ms = last["longtask_ms"] - first["longtask_ms"]
    heaps = [s["heap_mb"] for s in samples]
    print("\nsummary")
    print(f"  wall time                 {wall:8.1f} s")
    print(
        f"  session time advanced     {last['clock'] - first['clock']:8.0f} s "
        f"({(last['clock'] - first['clock']) / wall:.0f}x)"
    )
    print(f"  frames per second         {statistics.mean(fps):8.1f} mean, {min(fps):.1f} min")
    print(
        f"  long tasks                {n_lt:8d} ({n_lt / wall:.2f}/s), {lt_ms:.0f} ms "
        f"= {100 * lt_ms / 1000 / wall:.1f} % of the wall time"
    )
    print(
        f"  JS heap                   {heaps[0]:8.1f} MB at start, {heaps[-1]:.1f} at end, "
        f"{max(heaps):.1f} max"
    )
    print(
        f"  websocket                 {_frames_rate(first, last):8.0f} frames/s, "
        f"{_bytes_rate(first, last):.2f} MB/s, {last['dropped']}"
    )
    # The longest tasks of the measured interval, and what the page did before it (loading
    # Plotly, the first draws) for comparison.
    tasks = page.evaluate("() => window.__bench.longtasks")
    during = sorted((d for t0, d in tasks if t0 >= first["now"]), reverse=True)
    before = [d for t0, d in tasks if t0 < first["now"]]
    print(f"  longest during the replay {', '.join(f'{d:.0f}' for d in during[:5])} ms")
    print(
        f"  before it (page load)     {len(before)} long tasks, {sum(before):.0f} ms, "
        f"longest {max(before, default=0):.0f} ms"
    )
    stats = page.evaluate("() => window.modescope.stats()")
    print("  panel costs (ms: mean / max over n draws)")
    for name, st in stats.items():
        if name == "ws" or not st.get("n"):
            continue
        print(f"    {name:8s} {st['ms'] / st['n']:7.1f} / {st['max']:6.1f}   n={st['n']}")
    if last.get("error"):
        print(f"  (longtask observer: {last['error']})")
    print(f"  console errors            {len(errors)}" + (f": {errors[:3]}" if errors else ""))
    print(
        json.dumps(
            {
                "fps_mean": statistics.mean(fps),
                "longtasks": n_lt,
                "longtask_ms": lt_ms,
                "heap_mb_max": max(heaps),
                "wall_s": wall,
            }
        )
    )
    ctx.close()


def _frames_rate(a: dict[str, Any], b: dict[str, Any]) -> float:
    dt = (b["now"] - a["now"]) / 1000
    return (b["ws"].get("frames", 0) - a["ws"].get("frames", 0)) / dt if dt > 0 else float("nan")


def _bytes_rate(a: dict[str, Any], b: dict[str, Any]) -> float:
    dt = (b["now"] - a["now"]) / 1000
    return (
        (b["ws"].get("bytes", 0) - a["ws"].get("bytes", 0)) / dt / 1e6 if dt > 0 else float("nan")
    )


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and run the bench."""
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--seconds", type=float, default=60.0, help="measured wall time (60)")
    p.add_argument("--speed", type=int, default=100, help="replay speed (100)")
    p.add_argument("--wall", action="store_true", help="a 2560x1440 wall display")
    p.add_argument("--data-dir", help="reuse a data directory (a fresh one builds the demo)")
    p.add_argument("--ready-timeout", type=float, default=600.0, help="demo build limit, s")
    run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
