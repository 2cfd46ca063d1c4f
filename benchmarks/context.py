"""Context benchmark: what a run's context and its observers cost (issue 17).

Run from the repository root (about a minute on 2 cores; never run by the tests)::

    python benchmarks/context.py [--baseline DIR]

Prints, in one run, for servo_step (1 s at 1 kHz) and arm_quintic (10 s at 1 kHz) through
the compiled engine (warm: the loop compiled or loaded first):

* the loop's wall time per tick (the best of the repeats), and with ``--baseline DIR`` (a
  checkout of the code before contexts, e.g. ``git archive main | tar -x -C DIR``) the
  same measured in a child process on that tree, and the ratio (target <= 1.10);
* the cost of an observer that streams (``chunk_seconds = 0.05``, a no-op ``on_chunk``)
  against no observer on the arm run (target < 1 %);
* two live runs of one diagram stepped interleaved (100 ticks each in turn) against the
  same two runs one after the other: what moving between contexts costs.

Times are CPU times (the machine is shared); still compare the numbers of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = {"servo_step": "servo_step.toml", "arm_quintic": "arm_quintic.toml"}


def _per_tick(path: Path, repeats: int) -> float:
    """Best CPU time per tick of a warm compiled run's stepping (set-up excluded)."""
    from _common import per_tick_cpu

    from cosim.config import load_diagram

    return per_tick_cpu(load_diagram(path), repeats)


def _child(repeats: int) -> None:
    out = {
        name: _per_tick(ROOT / "models" / "diagrams" / f, repeats) for name, f in DIAGRAMS.items()
    }
    print(json.dumps(out))


def _observer_cost(repeats: int) -> tuple[float, float, int]:
    from cosim.config import load_diagram
    from cosim.core.master import Run
    from cosim.core.observe import Observer

    class Stream(Observer):
        chunk_seconds = 0.05

        def __init__(self) -> None:
            self.chunks = 0

        def on_chunk(self, run: Any, k0: int, k1: int, view: Any) -> None:
            self.chunks += 1

    d = load_diagram(ROOT / "models" / "diagrams" / "arm_quintic.toml")
    Run(d, engine="compiled").step().close()
    bare, streamed, chunks = float("inf"), float("inf"), 0
    for _ in range(repeats):
        for observed in (False, True):
            obs = Stream()
            run = Run(d, engine="compiled", observers=[obs] if observed else [])
            t = time.process_time()
            run.step()
            wall = time.process_time() - t
            run.close()
            if observed:
                streamed, chunks = min(streamed, wall), obs.chunks
            else:
                bare = min(bare, wall)
    return bare, streamed, chunks


def _chunk_overhead(repeats: int) -> float:
    """CPU time of one chunk beyond its ticks on arm_quintic: step(1) against a tick."""
    from cosim.config import load_diagram
    from cosim.core.master import Run

    d = load_diagram(ROOT / "models" / "diagrams" / "arm_quintic.toml")
    per_tick = _per_tick(ROOT / "models" / "diagrams" / "arm_quintic.toml", repeats)
    run = Run(d, engine="compiled")
    t = time.process_time()
    for _ in range(500):
        run.step(1)
    run.close()
    return (time.process_time() - t) / 500 - per_tick


def _two_runs(repeats: int) -> tuple[float, float]:
    from cosim.config import load_diagram
    from cosim.core.master import Run

    d = load_diagram(ROOT / "models" / "diagrams" / "servo_step.toml")
    Run(d, engine="compiled").step().close()
    after, interleaved = float("inf"), float("inf")
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(2):
            Run(d, engine="compiled").step().close()
        after = min(after, time.process_time() - t)
        t = time.process_time()
        a, b = Run(d, engine="compiled"), Run(d, engine="compiled")
        while not (a.done and b.done):
            a.step(100)
            b.step(100)
        a.close()
        b.close()
        interleaved = min(interleaved, time.process_time() - t)
    return after, interleaved


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--baseline", type=Path, help="a checkout of the code before contexts")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.repeats)
        return 0
    sys.path.insert(0, str(ROOT))
    now = {
        name: _per_tick(ROOT / "models" / "diagrams" / f, args.repeats)
        for name, f in DIAGRAMS.items()
    }
    before: dict[str, float] = {}
    if args.baseline is not None:
        env = dict(os.environ, PYTHONPATH=str(args.baseline))
        env["COSIM_CACHE_DIR"] = str(args.baseline / ".cosim-cache")
        script = Path(__file__).resolve()
        out = subprocess.run(
            [sys.executable, str(script), "--child", "--repeats", str(args.repeats)],
            env=env,
            cwd=args.baseline,
            capture_output=True,
            text=True,
            check=True,
        )
        before = json.loads(out.stdout.strip().splitlines()[-1])
    print("compiled loop, CPU time per tick (best of repeats)")
    for name, t in now.items():
        line = f"  {name:12s} {1e6 * t:8.3f} us/tick"
        if name in before:
            line += f"   baseline {1e6 * before[name]:8.3f} us/tick   ratio {t / before[name]:.3f}"
        print(line)
    bare, streamed, chunks = _observer_cost(args.repeats)
    print(
        f"arm_quintic 10 s (CPU): no observer {bare:.4f} s, a streaming observer "
        f"({chunks} chunks) {streamed:.4f} s: ratio {streamed / bare:.4f}"
    )
    overhead = _chunk_overhead(args.repeats)
    print(
        f"  a chunk costs {1e6 * overhead:.0f} us beyond its ticks: {chunks} chunks are "
        f"{100 * chunks * overhead / bare:.2f} % of the run (4096-tick chunks: "
        f"{100 * 3 * overhead / bare:.2f} %)"
    )
    after, interleaved = _two_runs(args.repeats)
    print(
        f"servo_step, two runs: one after the other {after:.4f} s, interleaved by 100 ticks "
        f"{interleaved:.4f} s: ratio {interleaved / after:.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
