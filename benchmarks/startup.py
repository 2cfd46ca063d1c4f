"""Start-up benchmark: how fast the command line answers, in fresh processes.

Run from the repository root (about a minute; never run by the tests)::

    python benchmarks/startup.py            # --repeats N (default 7), --tree DIR (another checkout)

Every row is the median wall time of N fresh processes, printed next to the floors of
the same run (``python -c pass``, ``python -c "import numpy"``):

* ``import cosim`` (target <= 0.3 s), ``cosim --help`` (<= 0.5 s),
* ``cosim check models/diagrams/servo_tf.toml`` (<= 1 s),
* ``cosim run models/diagrams/servo_tf.toml --no-plot`` with its loop cached (<= 1.5 s),
* the first compile of the single-joint loop in a fresh ``COSIM_CACHE_DIR`` (<= 3 s;
  the block kernels are in numba's cache), and the same loop once more (cached);
* the main job, ``models/diagrams/arm_quintic.toml``: ``cosim check`` (<= 1 s), and its
  second run (the first one in the same cache before: the ``auto`` engine's choice) with
  ``--no-plot`` (<= 1.5 s) and with its four figures (<= 3 s).

Next to each median wall time is the median CPU time of the same processes (user +
system, children included): on a shared machine the wall time includes waiting for a
core, the CPU time does not.

Every process runs with Python's bytecode cache on, in a private directory of the run
(``PYTHONPYCACHEPREFIX``; the first, untimed process of a row fills it): an installed or
once-imported cosim has its ``.pyc`` files, and a caller's ``PYTHONDONTWRITEBYTECODE``
would otherwise have every process compile cosim's ~90 modules from source (0.3 s of CPU
a run, more than cosim's own share of a second run).

It also prints which heavy modules each command imported (scipy.signal, control,
matplotlib, fmpy should not appear) and the top of ``python -X importtime`` for
``cosim check``.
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

from _common import fmt_time, table

ROOT = Path(__file__).resolve().parents[1]
SERVO = ROOT / "models" / "diagrams" / "servo_tf.toml"
MAIN = ROOT / "models" / "diagrams" / "arm_quintic.toml"
HEAVY = ("scipy.signal", "control", "matplotlib", "fmpy", "numba")
COMMAND = "python benchmarks/startup.py"

_SINGLE = """
import sys, time
sys.path.insert(0, {bench!r})
from engine import single_joint_loop
from cosim.core.master import simulate
d = single_joint_loop()
t = time.perf_counter()
simulate(d, engine="compiled", t_end=0.01)
print(time.perf_counter() - t)
"""


#: CPU times of the processes _median timed last (user + system, children included)
_CPU: list[float] = []


def _time(argv: list[str], env: dict[str, str] | None = None) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    _CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return wall


def _median(argv: list[str], repeats: int, env: dict[str, str] | None = None) -> float:
    _time(argv, env)  # warm the OS file cache and numba's
    _CPU.clear()
    return statistics.median(_time(argv, env) for _ in range(repeats))


def _row(what: str, argv: list[str], repeats: int, target: str,
         env: dict[str, str] | None = None) -> tuple[str, float, float, str]:  # fmt: skip
    wall = _median(argv, repeats, env)
    return what, wall, statistics.median(_CPU), target


def _loaded(code: str) -> list[str]:
    probe = f"import sys\n{code}\nprint(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", probe], check=True, capture_output=True, text=True, cwd=ROOT
    )
    lines = out.stdout.strip().splitlines()
    return [m for m in (lines[-1] if lines else "").split(",") if m]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--tree",
        type=Path,
        help="measure another checkout (a baseline, e.g. the main branch's) in the same sitting",
    )
    args = parser.parse_args(argv)
    if args.tree is not None:
        global ROOT, SERVO, MAIN
        ROOT = args.tree.resolve()
        SERVO = ROOT / "models" / "diagrams" / "servo_tf.toml"
        MAIN = ROOT / "models" / "diagrams" / "arm_quintic.toml"
        print(f"measuring the checkout {ROOT}")
    py = sys.executable
    n = args.repeats
    cli = [py, "-m", "cosim"]
    print(f"cosim start-up benchmark — {COMMAND}; load average {os.getloadavg()[0]:.2f}")
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        print("(PYTHONDONTWRITEBYTECODE is set here: the processes timed cache bytecode anyway)")
    with tempfile.TemporaryDirectory(prefix="cosim-startup-") as tmp:
        base = _bytecode_cached(os.path.join(tmp, "pyc"))
        env = {**base, "COSIM_CACHE_DIR": os.path.join(tmp, "warm")}
        subprocess.run(
            [*cli, "run", str(SERVO), "--no-plot", "--engine", "compiled", "--out", tmp],
            check=True,
            capture_output=True,
            env=env,
            cwd=ROOT,
        )  # the loop in the cache
        rows = [
            _row("python -c pass", [py, "-c", "pass"], n, "", base),
            _row('python -c "import numpy"', [py, "-c", "import numpy"], n, "", base),
            _row('python -c "import cosim"', [py, "-c", "import cosim"], n, "<= 0.3 s", base),
            _row("cosim --help", [*cli, "--help"], n, "<= 0.5 s", base),
            _row("cosim check servo_tf.toml", [*cli, "check", str(SERVO)], n, "<= 1 s", base),
            _row("cosim run servo_tf.toml --no-plot (loop cached)",
                 [*cli, "run", str(SERVO), "--no-plot", "--out", tmp], n, "<= 1.5 s", env),
            _row("cosim check arm_quintic.toml", [*cli, "check", str(MAIN)], n, "<= 1 s", base),
            # _median's first (untimed) run is the main job's first run in this cache
            _row("cosim run arm_quintic.toml --no-plot, second run",
                 [*cli, "run", str(MAIN), "--no-plot", "--out", tmp], n, "<= 1.5 s", env),
            _row("cosim run arm_quintic.toml (4 figures), second run",
                 [*cli, "run", str(MAIN), "--out", tmp], n, "<= 3 s", env),
        ]  # fmt: skip
        firsts, cached = [], []
        for i in range(min(n, 3)):
            fresh = {**base, "COSIM_CACHE_DIR": os.path.join(tmp, f"fresh{i}")}
            code = _SINGLE.format(bench=str(ROOT / "benchmarks"))
            out = subprocess.run([py, "-c", code], check=True, capture_output=True, text=True,
                                 env=fresh, cwd=ROOT)  # fmt: skip
            firsts.append(float(out.stdout.strip().splitlines()[-1]))
            out = subprocess.run([py, "-c", code], check=True, capture_output=True, text=True,
                                 env=fresh, cwd=ROOT)  # fmt: skip
            cached.append(float(out.stdout.strip().splitlines()[-1]))
    body = [[what, fmt_time(t), fmt_time(cpu), target, _verdict(t, target)]
            for what, t, cpu, target in rows]  # fmt: skip
    body.append(
        [
            "first compile of the single-joint loop, fresh cache (in-process simulate())",
            fmt_time(statistics.median(firsts)),
            "",
            "<= 3 s",
            _verdict(statistics.median(firsts), "<= 3 s"),
        ]
    )
    again = fmt_time(statistics.median(cached))
    body.append(["the same loop in a new process, cached", again, "", "", ""])
    print(table(["what (median of fresh processes)", "wall", "CPU", "target", ""], body))
    print()
    for what, code in (
        ("import cosim", "import cosim"),
        ("cosim --help", "import cosim.cli; cosim.cli.build_parser()"),
        (
            "cosim check servo_tf.toml",
            f"import cosim.config; cosim.config.load_diagram({str(SERVO)!r}).build()",
        ),
    ):
        print(f"{what}: imports {', '.join(_loaded(code)) or 'none'} of {', '.join(HEAVY)}")
    out = subprocess.run(
        [py, "-X", "importtime", "-m", "cosim", "check", str(SERVO)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    costs = []
    for line in out.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            parts = [p.strip() for p in line.removeprefix("import time:").split("|")]
            if parts[1].isdigit():
                costs.append((int(parts[1]), parts[2]))
    costs.sort(reverse=True)
    print("\ncosim check: the ten largest cumulative imports (python -X importtime)")
    print(table(["module", "cumulative"], [[m, f"{us / 1e3:.0f} ms"] for us, m in costs[:10]]))
    print(f"\ncommand: {COMMAND}; load average {os.getloadavg()[0]:.2f} at the end")
    return 0


def _bytecode_cached(prefix: str) -> dict[str, str]:
    """This environment with Python's bytecode cache on, kept under ``prefix`` (so that
    no tree measured gets ``__pycache__`` files written into it)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPYCACHEPREFIX": prefix}


def _verdict(t: float, target: str) -> str:
    if not target:
        return ""
    limit = float(target.split()[1])
    return "meets" if t <= limit else "MISSES"


if __name__ == "__main__":
    sys.exit(main())
