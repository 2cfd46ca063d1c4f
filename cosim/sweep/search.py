"""Gain search by simulation (``cosim tune --search DIAGRAM``), beside the loop-shaping
design of :func:`cosim.servo.tune`.

The frequency-domain design is the start: its ``kp``, ``ki``, ``kd`` and ``tf`` are put
into the diagram's PID block (``pid``; for one joint of a vector PID, element ``j`` of
each: ``pid.kp[j]``, ...), and the search varies the gains that are not zero by factors,
``g = g0 · e^x`` with ``|x| ≤ ln(span)`` (default span 10: one decade either way); ``tf``
stays the design's. Each candidate is one run of the diagram, its metrics those of
:mod:`cosim.sweep.metrics`.

The objective (penalty method) for a metric ``m`` (default ``itae``) with the
constraints ``overshoot ≤ OS`` [%] (default 5) and, optionally, ``peak_torque ≤ T``::

    J(x) = m(x) / m(0) + ρ · (max(0, overshoot(x) − OS) / max(OS, 1))²
                       + ρ · (max(0, peak_torque(x) − T) / T)²,       ρ = 100

``m(0)``: the start design's value (a failed start: 1); a run that fails (unstable,
non-finite) scores :data:`FAILED`. A design is *feasible* when it meets every constraint
(to 1e-9). Methods:

* ``nelder-mead`` — :func:`scipy.optimize.minimize` (Nelder–Mead, with the bounds) from
  ``x = 0``, at most ``evaluations`` runs;
* ``differential-evolution`` — :func:`scipy.optimize.differential_evolution` with the
  seed, ``updating="deferred"`` and ``vectorized=True``: a whole population is one
  batch of runs (a batched ensemble where the diagram allows), no polishing;
* ``grid`` — ``points`` log-spaced factors per gain over ``[1/span, span]`` (their
  Cartesian product, one batch), the best feasible point (else the best ``J``).

The result is the best feasible candidate seen (else the smallest ``J``), with the start
design's metrics beside it, both by simulation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import ConfigError, InputError

METHODS = ("nelder-mead", "differential-evolution", "grid")
#: the penalty weight ρ
PENALTY = 100.0
#: the objective of a failed run
FAILED = 1e6
GAINS = ("kp", "ki", "kd")


@dataclass(frozen=True)
class Candidate:
    """A design and its simulated metrics."""

    gains: dict[str, float]
    status: str
    metrics: dict[str, float]
    error: str = ""
    objective: float = math.nan
    feasible: bool = False


@dataclass
class SearchResult:
    method: str
    metric: str
    start: Candidate
    best: Candidate
    evaluations: int
    wall: float
    constraints: list[str] = field(default_factory=list)
    mode: str = ""

    def table(self, start_name: str = "loop shaping") -> str:
        """The two designs side by side (gains, metrics by simulation, constraints)."""
        from cosim.sweep.metrics import UNITS

        names = [start_name, f"search ({self.method})"]
        rows: list[tuple[str, str, str]] = [("", *names)]
        for k in ("kp", "ki", "kd", "tf"):
            rows.append((k, *(_fmt(c.gains.get(k, math.nan)) for c in (self.start, self.best))))
        for m in self.start.metrics or self.best.metrics:
            unit = UNITS.get(m, "")
            label = f"{m} [{unit}]" if unit else m
            rows.append(
                (label, *(_fmt(c.metrics.get(m, math.nan)) for c in (self.start, self.best)))
            )
        rows.append(("objective J", *(_fmt(c.objective) for c in (self.start, self.best))))
        rows.append(("constraints", *(_verdict(c) for c in (self.start, self.best))))
        widths = [max(len(r[i]) for r in rows) for i in range(3)]
        return "\n".join(
            "  ".join(
                v.ljust(w) if i == 0 else v.rjust(w)
                for i, (v, w) in enumerate(zip(r, widths, strict=True))
            )
            for r in rows
        )


def _fmt(x: float) -> str:
    return "-" if not isinstance(x, float) or math.isnan(x) else f"{x:.6g}"


def _verdict(c: Candidate) -> str:
    if c.status != "ok":
        return "run failed"
    return "met" if c.feasible else "not met"


@dataclass(frozen=True)
class Limits:
    """The constraints."""

    max_overshoot: float = 5.0
    max_torque: float | None = None

    def describe(self) -> list[str]:
        out = [f"overshoot <= {self.max_overshoot:g} %"]
        if self.max_torque is not None:
            out.append(f"peak torque <= {self.max_torque:g}")
        return out


def _objective(
    m: Mapping[str, float], metric: str, m0: float, limits: Limits
) -> tuple[float, bool]:
    value = m[metric]
    os_ = m["overshoot"]
    if not math.isfinite(value):
        return FAILED, False
    j = value / m0
    feasible = True
    if math.isfinite(os_) and os_ > limits.max_overshoot + 1e-9:
        j += PENALTY * ((os_ - limits.max_overshoot) / max(limits.max_overshoot, 1.0)) ** 2
        feasible = False
    if limits.max_torque is not None and "peak_torque" in m:
        pk = m["peak_torque"]
        if pk > limits.max_torque * (1 + 1e-9):
            j += PENALTY * ((pk - limits.max_torque) / limits.max_torque) ** 2
            feasible = False
    return float(j), feasible


class _Evaluator:
    """Runs candidate gain sets in this process (batched where the diagram allows)."""

    def __init__(
        self,
        diagram: str | Path,
        block: str,
        joint: int | None,
        gains0: Mapping[str, float],
        fixed: Mapping[str, Any] | None,
        metric: str,
    ):
        from cosim.sweep.driver import prepare
        from cosim.sweep.metrics import metric_index
        from cosim.sweep.spec import make_sweep

        suffix = "" if joint is None else f"[{joint}]"
        self.names = [k for k in ("kp", "ki", "kd", "tf") if k in gains0]
        grid = [f"{block}.{k}{suffix}=[{gains0[k]!r}]" for k in self.names]
        self.p = prepare(diagram, make_sweep(grid, [], None, None), fixed=fixed)
        metric_index("--metric", metric, self.p.signals.columns)
        self.count = 0

    def __call__(self, designs: Sequence[Mapping[str, float]]) -> list[Candidate]:
        from cosim.sweep.runner import Job, run_job
        from cosim.sweep.spec import RunSpec

        p = self.p
        runs = tuple(
            RunSpec(i, 0, tuple(float(d[k]) for k in self.names)) for i, d in enumerate(designs)
        )
        rows = run_job(Job(p.token, p.spec, p.keys, p.bases, runs, p.signals, p.batch)).rows
        self.count += len(rows)
        cols = p.signals.columns
        return [
            Candidate(dict(zip(self.names, r.values, strict=True)), r.status,
                      dict(zip(cols, r.metrics, strict=True)) if r.status == "ok" else {}, r.error)
            for r in rows
        ]  # fmt: skip


def search_gains(
    diagram: str | Path,
    start: Mapping[str, float],
    *,
    block: str = "pid",
    joint: int | None = None,
    method: str = "nelder-mead",
    metric: str = "itae",
    limits: Limits | None = None,
    seed: int = 0,
    evaluations: int = 200,
    span: float = 10.0,
    points: int = 7,
    fixed: Mapping[str, Any] | None = None,
) -> SearchResult:
    """Search PID gains by simulating ``diagram`` from the design ``start``
    (``{"kp": .., "ki": .., "kd": .., "tf": ..}``); see the module docstring.

    Raises
    ------
    ConfigError, InputError
        A bad diagram, block, metric or option (before anything runs).
    """
    from scipy import optimize

    if method not in METHODS:
        raise InputError(f"method: one of {', '.join(METHODS)}, got {method!r}")
    if not (span > 1.0 and math.isfinite(span)):
        raise InputError(f"span: must be a finite factor > 1, got {span!r}")
    limits = limits or Limits()
    t0 = time.perf_counter()
    gains0 = {k: float(v) for k, v in start.items() if k in ("kp", "ki", "kd", "tf")}
    free = [k for k in GAINS if gains0.get(k, 0.0) > 0.0]
    if not free:
        raise InputError("the start design has no positive gain to search")
    ev = _Evaluator(diagram, block, joint, gains0, fixed, metric)

    def design(x: Sequence[float]) -> dict[str, float]:
        d = dict(gains0)
        for k, xi in zip(free, x, strict=True):
            d[k] = gains0[k] * math.exp(float(xi))
        return d

    first = ev([gains0])[0]
    m0 = first.metrics.get(metric, math.nan) if first.status == "ok" else math.nan
    m0 = m0 if math.isfinite(m0) and m0 > 0 else 1.0
    seen: list[Candidate] = []

    def score(cands: list[Candidate]) -> list[float]:
        out = []
        for c in cands:
            if c.status != "ok":
                j, ok = FAILED, False
            else:
                j, ok = _objective(c.metrics, metric, m0, limits)
            seen.append(Candidate(c.gains, c.status, c.metrics, c.error, j, ok))
            out.append(j)
        return out

    score([first])
    start_c = seen[0]
    bound = math.log(span)
    bounds = [(-bound, bound)] * len(free)
    if method == "nelder-mead":
        optimize.minimize(
            lambda x: score(ev([design(x)]))[0],
            np.zeros(len(free)),
            method="Nelder-Mead",
            bounds=bounds,
            options={
                "maxfev": max(evaluations - 1, 1),
                "xatol": 1e-3,
                "fatol": 1e-4,
                "initial_simplex": _simplex(len(free)),
            },
        )
    elif method == "differential-evolution":
        popsize = 8
        per_gen = popsize * len(free)
        optimize.differential_evolution(
            lambda X: np.array(score(ev([design(x) for x in np.atleast_2d(X.T)]))),
            bounds,
            seed=seed,
            popsize=popsize,
            maxiter=max(1, evaluations // per_gen - 1),
            polish=False,
            updating="deferred",
            vectorized=True,
            tol=1e-6,
        )
    else:
        axes = [np.linspace(-bound, bound, points)] * len(free)
        grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(free), -1).T
        score(ev([design(x) for x in grid]))
    feasible = [c for c in seen if c.feasible]
    if feasible:
        best = min(feasible, key=lambda c: c.metrics[metric])
    else:
        best = min(seen, key=lambda c: c.objective)
    return SearchResult(method, metric, start_c, best, ev.count, time.perf_counter() - t0,
                        limits.describe(), ev.p.mode)  # fmt: skip


def _simplex(n: int) -> np.ndarray:
    """Nelder–Mead's first simplex: ``x = 0`` and a factor 2 up in each gain."""
    s = np.zeros((n + 1, n))
    for i in range(n):
        s[i + 1, i] = math.log(2.0)
    return s


# --------------------------------------------------------------------------- cosim tune --search


@dataclass(frozen=True)
class SearchTarget:
    """The diagram ``cosim tune --search`` simulates, read and checked before any design."""

    path: Path
    block: str
    dt: float | None  # the PID's sample period: simulation.dt x rate
    integrator: str | None
    derivative: str | None
    width: int  # the PID's channels


def read_search_target(path: Path, block: str) -> SearchTarget:
    """Read ``--search DIAGRAM``: the file builds, ``block`` is a PID.

    Raises
    ------
    ConfigError
        One line naming ``--search`` and the file or block.
    """
    from cosim.config.loader import build_diagram
    from cosim.errors import CosimError, did_you_mean
    from cosim.sweep.driver import load_spec

    where = f"--search {path}"
    try:
        spec = load_spec(path)
        diagram = build_diagram(spec)
        diagram.build()
    except CosimError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if block not in diagram.blocks:
        raise ConfigError(f"{where}: no block '{block}'{did_you_mean(block, diagram.blocks)} "
                          "(--block names the PID)")  # fmt: skip
    pid = diagram.blocks[block]
    if type(pid).__name__ != "PID":
        raise ConfigError(f"{where}: block '{block}' is a {type(pid).__name__}, not a PID")
    dt = spec.settings.dt
    width = pid.out_ports["u"].width or 1
    diagram.close()
    return SearchTarget(path, block, None if dt is None else dt * pid.rate,
                        pid.integrator, pid.derivative, int(width))  # fmt: skip


def run_tune_search(args: Any, case: Any, target: SearchTarget) -> SearchResult:
    """``cosim tune --search``: search from ``case.design.gains``, print both designs."""
    g = case.design.gains
    start = {"kp": g.kp, "ki": g.ki, "kd": g.kd}
    if g.form in ("pd", "pid", "pidf"):
        start["tf"] = g.tf
    joint = case.joint if (case.joint is not None and target.width > 1) else None
    if joint is not None and joint >= target.width:
        raise ConfigError(f"--search {target.path}: block '{target.block}' has {target.width} "
                          f"channels, joint {joint + 1} has none")  # fmt: skip
    limits = Limits(args.max_overshoot, args.max_torque)
    result = search_gains(target.path, start, block=target.block, joint=joint,
                          method=args.method, metric=args.metric, limits=limits,
                          seed=args.seed, evaluations=args.evaluations)  # fmt: skip
    keys = "" if joint is None else f" (channel {joint} of each gain)"
    print(f"search    {args.method} on {target.path}, block '{target.block}'{keys}: minimise "
          f"{args.metric} subject to {', '.join(result.constraints)} (penalty, rho = "
          f"{PENALTY:g}); {result.evaluations} simulations in {result.wall:.1f} s")  # fmt: skip
    print(f"          {result.mode}")
    print(result.table())
    print()
    return result
