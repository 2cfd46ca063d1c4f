"""Reference generators for the arm: QuinticPlanner (joint waypoints) and CartesianLine
(a straight flange line through IK).

Both evaluate a piecewise polynomial of :mod:`cosim.robot.trajectory` per tick with its
numba kernel (:func:`~cosim.robot.trajectory.pp_eval_one`) into the output ports, and
write the **exact derivatives** of their outputs (``derivative=True``): ``dq = qd``,
``dqd = qdd`` and ``dqdd`` the jerk of the current piece (from the derivative
coefficients, evaluated by the same kernel), so a block that extrapolates its inputs
(``extrapolation = "linear"``) gets exact slopes. Before ``start`` they hold the first
position, after the end the last one, with zero velocity, acceleration and jerk.
"""

from __future__ import annotations

import importlib
import math
from types import ModuleType
from typing import Any, ClassVar

import numpy as np

from cosim.blocks import _params as prm
from cosim.blocks.arm import POSE_WIDTH, load_model, robot
from cosim.core.block import Array, KernelBlock
from cosim.errors import ConfigError, CosimError

MODES = ("through", "stop")


def kernels() -> ModuleType:
    """:mod:`cosim.blocks._planner_kernels`, imported by name (see its docstring)."""
    return importlib.import_module("cosim.blocks._planner_kernels")


# --------------------------------------------------------------------- QuinticPlanner


class QuinticPlanner(KernelBlock):
    """Joint references through waypoints: quintic segments, exact derivatives.

    ====  =========  =====  =======
    port  direction  width  unit
    ====  =========  =====  =======
    q     out        n      rad
    qd    out        n      rad/s
    qdd   out        n      rad/s^2
    ====  =========  =====  =======

    Equation: the piecewise quintic of
    :func:`cosim.robot.trajectory.multi_segment` through the ``K`` rows of ``waypoints``
    (``K >= 2``, ``n`` joints), evaluated at ``t - start``, at rest at both ends, holding
    the first row before ``start`` and the last after the end.

    Intermediate waypoints (``mode``):

    * ``"through"`` (default): the arm passes the via points without stopping. The via
      velocities and accelerations are those of the minimum-jerk spline — the ``C⁴``
      piecewise quintic through the waypoints at the given times (the minimiser of
      ``∫ q⃛² dt``; scipy's clamped quintic interpolating spline is the same curve) —
      so position to jerk are continuous;
    * ``"stop"``: every segment is a rest-to-rest quintic ``10u³ − 15u⁴ + 6u⁵``.

    Timing: ``durations`` (``K − 1`` values [s], or one for every segment), or
    ``limits = true`` for the minimum time within the ``qd_max`` / ``qdd_max`` of the
    arm file ``model`` ("stop": each segment's own minimum; "through": the whole path
    time-scaled until the limiting joint reaches its limit). With ``model`` and
    ``durations``, a plan that exceeds the arm file's ``qd_max``, ``qdd_max`` or position
    range is a run warning naming the joints (:func:`plan_excess`): the drives would
    saturate and the arm lag the plan.
    """

    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)

    def __init__(
        self,
        name: str,
        *,
        waypoints: Any,
        durations: Any = None,
        limits: bool = False,
        model: Any = None,
        mode: str = "through",
        start: float = 0.0,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        for key, value in (
            ("waypoints", waypoints), ("durations", durations), ("limits", limits),
            ("model", model), ("mode", mode), ("start", start),
        ):  # fmt: skip
            self.declare_parameter(key, value)
        _check_rows(name, waypoints, model)
        W = prm.array(name, "waypoints", waypoints, ndim=(2,))
        if W.shape[0] < 2:
            raise ConfigError(
                f"needs at least 2 rows (one configuration per row), got {W.shape[0]}",
                key=f"{name}.waypoints",
            )
        self.mode = prm.choice(name, "mode", mode, MODES)
        self.start = prm.scalar(name, "start", start)
        if not isinstance(limits, (bool, np.bool_)):
            raise ConfigError(f"must be true or false, got {limits!r}", key=f"{name}.limits")
        self.output_kernel = kernels()._planner_out
        arm: Any = None
        if model is not None:
            arm = load_model(name, model)
            if arm.n != W.shape[1]:
                raise ConfigError(
                    f"rows have {W.shape[1]} values but the arm has {arm.n} joints",
                    key=f"{name}.waypoints",
                )
        T: Array | None = None
        if limits:
            if durations is not None:
                raise ConfigError("give durations or limits = true, not both", key=f"{name}.limits")
            if arm is None:
                raise ConfigError(
                    "limits = true needs the arm file (model) for its qd_max and qdd_max",
                    key=f"{name}.limits",
                )
        else:
            if durations is None:
                raise ConfigError(
                    f"needs {W.shape[0] - 1} segment durations (or limits = true)",
                    key=f"{name}.durations",
                )
            T = prm.vector(name, "durations", durations)
            segments = W.shape[0] - 1
            if T.size not in (1, segments):
                raise ConfigError(
                    f"has {T.size} values but the {W.shape[0]} waypoints make {segments} "
                    f"segment{'s' if segments != 1 else ''} (give one duration, or one per "
                    "segment)",
                    key=f"{name}.durations",
                )
            T = prm.broadcast(name, "durations", T, segments)
            if np.any(T <= 0.0):
                i = int(np.flatnonzero(T <= 0.0)[0])
                raise ConfigError(
                    f"must be > 0, got durations[{i}] = {float(T[i])!r}", key=f"{name}.durations"
                )
        try:
            self.trajectory = robot("trajectory").multi_segment(
                W, T, limits=arm if limits else None, mode=self.mode
            )
        except CosimError as exc:
            raise ConfigError(str(exc), key=f"{name}.waypoints") from None
        n = self.trajectory.n
        self.declare_output("q", n, "rad", derivative=True)
        self.declare_output("qd", n, "rad/s", derivative=True)
        self.declare_output("qdd", n, "rad/s^2", derivative=True)
        self.limit_excess = [] if arm is None else plan_excess(self.trajectory, arm)

    @property
    def duration(self) -> float:
        """The time from ``start`` to the last waypoint [s]."""
        return self.trajectory.duration

    def check_run(self, dt: float) -> list[str]:
        """A warning when the plan asks more than the arm file's joint limits allow (the
        drives would then saturate and the arm lag the plan): each joint over its
        ``qd_max``, ``qdd_max`` or position range, with the plan's peak."""
        if not self.limit_excess:
            return []
        return [
            f"{self.name}: the plan exceeds the joint limits of the arm file: "
            + "; ".join(self.limit_excess)
            + " (longer durations, or limits = true for the shortest plan within them)"
        ]

    def kernel_params(self, h: float) -> Any:
        return kernels().planner_params(self.trajectory, self.start)


def plan_excess(trajectory: Any, arm: Any) -> list[str]:
    """What of ``trajectory`` exceeds ``arm``'s joint limits, one text per joint (joints
    1-based): the exact peaks of ``|qd|`` and ``|qdd|`` against ``qd_max`` / ``qdd_max``
    (an infinite limit is none), and the positions against ``[q_min, q_max]``."""
    qd_peak, qdd_peak = trajectory.peaks()
    t = np.linspace(0.0, trajectory.duration, 64 * trajectory.n_segments + 1)
    q = _positions(trajectory, t)
    q_low, q_high = q.min(axis=0), q.max(axis=0)
    out = []
    for j in range(trajectory.n):
        over = []
        if qd_peak[j] > arm.qd_max[j] * (1.0 + 1e-9):
            over.append(f"|qd| {qd_peak[j]:.3g} > qd_max {arm.qd_max[j]:.3g} rad/s")
        if qdd_peak[j] > arm.qdd_max[j] * (1.0 + 1e-9):
            over.append(f"|qdd| {qdd_peak[j]:.3g} > qdd_max {arm.qdd_max[j]:.3g} rad/s^2")
        if q_low[j] < arm.q_min[j] or q_high[j] > arm.q_max[j]:
            over.append(
                f"q in [{q_low[j]:.3g}, {q_high[j]:.3g}] outside [{arm.q_min[j]:.3g}, "
                f"{arm.q_max[j]:.3g}] rad"
            )
        if over:
            out.append(f"joint {j + 1} " + ", ".join(over))
    return out


def _positions(trajectory: Any, t: Array) -> Array:
    """The positions ``(m, n)`` of ``trajectory`` at the times ``t`` inside ``[0,
    duration]``, with numpy: the sum of :func:`~cosim.robot.trajectory.pp_eval_one` (the
    same piece, the last whose break is ``<= t``, and the same sums), without calling a
    numba kernel, so that building the block (``cosim check``) loads none."""
    breaks, coefs = trajectory.breaks, trajectory.coefs
    s = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, coefs.shape[0] - 1)
    x = (t - breaks[s])[:, None]
    c = coefs[s]  # (m, 6, n)
    x2 = x * x
    x3, x4 = x2 * x, x2 * x2
    return (
        (c[:, 0] + c[:, 1] * x)
        + (c[:, 2] * x2 + c[:, 3] * x3)
        + (c[:, 4] * x4 + c[:, 5] * (x4 * x))
    )


def _check_rows(name: str, waypoints: Any, model: Any) -> None:
    """A waypoints row of another length than the others is an error naming the row and
    the length expected (numpy would only say the array is ragged)."""
    if not isinstance(waypoints, list | tuple) or not all(
        isinstance(row, list | tuple) for row in waypoints
    ):
        return  # not a list of rows: prm.array says what it must be
    lengths = [len(row) for row in waypoints]
    if len(set(lengths)) <= 1:
        return
    expected = max(set(lengths), key=lengths.count)  # what most rows have
    arm_n = None
    if model is not None:
        try:
            arm_n = load_model(name, model).n
        except ConfigError:
            arm_n = None  # the model's own error comes later, keyed on model
    if arm_n is not None:
        expected = arm_n
    i = next(k for k, m in enumerate(lengths) if m != expected)
    why = f"the arm has {arm_n} joints" if arm_n is not None else "the other rows have"
    raise ConfigError(
        f"row {i} has {lengths[i]} values, expected {expected} ({why}"
        f"{f' {expected}' if arm_n is None else ''}: one angle per joint)",
        key=f"{name}.waypoints",
    )


class CartesianLine(KernelBlock):
    """A straight flange line from a start configuration to a target pose, through IK.

    ====  =========  =====  ==========================================================
    port  direction  width  unit
    ====  =========  =====  ==========================================================
    q     out        n      rad
    qd    out        n      rad/s
    qdd   out        n      rad/s^2
    pose  out        16     the planned base->flange transform, row-major 4x4
    ====  =========  =====  ==========================================================

    Equation (:func:`cosim.robot.trajectory.cartesian_line`): from ``T0 = fk(q_start)``
    to ``T1``, ``p(s) = p0 + s (p1 − p0)``, ``R(s) = R0 Exp(s log(R0ᵀ R1))`` with the
    rest-to-rest quintic time law ``s = 10u³ − 15u⁴ + 6u⁵``, ``u = (t − start) /
    duration``; the joints are IK on the branch of ``q_start`` (warm-started sample to
    sample; a branch jump or a pose out of reach is a ConfigError naming the sample).

    The target: ``position`` [m] (base frame) or ``offset`` [m] (added to the start
    position), and ``rpy`` [rad] — roll, pitch, yaw about the fixed base axes x, y, z,
    ``R1 = Rz(yaw) Ry(pitch) Rx(roll)`` (scipy's ``"xyz"``) — or, without ``rpy``, the
    start orientation kept.

    Sampling: the IK is solved once per run **at the block's tick grid** (``duration /
    h + 1`` samples, ``h = rate·dt``; when ``duration`` is not a multiple of ``h`` the
    samples are spread evenly), so the ``q``, ``qd``, ``qdd`` of every tick are the IK
    solution on the line (to 1e-10 m) and its exact joint rates ``J⁻¹ξ``,
    ``J⁻¹(ξ̇ − J̇q̇)`` — nothing is interpolated where the loop reads the reference.
    Between samples (for the derivative outputs) the joint path is the quintic Hermite
    interpolant through the samples' ``q, qd, qdd`` (:meth:`CartesianPath.joint_trajectory`);
    the jerk is its jerk. The plan for 1 ms is made at construction (so a bad line is
    an error before any run) and reused for runs at that step.
    """

    PATH_PARAMETERS: ClassVar[tuple[str, ...]] = ("model",)

    def __init__(
        self,
        name: str,
        *,
        model: Any = "ur5e",
        q_start: Any,
        position: Any = None,
        offset: Any = None,
        rpy: Any = None,
        duration: float = 2.0,
        start: float = 0.0,
        rate: int = 1,
    ):
        super().__init__(name, rate=rate)
        for key, value in (
            ("model", model), ("q_start", q_start), ("position", position),
            ("offset", offset), ("rpy", rpy), ("duration", duration), ("start", start),
        ):  # fmt: skip
            self.declare_parameter(key, value)
        self.output_kernel = kernels()._line_out
        self.model = load_model(name, model)
        n = self.model.n
        self.q_start = prm.broadcast(name, "q_start", prm.vector(name, "q_start", q_start), n,
                                     what=("the arm's number of joints", "joint"))  # fmt: skip
        self.duration = prm.scalar(name, "duration", duration, positive=True)
        self.start = prm.scalar(name, "start", start)
        self.T_start = robot("kinematics").fk(self.model, self.q_start)
        self.T_end = self.T_start.copy()
        if (position is None) == (offset is None):
            raise ConfigError("give the target as position or as offset (one of them)", key=name)
        key, target = ("position", position) if position is not None else ("offset", offset)
        p = prm.vector(name, key, target)
        if p.shape != (3,):
            raise ConfigError(f"must be 3 numbers (x, y, z, m), got {p.size}", key=f"{name}.{key}")
        self.T_end[:3, 3] = p if key == "position" else self.T_start[:3, 3] + p
        if rpy is not None:
            from scipy.spatial.transform import Rotation

            angles = prm.vector(name, "rpy", rpy)
            if angles.shape != (3,):
                raise ConfigError(
                    f"must be 3 angles (roll, pitch, yaw, rad), got {angles.size}",
                    key=f"{name}.rpy",
                )
            self.T_end[:3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
        self._plans: dict[int, Any] = {}
        self.path = self.plan(self._samples(1e-3))
        self.declare_output("q", n, "rad", derivative=True)
        self.declare_output("qd", n, "rad/s", derivative=True)
        self.declare_output("qdd", n, "rad/s^2", derivative=True)
        self.declare_output("pose", POSE_WIDTH, None, inherit_unit=False)

    def _samples(self, h: float) -> int:
        """Samples of the tick grid of step ``h`` over the duration (see the docstring)."""
        return max(2, math.ceil(self.duration / h - 1e-9) + 1)

    def plan(self, samples: int) -> Any:
        """The :class:`~cosim.robot.trajectory.CartesianPath` with ``samples`` samples
        (cached per count); ConfigError naming the block when it cannot be planned."""
        path = self._plans.get(samples)
        if path is None:
            try:
                line = robot("trajectory").cartesian_line
                path = line(self.model, self.T_start, self.T_end, self.q_start, self.duration,
                            samples)  # fmt: skip
            except CosimError as exc:
                raise ConfigError(f"the line cannot be followed: {exc}", key=self.name) from None
            self._plans[samples] = path
        return path

    def kernel_params(self, h: float) -> Any:
        path = self.plan(self._samples(h))
        R0, R1 = self.T_start[:3, :3], self.T_end[:3, :3]
        from scipy.spatial.transform import Rotation

        phi = Rotation.from_matrix(R0.T @ R1).as_rotvec()
        angle = float(np.linalg.norm(phi))
        axis = phi / angle if angle > 0.0 else np.zeros(3)
        k = kernels()
        return k.LineParams(
            k.planner_params(path.joint_trajectory(), self.start),
            np.array(self.T_start[:3, 3]),
            np.array(self.T_end[:3, 3] - self.T_start[:3, 3]),
            np.ascontiguousarray(R0),
            np.ascontiguousarray(axis),
            angle,
            self.duration,
            np.zeros((3, 3)),
        )
