"""``cosim verify ik``: the random-configuration consistency check (REFERENCE §1.11).

Procedure, for ``samples`` configurations drawn by ``np.random.default_rng(seed)``
uniformly within the joint limits (the elbow, joint 3, within ±π: its physical range):

1. FK gives the target pose ``T_k``;
2. closed form (UR-type arms): every solution of ``ik_all(T_k)`` is mapped back by FK and
   compared with ``T_k``; a pose counts as solved when it has a solution and every
   solution reproduces it;
3. numerical: ``ik(T_k, q0)`` from one fixed non-singular ``q0`` (:data:`Q0`, clipped to
   the limits), then FK, compared with ``T_k``.

Poses are compared, never joint vectors (at ``q5 = 0`` only ``q4 + q6`` is determined).
Errors are the position distance [m] and the rotation angle [rad] of
:func:`cosim.robot.kinematics.pose_error`. The report passes when every closed-form
solution is within 1e-10 m and 1e-10 rad and every pose has one, and at least 99.9% of the
numerical solves are within 1e-10 m and 1e-9 rad (the thresholds of issue 2).

Outliers: the report lists the worst numerical cases with the manipulability
``|det J|`` of their generating configuration, and the median manipulability of the
solves that needed random restarts against that of all samples: the hard cases sit near
the singular poses (elbow stretched, wrist aligned, wrist centre over the base axis).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from cosim.errors import ConfigError, InputError
from cosim.verify._sampling import joint_configurations

if TYPE_CHECKING:
    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: The fixed numerical-IK seed (UR5e joint angles, rad): non-singular, not q = 0.
Q0 = (0.1, -1.2, 1.4, -1.5, 1.2, 0.3)

#: Pass thresholds: closed form (m, rad), numerical (m, rad), numerical success rate.
CLOSED_FORM_TOL = (1e-10, 1e-10)
NUMERICAL_TOL = (1e-10, 1e-9)
NUMERICAL_RATE = 0.999

#: The figures of the report (:func:`cosim.figures.kinematics.ik_report_figures`).
FIGURES = ("ik_error_histogram.png", "ik_convergence.png", "arm_poses.png")


@dataclass(frozen=True)
class ErrorStats:
    """Median, 99th percentile and maximum of position [m] and orientation [rad] errors."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float]

    @staticmethod
    def of(pos: Array, ori: Array) -> ErrorStats:
        def three(a: Array) -> tuple[float, float, float]:
            if a.size == 0:
                return (np.nan, np.nan, np.nan)
            return (float(np.median(a)), float(np.percentile(a, 99)), float(a.max()))

        return ErrorStats(three(pos), three(ori))


@dataclass(frozen=True)
class IKSolves:
    """The per-sample results behind a report, which its figures draw."""

    closed_form_errors: tuple[Array, Array]  # (position, orientation) of every solution
    numerical_errors: tuple[Array, Array]  # (position, orientation) of every sample
    numerical: list  # type: ignore[type-arg]  # the IK results, one per sample


@dataclass(frozen=True)
class IKVerifyReport:
    """Result of :func:`verify_ik`; ``table()`` prints it, ``passed`` applies the thresholds."""

    arm: str
    samples: int
    seed: int
    closed_form: ErrorStats | None  # None: the arm is not UR-type
    closed_form_solved: float  # fraction of poses with >= 1 solution, all within tolerance
    closed_form_solutions: float  # mean number of solutions per pose
    closed_form_note: str
    numerical: ErrorStats
    numerical_success: float  # fraction within NUMERICAL_TOL, by FK
    numerical_iterations: float  # mean
    numerical_restarted: float  # fraction that needed random restarts
    outliers: list[tuple[int, float, float, float]]  # (sample, position, orientation, |det J|)
    manipulability_median: tuple[float, float]  # (all samples, restarted solves)
    figures: list[Path] = field(default_factory=list)
    seconds: float = 0.0
    solves: IKSolves | None = field(default=None, repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """Closed form (if UR-type): every pose solved within 1e-10 m and rad; numerical:
        at least 99.9% within 1e-10 m and 1e-9 rad."""
        closed = self.closed_form is None or self.closed_form_solved == 1.0
        return closed and self.numerical_success >= NUMERICAL_RATE

    def table(self) -> str:
        """The report as a text table."""

        def row(name: str, s: ErrorStats | None, rate: str) -> list[str]:
            if s is None:
                return [f"{name:<24} {'n/a (not a UR-type chain)':>52}"]
            p, o = s.position, s.orientation
            return [
                f"{name:<24} position [m]     {p[0]:9.2e} {p[1]:9.2e} {p[2]:9.2e}   {rate}",
                f"{'':<24} orientation [rad] {o[0]:8.2e} {o[1]:9.2e} {o[2]:9.2e}",
            ]

        lines = [
            f"cosim verify ik: {self.arm}, {self.samples} random configurations, seed "
            f"{self.seed} ({self.seconds:.1f} s)",
            f"{'':<24} {'':<17}{'median':>9} {'p99':>9} {'max':>9}   success",
        ]
        lines += row(
            "closed form (ik_all)",
            self.closed_form,
            f"{100 * self.closed_form_solved:.2f}% (<= {CLOSED_FORM_TOL[0]:g} m, "
            f"{CLOSED_FORM_TOL[1]:g} rad; {self.closed_form_solutions:.2f} solutions/pose)",
        )
        lines += row(
            "numerical (ik from q0)",
            self.numerical,
            f"{100 * self.numerical_success:.2f}% (<= {NUMERICAL_TOL[0]:g} m, "
            f"{NUMERICAL_TOL[1]:g} rad; need >= {100 * NUMERICAL_RATE:g}%)",
        )
        lines.append(
            f"numerical: {self.numerical_iterations:.1f} iterations on average, "
            f"{100 * self.numerical_restarted:.1f}% needed random restarts; median |det J| "
            f"{self.manipulability_median[0]:.3g} (all) vs "
            f"{self.manipulability_median[1]:.3g} (restarted)"
        )
        if self.outliers:
            lines.append("worst numerical cases (sample: position m, orientation rad, |det J|):")
            lines += [f"  {k}: {p:.2e}, {o:.2e}, {w:.2e}" for k, p, o, w in self.outliers]
        if self.closed_form_note:
            lines.append(self.closed_form_note)
        for path in self.figures:
            lines.append(f"wrote {path}")
        lines.append("PASSED" if self.passed else "FAILED")
        return "\n".join(lines)


def random_configurations(arm: Arm, samples: int, seed: int) -> Array:
    """``(samples, n)`` uniform within the joint limits, joint 3 (elbow) within ±π, by
    ``np.random.default_rng(seed)`` (:func:`cosim.verify._sampling.joint_configurations`)."""
    return joint_configurations(arm.model, np.random.default_rng(seed), samples)


def verify_ik(arm: Arm, samples: int = 1000, seed: int = 0) -> IKVerifyReport:
    """Run the FK -> IK -> FK check (module docstring); its figures are drawn by
    :func:`cosim.figures.kinematics.ik_report_figures` (verification sits below the
    figures, which draw its results).

    Parameters
    ----------
    arm
        The arm to check.
    samples
        Number of random configurations (>= 1).
    seed
        Seed of the draw.

    Returns
    -------
    IKVerifyReport
    """
    from cosim.robot.kinematics import pose_error  # numba: not at the command line's start

    if int(samples) < 1:
        raise InputError(f"samples: must be >= 1, got {samples}")
    t0 = time.perf_counter()
    m = arm.model
    Q = random_configurations(arm, int(samples), int(seed))
    T = arm.fk(Q)

    # closed form
    closed: ErrorStats | None = None
    solved, per_pose, note = 0.0, 0.0, ""
    cf_pos = cf_ori = np.empty(0)
    try:
        sols = arm.ik_all(T)
    except ConfigError as exc:
        sols, note = None, f"closed form skipped: {exc}"
    if sols is not None:
        counts = np.array([len(s) for s in sols])
        flat = np.concatenate(sols) if counts.sum() else np.empty((0, m.n))
        cf_pos, cf_ori = pose_error(arm.fk(flat), np.repeat(T, counts, axis=0))
        cf_pos, cf_ori = np.atleast_1d(cf_pos), np.atleast_1d(cf_ori)
        good = (cf_pos <= CLOSED_FORM_TOL[0]) & (cf_ori <= CLOSED_FORM_TOL[1])
        owner = np.repeat(np.arange(len(sols)), counts)
        bad_pose = np.zeros(len(sols), dtype=bool)
        bad_pose[owner[~good]] = True
        solved = float(np.mean((counts > 0) & ~bad_pose))
        per_pose = float(counts.mean())
        closed = ErrorStats.of(cf_pos, cf_ori)

    # numerical
    q0 = np.clip(np.resize(np.asarray(Q0), m.n), m.q_min, m.q_max)
    results = [arm.ik(Tk, q0, seed=int(seed)) for Tk in T]
    q_ik = np.array([r.q for r in results])
    ik_pos, ik_ori = pose_error(arm.fk(q_ik), T)
    ik_pos, ik_ori = np.atleast_1d(ik_pos), np.atleast_1d(ik_ori)
    ok = (ik_pos <= NUMERICAL_TOL[0]) & (ik_ori <= NUMERICAL_TOL[1])
    restarted = np.array([r.restarts > 0 for r in results])
    w = np.atleast_1d(arm.manipulability(Q))
    worst = np.argsort(-(ik_pos / NUMERICAL_TOL[0] + ik_ori / NUMERICAL_TOL[1]))[:5]
    outliers = [(int(k), float(ik_pos[k]), float(ik_ori[k]), float(w[k])) for k in worst]
    med = (float(np.median(w)), float(np.median(w[restarted])) if restarted.any() else np.nan)

    return IKVerifyReport(
        arm=m.name,
        samples=int(samples),
        seed=int(seed),
        closed_form=closed,
        closed_form_solved=solved,
        closed_form_solutions=per_pose,
        closed_form_note=note,
        numerical=ErrorStats.of(ik_pos, ik_ori),
        numerical_success=float(ok.mean()),
        numerical_iterations=float(np.mean([r.iterations for r in results])),
        numerical_restarted=float(restarted.mean()),
        outliers=outliers,
        manipulability_median=med,
        seconds=time.perf_counter() - t0,
        solves=IKSolves((cf_pos, cf_ori), (ik_pos, ik_ori), results),
    )
