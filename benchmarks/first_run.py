"""First-run benchmark: the main job as a new user runs it, in a fresh copy with empty caches.

Run from the repository root (a few minutes on a loaded machine; never run by the tests)::

    python benchmarks/first_run.py            # --diagram FILE, --runs N (default 2), --top K

It copies ``cosim/`` and ``models/`` of this tree to a temporary directory without any
``__pycache__`` (numba's ``.nbi``/``.nbc`` cache files live there), and runs
``python -m cosim run models/diagrams/arm_quintic.toml --no-plot`` in it ``N`` times, in
fresh processes, with an empty ``HOME`` and ``COSIM_CACHE_DIR`` (``NUMBA_CACHE_DIR`` and
``XDG_CACHE_HOME`` unset): the first run is a new user's, the next ones read the caches the
first one wrote. For each run it prints

* the process's wall and CPU time (user + sys; on a shared machine judge by CPU),
* the CLI's own split: ``set-up`` (building the blocks and compiling or loading their
  kernels) and ``run`` (the ticks), and what remains (interpreter start, imports, results
  file, summary),
* numba's compilations: every ``Dispatcher.compile`` is timed (a hook installed in the child
  process, nothing else changed), with its exclusive CPU time (its own, less the functions
  it compiled on the way), inclusive time and signature count, and whether it was compiled
  or loaded from numba's cache, and the numba CPU time of each process: the CLI's (reading
  and checking the diagram), its supervised child's (the run) and the compile helpers the
  run's set-up forks (``cosim/core/warm.py``), which compile beside it. A second run
  should compile nothing of the blocks' kernels.

The target (issue 17): the first run spends <= 20 s in set-up on an idle 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from _common import table

ROOT = Path(__file__).resolve().parents[1]
COMMAND = "python benchmarks/first_run.py"

# Installed in the child before cosim starts: times numba's Dispatcher.compile (nested calls
# are the functions a kernel calls, compiled on the way) and counts cache misses.
_HOOK = r"""
import time
_t0 = time.perf_counter()
import json, os, sys
import numba.core.dispatcher as _nd
_log, _stack = [], []
_orig = _nd.Dispatcher.compile

def _compile(self, sig):
    misses = sum(self._cache_misses.values())
    _stack.append(0.0)
    t, c = time.perf_counter(), time.process_time()
    try:
        return _orig(self, sig)
    finally:
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        inner = _stack.pop()
        if _stack:
            _stack[-1] += cpu
        f = self.py_func
        name = f"{f.__module__}.{f.__qualname__}"
        kernel = getattr(f.__globals__.get("kernel"), "py_func", None)
        if str(f.__module__).startswith("cosim_wrap_") and kernel is not None:
            name = f"wrapper {f.__qualname__} of {kernel.__qualname__}"
        _log.append(dict(name=name, sig=str(sig), wall=wall,
                         cpu=cpu, self_cpu=cpu - inner, depth=len(_stack),
                         compiled=sum(self._cache_misses.values()) > misses))

_nd.Dispatcher.compile = _compile

def _dump():
    with open(os.environ["COSIM_FIRST_RUN_LOG"], "w") as fh:
        json.dump(dict(log=_log, imports=_t1 - _t0), fh)

_real_exit = os._exit

def _forked():
    # `cosim run` makes the run in a forked child (cli/_supervise.py), whose set-up may
    # fork compile helpers (core/warm.py); they leave by os._exit: each logs its own
    # compilations apart, on the way out
    first = len(_log)

    def _exit(code):
        with open(os.environ["COSIM_FIRST_RUN_LOG"] + f".{os.getpid()}", "w") as fh:
            json.dump(dict(log=_log[first:]), fh)
        _real_exit(code)

    os._exit = _exit

import atexit
atexit.register(_dump)
os.register_at_fork(after_in_child=_forked)
sys.argv = ["cosim", *sys.argv[1:]]
from cosim.cli import main
import cosim.cli.run, cosim.config.loader, cosim.core.master
_t1 = time.perf_counter()
raise SystemExit(main())
"""


def fresh_copy(dest: Path) -> None:
    """``cosim/`` and ``models/`` of this tree, without compiled files of any kind."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for part in ("cosim", "models"):
        shutil.copytree(ROOT / part, dest / part, ignore=ignore)


def run_once(tree: Path, home: Path, diagram: str, log: Path) -> dict[str, object]:
    """One run of the main job in ``tree``: times, the CLI's split and numba's log."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(
        HOME=str(home),
        COSIM_CACHE_DIR=str(home / "cosim-cache"),
        PYTHONPATH=str(tree),
        COSIM_FIRST_RUN_LOG=str(log),
    )
    argv = [sys.executable, "-c", _HOOK, "run", diagram, "--no-plot", "--out", str(home / "out")]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"the run failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    record = json.loads(log.read_text())
    record["processes"] = [sum(e["self_cpu"] for e in record["log"])]
    for child in sorted(log.parent.glob(log.name + ".*")):  # the forked run's, its helpers'
        entries = json.loads(child.read_text())["log"]
        record["log"] += entries
        record["processes"].append(sum(e["self_cpu"] for e in entries))
        child.unlink()
    name = Path(diagram).stem
    with np.load(home / "out" / f"{name}.npz") as f:
        meta = json.loads(str(f["header"]))["metadata"]
    return dict(
        wall=wall,
        cpu=cpu,
        setup=meta["setup_time_s"],
        run=meta["wall_time_s"],
        engine=meta["engine"],
        **record,
    )


def by_function(log: list[dict[str, object]]) -> list[tuple[str, float, float, int, int]]:
    """``(name, exclusive cpu, inclusive cpu of the outermost calls, signatures, compiled)``
    per function, most expensive first."""
    own: dict[str, float] = defaultdict(float)
    incl: dict[str, float] = defaultdict(float)
    sigs: dict[str, set[str]] = defaultdict(set)
    compiled: dict[str, int] = defaultdict(int)
    for e in log:
        name = str(e["name"])
        own[name] += float(e["self_cpu"])  # type: ignore[arg-type]
        sigs[name].add(str(e["sig"]))
        compiled[name] += bool(e["compiled"])
        if e["depth"] == 0:
            incl[name] += float(e["cpu"])  # type: ignore[arg-type]
    rows = [(n, own[n], incl[n], len(sigs[n]), compiled[n]) for n in own]
    return sorted(rows, key=lambda r: -r[1])


def short(name: str) -> str:
    name = re.sub(r"^cosim_loop_[0-9a-f]+", "<loop>", name)
    return name.replace("cosim.", "").replace("numba.np.arrayobj.", "numba ")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--diagram", default="models/diagrams/arm_quintic.toml")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args(argv)
    print(
        f"cosim first-run benchmark — {COMMAND}; {args.diagram}; {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory(prefix="cosim-first-run-") as tmp:
        tree, home = Path(tmp) / "clone", Path(tmp) / "home"
        home.mkdir()
        fresh_copy(tree)
        results = [
            run_once(tree, home, args.diagram, Path(tmp) / f"log{i}.json") for i in range(args.runs)
        ]
    rows = []
    for i, r in enumerate(results):
        log = r["log"]
        compile_cpu = sum(float(e["cpu"]) for e in log if e["depth"] == 0)  # type: ignore[union-attr,index]
        n_compiled = sum(1 for e in log if e["compiled"])  # type: ignore[union-attr,index]
        rest = float(r["wall"]) - float(r["setup"]) - float(r["run"]) - float(r["imports"])  # type: ignore[arg-type]
        rows.append(
            [
                "first" if i == 0 else f"again ({i + 1})",
                f"{r['wall']:.1f} s",
                f"{r['cpu']:.1f} s",
                f"{r['setup']:.1f} s",
                f"{r['run']:.2f} s",
                f"{r['imports']:.1f} s",
                f"{rest:.1f} s",
                f"{compile_cpu:.1f} s",
                str(n_compiled),
                str(r["engine"]),
            ]
        )
    print(
        table(
            [
                "run",
                "wall",
                "CPU",
                "set-up",
                "ticks",
                "imports",
                "rest",
                "numba CPU",
                "compiled",
                "engine",
            ],
            rows,
        )
    )
    print(
        "set-up, ticks: the run's own split (wall, results metadata); imports: interpreter start "
        "and the CLI's imports (numba, scipy.linalg); rest: the remainder (reading the diagram, "
        "building the blocks, the results file, the summary); numba CPU: Dispatcher.compile"
    )
    for i, r in enumerate(results):
        each = ", ".join(f"{c:.1f} s" for c in r["processes"])  # type: ignore[attr-defined]
        print(
            f"run {i + 1}: numba CPU per process (the CLI, its supervised run, the run's "
            f"compile helpers): {each}"
        )
    first = by_function(results[0]["log"])  # type: ignore[arg-type]
    print(f"\nfirst run, numba per function (top {args.top} by exclusive CPU):")
    print(
        table(
            ["function", "own CPU", "incl. CPU", "signatures", "compiled"],
            [
                [short(n), f"{o:.2f} s", f"{c:.2f} s" if c else "-", str(s), str(k)]
                for n, o, c, s, k in first[: args.top]
            ],
        )
    )
    for i, r in enumerate(results[1:], start=2):
        again = [str(e["name"]) for e in r["log"] if e["compiled"]]  # type: ignore[union-attr,index]
        print(f"\nrun {i}: compiled {len(again)} (not from numba's cache): {sorted(set(again))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
