"""``cosim serve`` measured in the browser: slider move to updated plots, and start-up.

Run from the repository root (needs the ``web`` extra, playwright and /usr/bin/chromium)::

    python benchmarks/serve.py [--moves 50]

1. **Slider move to updated plots** (servo_step: 1 s at 1 kHz, target p95 <= 100 ms;
   arm_quintic: 8 s at 1 kHz, six joints, target p95 <= 300 ms): a gain slider is moved
   ``--moves`` times; each latency is from the slider's input event to the page having
   drawn every plot of the completed run of that value (``performance.now()`` in the
   page). Printed beside it: the server-side run time (stepping, and the set-up of the
   Run) and the bytes of the final traces frame.
2. **Start-up**: ``cosim serve`` started as a process until the page's first plot is
   painted, browser already running (a warm start: numba's caches, the compiled loop and
   the browser's cache of plotly.min.js are warm; the first start is printed too).

Servers bind 127.0.0.1 on a free port and are stopped at the end.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.serve.app import ServeConfig, Server, free_port  # noqa: E402

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip

MOVE = """async ([id, pos]) => {
  const t0 = performance.now();
  const g0 = cosim.gen;
  const s = document.getElementById(id);
  s.value = pos;
  s.dispatchEvent(new Event("input"));
  await new Promise((done) => {
    const poll = () => {
      const p = cosim.progress;
      if (cosim.gen > g0 && cosim.drawnGen === cosim.gen && p && p.gen === cosim.gen &&
          !p.playing && p.k === p.n && cosim.drawnK === p.k && !cosim.inflight && !cosim.pending)
        done();
      else setTimeout(poll, 0);
    };
    poll();
  });
  return [cosim.lastDraw - t0, cosim.progress.compute_s, cosim.progress.setup_s,
          cosim.frames.live.bytes, cosim.drawMs];
}"""


def p95(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=20, method="inclusive")[-1]


def wait(page, js: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not page.evaluate(f"() => {{ try {{ return {js}; }} catch (e) {{ return false; }} }}"):
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {js}")
        time.sleep(0.02)


def slider_moves(browser, root: Path, moves: int) -> list[tuple]:
    srv = Server(ServeConfig(port=free_port(), root=root)).start()
    rows = []
    try:
        ctx = browser.new_context(viewport={"width": 1500, "height": 1000})
        for name, slider, target in (("servo_step", "slider-pid.kp", 0.100),
                                     ("arm_quintic", "slider-pid.kp-1", 0.300)):  # fmt: skip
            page = ctx.new_page()
            page.goto(f"http://127.0.0.1:{srv.config.port}/?diagram={name}.toml", timeout=120_000)
            wait(page, "cosim.drawnGen >= 1 && !cosim.progress.playing")
            page.locator("#block-pid").click()
            for pos in (480, 520):  # warm: the loop of this structure loaded
                page.evaluate(MOVE, [slider, pos])
            samples = [page.evaluate(MOVE, [slider, 400 + (i * 37) % 200]) for i in range(moves)]
            lat = [s[0] / 1e3 for s in samples]
            run = [s[1] for s in samples]
            setup = [s[2] for s in samples]
            size = [s[3] for s in samples]
            draw = [s[4] / 1e3 for s in samples]
            rows.append((name, statistics.median(lat), p95(lat), target,
                         statistics.median(run), statistics.median(setup),
                         statistics.median(size), statistics.median(draw)))  # fmt: skip
            page.close()
        ctx.close()
    finally:
        srv.stop()
    return rows


def startup(browser, root: Path) -> list[float]:
    """Seconds from starting ``cosim serve`` to the page's first plot painted."""
    out = []
    ctx = browser.new_context()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for _ in range(3):
        port = free_port()
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "cosim", "serve", "--root", str(root), "--port", str(port)],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
        )  # fmt: skip
        try:
            proc.stdout.readline()  # the URL: uvicorn binds right after
            page = ctx.new_page()
            for _ in range(200):
                try:
                    page.goto(f"http://127.0.0.1:{port}/?diagram=servo_step.toml", timeout=60_000)
                    break
                except Exception:
                    time.sleep(0.02)
            wait(page, "cosim.drawnGen >= 1")
            out.append(time.perf_counter() - t0)
            page.close()
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    ctx.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=50)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="cosim-bench-serve-") as tmp:
        root = Path(tmp) / "diagrams"
        root.mkdir()
        shutil.copytree(ROOT / "models" / "arms", Path(tmp) / "arms")
        for name in ("servo_step.toml", "arm_quintic.toml"):
            shutil.copy(ROOT / "models" / "diagrams" / name, root / name)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                        args=ARGS)  # fmt: skip
            rows = slider_moves(browser, root, args.moves)
            starts = startup(browser, root)
            browser.close()
    print(f"slider move to updated plots, {args.moves} moves (ms; run = server-side stepping)")
    print(f"{'diagram':12} {'median':>8} {'p95':>8} {'target':>7} {'run':>7} {'setup':>7} "
          f"{'draw':>7} {'frame':>9}")  # fmt: skip
    for name, med, q95, target, run, setup, size, draw in rows:
        ok = "ok" if q95 <= target else "MISSED"
        print(f"{name:12} {1e3 * med:8.1f} {1e3 * q95:8.1f} {1e3 * target:7.0f} "
              f"{1e3 * run:7.1f} {1e3 * setup:7.1f} {1e3 * draw:7.1f} {size / 1024:7.1f} kB"
              f"  {ok}")  # fmt: skip
    print(f"load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(
        f"cosim serve to first plot painted: first {starts[0]:.2f} s, warm "
        f"{statistics.median(starts[1:]):.2f} s (target <= 3 s)"
    )


if __name__ == "__main__":
    main()
