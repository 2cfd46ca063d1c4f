"""Joint servo plants, PID design and loop analysis with python-control (docs/servo.md).

Modules
-------
plant
    :class:`ServoParams` (docs/servo.md's parameters), :func:`from_arm` (an arm file's
    ``[motors]`` table), :func:`servo_tf`, :func:`joint_plant` (the rigid linearisation a
    joint's PID sees at a configuration), :func:`coupled_frequency`.
pid
    :class:`PIDGains`, the continuous ``C(s)`` and the discrete PID of docs/servo.md
    (:func:`discrete_pid`, :func:`two_dof_pid` for setpoint weights).
tuning
    :func:`tune` (loop shaping at a crossover and phase margin), SIMC and Ziegler-Nichols
    rules.
analysis
    Step metrics (systems and sampled signals), margins (gain, phase, Ms, disk), the
    sampled loop at a dt (:func:`evaluate` -> :class:`ServoDesign`), robustness over the
    load inertia.
expr
    :func:`~cosim.servo.expr.parse_tf`: a transfer function from text, without ``eval``.

``control``, ``scipy.optimize`` and ``cosim.robot`` are imported inside the functions that
use them: ``import cosim.servo`` loads numpy only.
"""

from cosim.servo.analysis import (
    LoopMargins,
    LoopReport,
    Robustness,
    RobustnessCase,
    ServoDesign,
    StepMetrics,
    evaluate,
    inertia_samples,
    load_robustness,
    loop_margins,
    response_metrics,
    robustness,
    step_metrics,
)
from cosim.servo.pid import FORMS, METHODS, PIDGains, continuous_pid, discrete_pid, two_dof_pid
from cosim.servo.plant import (
    MODES,
    ServoParams,
    coupled_frequency,
    from_arm,
    joint_plant,
    link_inertia,
    servo_tf,
)
from cosim.servo.tuning import (
    UltimateGain,
    format_tf,
    simc_double_integrating,
    simc_integrating,
    simc_servo,
    tune,
    ultimate_gain,
    verify,
    ziegler_nichols,
)

__all__ = [
    "FORMS",
    "METHODS",
    "MODES",
    "LoopMargins",
    "LoopReport",
    "PIDGains",
    "Robustness",
    "RobustnessCase",
    "ServoDesign",
    "ServoParams",
    "StepMetrics",
    "UltimateGain",
    "continuous_pid",
    "coupled_frequency",
    "discrete_pid",
    "evaluate",
    "format_tf",
    "from_arm",
    "inertia_samples",
    "joint_plant",
    "link_inertia",
    "load_robustness",
    "loop_margins",
    "response_metrics",
    "robustness",
    "servo_tf",
    "simc_double_integrating",
    "simc_integrating",
    "simc_servo",
    "step_metrics",
    "tune",
    "two_dof_pid",
    "ultimate_gain",
    "verify",
    "ziegler_nichols",
]
