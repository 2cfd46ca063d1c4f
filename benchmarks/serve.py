"""``cosim serve`` measured in the browser: slider move to updated plots, and start-up.

Run from the repository root (needs the ``web`` extra, playwright and /usr/bin/chromium)::

    python benchmarks/serve.py [--moves 50] [--baseline /path/to/another/checkout]

For this tree (and, with ``--baseline``, another checkout in the same run, for a ratio on
the same machine and load), ``cosim serve`` is started as a process (``PYTHONPATH`` the
tree) and driven by headless Chromium:

1. **Start-up** (target <= 3 s): from starting the process to the page's diagram painted
   (the page's performance mark, else the first poll that sees the diagram's blocks) and to
   its first plot drawn; three starts, the first printed apart (the browser's cache then
   has plotly.min.js: the others are warm starts; numba's caches are warm throughout).
2. **Slider move to updated plots** (servo_step: 1 s at 1 kHz, target p95 <= 100 ms;
   arm_quintic: 8 s at 1 kHz, six joints, target p95 <= 300 ms): a gain slider is moved
   ``--moves`` times; each latency is from the slider's input event to the page having
   drawn every plot on screen with the completed run of that value (``performance.now()``
   in the page; the viewport is 1500 x 1000 px, the page as it opens: an arm's tracking
   tab). Plots off screen (another tab, below the fold, a closed group) are not drawn by
   a move: they are marked stale and drawn when they come into view, so the user never
   sees an old run in them; "plots" is how many the final draw drew. Beside it: the
   server-side run time (stepping; and the Run's set-up), the bytes of the final traces
   frame and of everything received per move, the page's draw time, and the CPU time
   per move of the server process and of the browser (user + sys).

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

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
TARGETS = {"servo_step": ("slider-pid.kp", 0.100), "arm_quintic": ("slider-pid.kp-1", 0.300)}

MOVE = """async ([id, pos]) => {
  const t0 = performance.now();
  const g0 = cosim.gen, b0 = cosim.bytes;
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
          cosim.frames.live.bytes, cosim.drawMs, cosim.bytes - b0, cosim.drawnPlots ?? null];
}"""
# the page's moments as epoch seconds: its marks when it has them, else now
PAINTED = """() => {
  const blocks = document.querySelectorAll('#diagram .block').length > 0;
  const m = (window.cosim && cosim.marks) || {};
  const at = (v) => (performance.timeOrigin + (v === undefined ? performance.now() : v)) / 1e3;
  return [blocks ? at(m.diagram) : null,
          window.cosim && cosim.drawnGen >= 1 ? at(m["first-plot"]) : null];
}"""


def p95(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=20, method="inclusive")[-1]


def wait(page, js: str, timeout: float = 180.0) -> None:
    deadline = time.monotonic() + timeout
    while not page.evaluate(f"() => {{ try {{ return {js}; }} catch (e) {{ return false; }} }}"):
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {js}")
        time.sleep(0.02)


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of the processes ``pids`` (and their reaped children)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += sum(int(f) for f in fields[11:15]) / tick  # utime stime cutime cstime
    return total


def descendants(pid: int) -> list[int]:
    """Every live process under ``pid`` (the browser's processes under this one)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Serve:
    """``cosim serve --root ROOT`` of ``tree`` as a process."""

    def __init__(self, tree: Path, root: Path):
        self.port = free_port()
        env = dict(os.environ, PYTHONPATH=str(tree))
        self.started = time.time()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cosim", "serve", "--root", str(root), "--port",
             str(self.port)],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=tree,
        )  # fmt: skip

    def url(self, name: str) -> str:
        return f"http://127.0.0.1:{self.port}/?diagram={name}.toml"

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)


def start_up(ctx, tree: Path, root: Path) -> tuple[float, float, Serve]:
    """(seconds to the diagram painted, to the first plot drawn, the running server)."""
    srv = Serve(tree, root)
    srv.proc.stdout.readline()  # the URL: uvicorn binds right after
    page = ctx.new_page()
    for _ in range(500):
        try:
            page.goto(srv.url("servo_step"), timeout=60_000)
            break
        except Exception:
            time.sleep(0.02)
    deadline = time.monotonic() + 180
    painted = plotted = None
    while plotted is None:
        if time.monotonic() > deadline:
            raise SystemExit("the page did not draw its first plot")
        a, b = page.evaluate(PAINTED)
        painted = painted or a
        plotted = b
        time.sleep(0.01)
    page.close()
    return painted - srv.started, plotted - srv.started, srv


def slider_moves(ctx, srv: Serve, moves: int) -> dict[str, tuple]:
    rows = {}
    for name, (slider, target) in TARGETS.items():
        page = ctx.new_page()
        page.goto(srv.url(name), timeout=120_000)
        wait(page, "cosim.drawnGen >= 1 && !cosim.progress.playing")
        page.locator("#block-pid").click()
        for pos in (480, 520):  # warm: the loop of this structure loaded
            page.evaluate(MOVE, [slider, pos])
        browser_pids = descendants(os.getpid())  # the page's renderer process included
        cpu_srv, cpu_all = cpu_seconds([srv.proc.pid]), cpu_seconds(browser_pids)
        samples = [page.evaluate(MOVE, [slider, 400 + (i * 37) % 200]) for i in range(moves)]
        cpu_srv = (cpu_seconds([srv.proc.pid]) - cpu_srv) / moves
        cpu_browser = (cpu_seconds(browser_pids) - cpu_all) / moves - cpu_srv
        lat = [s[0] / 1e3 for s in samples]
        rows[name] = (
            statistics.median(lat), p95(lat), target,
            statistics.median(s[1] for s in samples), statistics.median(s[2] for s in samples),
            statistics.median(s[4] / 1e3 for s in samples),
            statistics.median(s[3] for s in samples), statistics.median(s[5] for s in samples),
            cpu_srv, cpu_browser,
            statistics.median(-1 if s[6] is None else s[6] for s in samples),
        )  # fmt: skip
        page.close()
    return rows


def measure(browser, tree: Path, root: Path, moves: int) -> tuple[list, dict]:
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000})
    starts, srv = [], None
    try:
        for _ in range(3):
            if srv is not None:
                srv.stop()
            painted, plotted, srv = start_up(ctx, tree, root)
            starts.append((painted, plotted))
        rows = slider_moves(ctx, srv, moves)
    finally:
        if srv is not None:
            srv.stop()
        ctx.close()
    return starts, rows


def report(label: str, starts: list, rows: dict, moves: int) -> None:
    print(f"\n== {label}")
    print(f"cosim serve to the diagram painted: first {starts[0][0]:.2f} s, warm "
          f"{statistics.median(s[0] for s in starts[1:]):.2f} s (target <= 3 s); to the first "
          f"plot drawn: first {starts[0][1]:.2f} s, warm "
          f"{statistics.median(s[1] for s in starts[1:]):.2f} s")  # fmt: skip
    print(f"slider move to updated plots, {moves} moves (ms; run = server-side stepping, "
          "setup = the Run's; cpu per move)")  # fmt: skip
    print(f"{'diagram':12} {'median':>7} {'p95':>7} {'target':>6} {'run':>6} {'setup':>6} "
          f"{'draw':>6} {'plots':>5} {'frame':>9} {'per move':>9} {'cpu srv':>8} "
          f"{'cpu page':>8}")  # fmt: skip
    for name, r in rows.items():
        med, q95, target, run, setup, draw, frame, total, cpu_srv, cpu_page, plots = r
        shown = "?" if plots < 0 else f"{plots:.0f}"  # a tree whose page does not count them
        ok = "ok" if q95 <= target else "MISSED"
        print(f"{name:12} {1e3 * med:7.1f} {1e3 * q95:7.1f} {1e3 * target:6.0f} "
              f"{1e3 * run:6.1f} {1e3 * setup:6.1f} {1e3 * draw:6.1f} {shown:>5} "
              f"{frame / 1024:6.1f} kB {total / 1024:6.1f} kB {1e3 * cpu_srv:8.1f} "
              f"{1e3 * cpu_page:8.1f}  {ok}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=50)
    ap.add_argument("--baseline", type=Path, help="another checkout measured in the same run")
    ap.add_argument("--diagrams", nargs="+", choices=list(TARGETS), default=list(TARGETS))
    args = ap.parse_args()
    for name in list(TARGETS):
        if name not in args.diagrams:
            del TARGETS[name]
    from playwright.sync_api import sync_playwright

    trees = [("this tree " + str(ROOT), ROOT)]
    if args.baseline is not None:
        trees.insert(0, ("baseline " + str(args.baseline), args.baseline.resolve()))
    results = []
    with tempfile.TemporaryDirectory(prefix="cosim-bench-serve-") as tmp:
        root = Path(tmp) / "diagrams"
        root.mkdir()
        shutil.copytree(ROOT / "models" / "arms", Path(tmp) / "arms")
        for name in ("servo_step", "arm_quintic"):  # the start-up opens servo_step
            shutil.copy(ROOT / "models" / "diagrams" / f"{name}.toml", root / f"{name}.toml")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                        args=ARGS)  # fmt: skip
            for label, tree in trees:
                results.append((label, *measure(browser, tree, root, args.moves)))
            browser.close()
    for label, starts, rows in results:
        report(label, starts, rows, args.moves)
    if len(results) == 2:
        (_, s0, r0), (_, s1, r1) = results
        print("\nthis tree / baseline (same run):")

        def warm(starts: list, i: int) -> float:
            return statistics.median(s[i] for s in starts[1:])

        print(f"  warm start to the diagram painted {warm(s1, 0) / warm(s0, 0):.2f}, "
              f"to the first plot {warm(s1, 1) / warm(s0, 1):.2f}")  # fmt: skip
        for name in r1:
            print(f"  {name}: p95 {r1[name][1] / r0[name][1]:.2f}, median "
                  f"{r1[name][0] / r0[name][0]:.2f}, bytes per move "
                  f"{r1[name][7] / r0[name][7]:.2f}, cpu per move (server + page) "
                  f"{(r1[name][8] + r1[name][9]) / (r0[name][8] + r0[name][9]):.2f}")  # fmt: skip
    print(f"\nload average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
