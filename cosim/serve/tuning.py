"""The tuning panel's design: a joint's plant, ``cosim.servo.tune``, margins and responses.

The plant is the one ``cosim tune`` designs on: for an arm diagram the rigid
linearisation of the joint at the chosen pose (:func:`cosim.servo.joint_plant`, with the
drive's torque-loop lag when the servo runs in rigid mode), for a bench servo its own
``1 / (J s² + B s)`` (:func:`cosim.servo.servo_tf`). The margins shown are
python-control's ``stability_margins`` of the continuous loop ``C(s)·P(s)``; the step
responses are :func:`cosim.servo.evaluate`'s continuous and sampled loops (the discrete
PID at the diagram's dt times the block's rate, its integrator and derivative methods).
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from cosim.errors import CosimError


def _plant(diagram: Any, joint: int, q: list[float] | None) -> tuple[Any, str, int | None]:
    """(plant, description, joint index or None for a single servo)."""
    from cosim.serve.refused import RefusedError
    from cosim.servo import ServoParams, joint_plant, servo_tf

    arm = next((b for b in diagram.blocks.values() if type(b).__name__ == "ArmDynamics"), None)
    servo = next((b for b in diagram.blocks.values() if type(b).__name__ == "ServoPlant"), None)
    if arm is not None:
        n = arm.model.n
        if not 0 <= joint < n:
            raise RefusedError("joint", f"the arm has {n} joints (1..{n}), got {joint + 1}")
        pose = list(q) if q is not None else [float(x) for x in arm.q0]
        if len(pose) != n or not all(math.isfinite(float(x)) for x in pose):
            raise RefusedError("q", f"expected {n} finite angles [rad], got {len(pose)}")
        torque = servo is not None and servo.mode == "rigid"
        try:
            plant = joint_plant(arm.model, joint, pose, torque_loop=torque)
        except CosimError as exc:
            raise RefusedError("q", str(exc)) from None
        return plant, f"joint {joint + 1} at q = {[round(x, 4) for x in pose]}", joint
    if servo is not None and servo.mode == "bench":
        names = {f.name for f in fields(ServoParams)}
        given = {k: servo.parameters[k] for k in servo.parameters if k in names}
        params = ServoParams.from_dict(given)
        return servo_tf(params), "bench servo 1 / (J s^2 + B s)", None
    raise RefusedError("tune", "no arm or bench servo to take the plant from")


def design(diagram: Any, spec: Any, block: str, params: dict[str, Any], joint: int,
           crossover_hz: float, phase_margin: float, form: str,
           q: list[float] | None) -> dict[str, Any]:  # fmt: skip
    """Gains, margins, Bode and step responses of one joint (module docstring)."""
    import control

    from cosim.serve.refused import RefusedError
    from cosim.servo import continuous_pid, evaluate, tune

    for key, v in (("crossover", crossover_hz), ("phase_margin", phase_margin)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise RefusedError(key, f"must be a number > 0, got {v!r}")
    if form not in ("p", "pi", "pd", "pid", "pidf"):
        raise RefusedError("form", f"must be p, pi, pd, pid or pidf, got {form!r}")
    plant, what, j = _plant(diagram, joint, q)
    try:
        gains = tune(plant, 2.0 * math.pi * crossover_hz, phase_margin, form)
    except CosimError as exc:
        raise RefusedError("tune", str(exc)) from None
    dt = float(spec.settings.dt or 0.001) * int(params.get("rate", 1))
    methods = {k: params[k] for k in ("integrator", "derivative") if isinstance(params.get(k), str)}
    d = evaluate(plant, gains, dt, **methods)
    loop = continuous_pid(gains) * plant
    gm, pm, _, wg, wp, _ = control.stability_margins(loop, returnall=False)
    w = np.logspace(math.log10(2 * math.pi * crossover_hz) - 2.5,
                    math.log10(2 * math.pi * crossover_hz) + 2.0, 400)  # fmt: skip
    resp = control.frequency_response(loop, w)
    mag = np.abs(np.asarray(resp.complex).reshape(-1))
    phase = np.unwrap(np.angle(np.asarray(resp.complex).reshape(-1))) * 180.0 / math.pi
    at = int(np.argmin(np.abs(mag - 1.0)))  # the phase at the crossover in (-360, 0]
    phase -= 360.0 * math.ceil(phase[at] / 360.0)
    sampled = d.sampled
    return {
        "block": block,
        "joint": j,
        "plant": what,
        "form": gains.form,
        "gains": {k: float(getattr(gains, k)) for k in ("kp", "ki", "kd", "tf")},
        "message": gains.message,
        "margins": {
            "gain_margin": _num(gm),
            "gain_margin_db": _num(20 * math.log10(gm)) if gm > 0 and math.isfinite(gm) else None,
            "phase_margin": _num(pm),
            "crossover": _num(wp),  # the gain crossover [rad/s], where the PM is measured
            "phase_crossover": _num(wg),  # where the GM is measured [rad/s]
            "sampled_phase_margin": _num(sampled.margins.phase_margin) if sampled else None,
        },
        "bode": {
            "w": w.tolist(),
            "mag_db": (20 * np.log10(mag)).tolist(),
            "phase": phase.tolist(),
        },
        "step": {
            "t": d.continuous.t.tolist(),
            "y": d.continuous.y.tolist(),
            "ts": sampled.t.tolist() if sampled else [],
            "ys": sampled.y.tolist() if sampled else [],
        },
        "_gains": gains,
    }


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None
