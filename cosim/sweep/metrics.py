"""The metrics of one run (or of every member of a batch at once), from three signals.

The signals
-----------
``reference`` r, ``actual`` y (the same width w) and, optionally, ``torque`` τ (width m),
each ``(N, width)`` on the recorded grid ``t_k = t0 + k·h``, ``h = decimation·dt``,
``k = 0 .. N−1``. By convention they are found by block name (the first that exists):

=========  ========================================================================
reference  ``planner.q`` (arm diagrams), ``ref.y`` (servo_step, servo_tf)
actual     ``arm.q``, ``servo.theta`` (servo_step), ``joint.y`` (servo_tf), ``plant.y``
torque     ``servo.tau``, ``pid.u``, ``ctl.y`` (none found: no torque metrics)
=========  ========================================================================

(``--reference``, ``--actual``, ``--torque`` name others.)

The formulas (discrete sums on the recorded grid)
-------------------------------------------------
With ``e_kj = r_kj − y_kj``, the integrals are left Riemann sums over the intervals
``[t_k, t_k+1)``, ``k = 0 .. N−2`` — exactly the integrals of the signals as the blocks
hold them between ticks::

    ise             = h · Σ_{k=0}^{N−2} Σ_j e_kj²
    iae             = h · Σ_{k=0}^{N−2} Σ_j |e_kj|
    itae            = h · Σ_{k=0}^{N−2} (k·h) · Σ_j |e_kj|          (time from t0)
    max_error       = max_{k=0..N−1, j} |e_kj|
    peak_torque     = max_{k, j} |τ_kj|
    tau_sq_integral = h · Σ_{k=0}^{N−2} Σ_j τ_kj²                     (∫ τᵀτ dt)
    saturation_time = h · #{k ≤ N−2 : some u_kj is at its limit}      (within 1e-9, relative)

Step metrics, per channel j whose reference moves (``Δr_j = r_N−1,j − r_0j ≠ 0``; the
value reported is the worst channel; ``nan`` when no channel's reference moves, as
there is no step to measure):

* ``overshoot`` [%] = ``100 · max(0, max_{k ≥ k_rest} s·(y_kj − r_N−1,j)) / |Δr_j|``,
  ``s = sign(Δr_j)``, ``k_rest`` the sample at which the reference last changed (the
  step; the end of a planned move, whose path may itself pass its final value): how far
  the response passes the reference's final value once the reference is there (for a
  step, ``stepinfo``'s Overshoot when the response settles on the reference);
* ``settling_time`` [s]: from ``t_rest`` (the sample at which the reference last
  changed: the step, or the end of a planned move) until the response stays within
  ``band·|Δr_j|`` (default 2 %) of ``r_N−1,j``: ``(i + 1 − k_rest)·h`` with ``i`` the last
  sample outside the band; 0 when it is inside from ``t_rest`` on; ``inf`` when the last
  sample is outside (not settled within the run).

``saturation_time`` is the time the actuator command ``u`` is clamped: with
``--torque-limit L``, ``u`` is the torque signal and its limits ±L (per channel); else
``u`` is the torque signal when its block clamps it (a PID's ``u`` within ``u_min`` /
``u_max``, a bench-mode ServoPlant's ``tau`` within ``±N·Kt·current_limit``), else the
output ``u`` of a PID block named ``pid`` (the arm diagrams: the drives' torque follows
the clamped command through their torque loop); without a finite limit the time is 0.

One compiled function computes every metric of every member of a batch, in a fixed
order of operations, so a member's metrics are the same bits as its single run's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from cosim.core.diagram import Diagram, Endpoint
from cosim.errors import ConfigError, DiagramError, did_you_mean

Array = NDArray[np.float64]

#: metric columns, in table order
TRACKING = ("ise", "iae", "itae", "max_error", "overshoot", "settling_time")
TORQUE = ("peak_torque", "tau_sq_integral", "saturation_time")
#: units of the metric columns (for figures and --help)
UNITS = {
    "ise": "rad^2 s",
    "iae": "rad s",
    "itae": "rad s^2",
    "max_error": "rad",
    "overshoot": "%",
    "settling_time": "s",
    "peak_torque": "N m",
    "tau_sq_integral": "N^2 m^2 s",
    "saturation_time": "s",
}

REFERENCES = ("planner.q", "ref.y")
ACTUALS = ("arm.q", "servo.theta", "joint.y", "plant.y")
TORQUES = ("servo.tau", "pid.u", "ctl.y")
#: the settling band, a fraction of the step
BAND = 0.02
#: a torque within this relative distance of its limit is at the limit
LIMIT_TOLERANCE = 1e-9


@njit(cache=True)
def _metrics_kernel(
    r: Array, y: Array, tau: Array, u: Array, lo: Array, hi: Array, valid: NDArray[np.bool_],
    h: float, band: float, out: Array,
) -> None:  # fmt: skip
    """``out[b]`` = the metrics of member ``b`` (TRACKING then TORQUE); see the module
    docstring. ``r``, ``y``: (B, N, w); ``tau``: (B, N, m) (m = 0: no torque); ``u``:
    (B, N, c) the signal whose limits ``lo``, ``hi`` (B, c) count (with the tolerance
    applied; c = 0: none)."""
    B, N, w = r.shape
    m = tau.shape[2]
    c = u.shape[2]
    for b in range(B):
        if not valid[b]:
            continue
        ise = 0.0
        iae = 0.0
        itae = 0.0
        emax = 0.0
        for k in range(N):
            se = 0.0
            sa = 0.0
            for j in range(w):
                e = r[b, k, j] - y[b, k, j]
                a = abs(e)
                se += e * e
                sa += a
                if a > emax:
                    emax = a
            if k < N - 1:
                ise += se
                iae += sa
                itae += (k * h) * sa
        out[b, 0] = h * ise
        out[b, 1] = h * iae
        out[b, 2] = h * itae
        out[b, 3] = emax
        over = -1.0
        settle = -1.0
        for j in range(w):
            r0 = r[b, 0, j]
            rf = r[b, N - 1, j]
            d = rf - r0
            if d == 0.0:
                continue
            s = 1.0 if d > 0.0 else -1.0
            k_rest = N - 1
            while r[b, k_rest - 1, j] == rf:
                k_rest -= 1
            peak = 0.0
            for k in range(k_rest, N):
                v = s * (y[b, k, j] - rf)
                if v > peak:
                    peak = v
            o = 100.0 * peak / abs(d)
            if o > over:
                over = o
            limit = band * abs(d)
            last = -1
            for k in range(N - 1, -1, -1):
                if abs(y[b, k, j] - rf) > limit:
                    last = k
                    break
            if last < k_rest:
                st = 0.0
            elif last == N - 1:
                st = math.inf
            else:
                st = (last + 1 - k_rest) * h
            if st > settle:
                settle = st
        out[b, 4] = over if over >= 0.0 else math.nan
        out[b, 5] = settle if settle >= 0.0 else math.nan
        if m > 0:
            peak_tau = 0.0
            sq = 0.0
            saturated = 0
            for k in range(N):
                s2 = 0.0
                for j in range(m):
                    v = tau[b, k, j]
                    a = abs(v)
                    if a > peak_tau:
                        peak_tau = a
                    s2 += v * v
                at = False
                for j in range(c):
                    v = u[b, k, j]
                    if v >= hi[b, j] or v <= lo[b, j]:
                        at = True
                if k < N - 1:
                    sq += s2
                    if at:
                        saturated += 1
            out[b, 6] = peak_tau
            out[b, 7] = h * sq
            out[b, 8] = saturated * h


def compute(
    r: Array,
    y: Array,
    h: float,
    tau: Array | None = None,
    limits: tuple[Array, Array] | None = None,
    saturation: Array | None = None,
    valid: Sequence[bool] | None = None,
    band: float = BAND,
) -> Array:
    """The metrics of ``B`` members: ``r``, ``y`` (B, N, w), ``tau`` (B, N, m) or None;
    ``saturation`` (B, N, c) the command whose ``limits`` ``(lo, hi)`` (each (B, c),
    default ±inf) count for the saturation time (default: ``tau``). Returns (B, 6) or
    (B, 9) (columns :data:`TRACKING` then :data:`TORQUE`); rows of members not ``valid``
    are nan."""
    r = np.ascontiguousarray(r, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    if r.ndim != 3 or y.shape != r.shape:
        raise ValueError(f"reference and actual: expected two (B, N, w) arrays, got "
                         f"{r.shape} and {y.shape}")  # fmt: skip
    B, N, _ = r.shape
    t = np.zeros((B, N, 0)) if tau is None else np.ascontiguousarray(tau, dtype=np.float64)
    u = t if saturation is None else np.ascontiguousarray(saturation, dtype=np.float64)
    c = u.shape[2]
    if limits is None:
        lo, hi = np.full((B, c), -np.inf), np.full((B, c), np.inf)
    else:
        lo = np.ascontiguousarray(np.broadcast_to(limits[0], (B, c)), dtype=np.float64)
        hi = np.ascontiguousarray(np.broadcast_to(limits[1], (B, c)), dtype=np.float64)
    lo = lo + LIMIT_TOLERANCE * np.abs(np.where(np.isfinite(lo), lo, 0.0))
    hi = hi - LIMIT_TOLERANCE * np.abs(np.where(np.isfinite(hi), hi, 0.0))
    ok = np.ones(B, dtype=np.bool_) if valid is None else np.array(valid, dtype=np.bool_)
    out = np.full((B, len(TRACKING) + len(TORQUE)), np.nan)
    if N >= 1:
        _metrics_kernel(r, y, t, u, lo, hi, ok, float(h), float(band), out)
    return out[:, : len(TRACKING) + (len(TORQUE) if tau is not None else 0)]


# --------------------------------------------------------------------------- which signals


@dataclass(frozen=True)
class Signals:
    """The signals the metrics read, and the torque limit given on the command line."""

    reference: str
    actual: str
    torque: str | None = None
    torque_limit: tuple[float, ...] | None = None  # ±L per channel (or one for all)
    saturation: str | None = None  # the clamped command saturation_time watches

    @property
    def record(self) -> list[str]:
        """What a run must record."""
        extra = [s for s in (self.torque, self.saturation) if s]
        return list(dict.fromkeys([self.reference, self.actual, *extra]))

    @property
    def columns(self) -> tuple[str, ...]:
        return TRACKING + (TORQUE if self.torque else ())


def metric_index(option: str, name: str, columns: Sequence[str]) -> int:
    """The column of metric ``name`` among ``columns``.

    Raises
    ------
    ConfigError
        ``name`` is not one of them (the message names ``option``).
    """
    if name not in columns:
        raise ConfigError(f"{option} {name}: not a metric{did_you_mean(name, columns)}; "
                          f"metrics: {', '.join(columns)}")  # fmt: skip
    return list(columns).index(name)


def _exists(diagram: Diagram, ref: str) -> bool:
    try:
        end = Endpoint.parse(ref)
    except DiagramError:
        return False
    block = diagram.blocks.get(end.block)
    return block is not None and (end.port in block.out_ports or end.port in block.in_ports)


def find_signals(
    diagram: Diagram,
    reference: str | None = None,
    actual: str | None = None,
    torque: str | None = None,
    torque_limit: Sequence[float] | None = None,
) -> Signals:
    """The signals of ``diagram`` the metrics read: the given names (checked), else the
    conventions of the module docstring.

    Raises
    ------
    ConfigError
        A given signal that does not exist, or no reference/actual by convention.
    """
    where = diagram.file
    chosen: dict[str, str | None] = {}
    for what, given, candidates in (
        ("reference", reference, REFERENCES),
        ("actual", actual, ACTUALS),
        ("torque", torque, TORQUES),
    ):
        if given is not None:
            if not _exists(diagram, given):
                names = [f"{b}.{p}" for b, blk in diagram.blocks.items()
                         for p in (*blk.out_ports, *blk.in_ports)]  # fmt: skip
                raise ConfigError(
                    f"--{what} {given}: no such signal{did_you_mean(given, names)}",
                    file=where,
                )
            chosen[what] = given
            continue
        found = next((c for c in candidates if _exists(diagram, c)), None)
        if found is None and what != "torque":
            raise ConfigError(
                f"no {what} signal by convention (none of {', '.join(candidates)}): "
                f"name it with --{what} BLOCK.PORT",
                file=where,
            )
        chosen[what] = found
    limit = None
    if torque_limit is not None:
        limit = tuple(float(v) for v in torque_limit)
        if not limit or not all(v > 0 for v in limit):
            raise ConfigError("--torque-limit: every limit must be > 0")
    saturation = None
    if chosen["torque"] is not None:
        if limit is not None or _clamps(diagram, chosen["torque"]):
            saturation = chosen["torque"]
        elif _clamps(diagram, "pid.u"):
            saturation = "pid.u"
    return Signals(chosen["reference"], chosen["actual"], chosen["torque"], limit, saturation)  # type: ignore[arg-type]


def _clamps(diagram: Diagram, ref: str) -> bool:
    """Whether ``ref`` is an output its block clamps (a PID's u, a bench servo's tau)."""
    if not _exists(diagram, ref):
        return False
    end = Endpoint.parse(ref)
    block = diagram.blocks[end.block]
    kind = type(block).__name__
    return (kind == "PID" and end.port == "u") or (
        kind == "ServoPlant" and end.port == "tau" and getattr(block, "mode", "") == "bench"
    )


def block_limits(block: Any, port: str, width: int) -> tuple[Array, Array]:
    """The output limits of ``block.port`` where the block clamps it, else ±inf."""
    inf = np.full(width, np.inf)
    kind = type(block).__name__
    values = getattr(block, "values", None)
    if not isinstance(values, dict):
        return -inf, inf
    try:
        if kind == "PID" and port == "u":
            lo = np.broadcast_to(values["u_min"], (width,)).astype(np.float64)
            hi = np.broadcast_to(values["u_max"], (width,)).astype(np.float64)
            return lo, hi
        if kind == "ServoPlant" and port == "tau" and getattr(block, "mode", "") == "bench":
            nkt = values["gear_ratio"] * values["torque_constant"]  # as the kernel: N·Kt·i
            hi = np.broadcast_to(nkt * values["current_limit"], (width,)).astype(np.float64)
            return -hi, hi
    except (KeyError, ValueError):
        pass
    return -inf, inf
