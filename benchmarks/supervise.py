"""Supervision benchmark: what running ``cosim run`` in a watched child process costs.

Run from the repository root (a few minutes; never run by the tests)::

    python benchmarks/supervise.py            # --repeats N (default 5), --t-end S (10)

``cosim run models/diagrams/arm_quintic.toml --t-end 10 --no-plot`` in fresh processes,
alternately in-process (``--no-supervise``) and supervised (the default: a forked child
writing its record file chunk by chunk, its output piped to the parent), after one
warm-up run that fills the loop cache. Printed: the median wall time and CPU time (user +
system, children included) of each process, the median wall time of its tick loop (the
summary's ``run`` line: the record file's writes happen there), and the ratios supervised /
in-process (target: the process below 1.05). On a shared machine the wall time includes
waiting for a core; the CPU time does not.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "diagrams" / "arm_quintic.toml"


def _once(argv: list[str], env: dict[str, str]) -> tuple[float, float, float]:
    """(process wall, process CPU, the run's own tick-loop wall from its summary)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    line = next(ln for ln in done.stdout.splitlines() if ln.startswith("run "))
    return wall, cpu, float(line.split()[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--t-end", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="cosim-bench-supervise-") as tmp:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "COSIM_CACHE_DIR": f"{tmp}/cache"}
        base = [sys.executable, "-m", "cosim", "run", str(ARM), "--t-end", f"{args.t_end:g}",
                "--no-plot", "--out", f"{tmp}/out"]  # fmt: skip
        variants = {"in-process": [*base, "--no-supervise"], "supervised": base}
        _once(variants["in-process"], env)  # fills the loop cache
        times: dict[str, list[tuple[float, float, float]]] = {k: [] for k in variants}
        for _ in range(args.repeats):
            for name, argv in variants.items():
                times[name].append(_once(argv, env))
    print(f"cosim run arm_quintic --t-end {args.t_end:g} --no-plot, {args.repeats} runs each")
    medians = {}
    for name, rows in times.items():
        wall, cpu, loop = (statistics.median(r[i] for r in rows) for i in range(3))
        medians[name] = (wall, cpu, loop)
        print(f"  {name:<11} wall {wall:7.3f} s   cpu {cpu:7.3f} s   tick loop {loop:6.3f} s")
    (w0, c0, l0), (w1, c1, l1) = medians["in-process"], medians["supervised"]
    print(
        f"  supervised / in-process: wall {w1 / w0:.3f}, cpu {c1 / c0:.3f} (target < 1.05); "
        f"tick loop {l1 / l0:.3f}"
    )


if __name__ == "__main__":
    main()
