"""Regenerate tests/golden/dynamics_<case>.npz with pinocchio (the ``oracle`` extra).

    python tests/golden/make_golden_dynamics.py

Every case is an arm of models/arms (optionally with :data:`PAYLOAD`) turned into a
pinocchio model by tests/golden/oracle.py (a URDF with the D-H link frames, inertias,
payload and ``armature = gear_ratio² · rotor_inertia``). For ``N_STATES`` seeded random
states the file holds, from pinocchio:

* ``q, qd, qdd`` (N, 6): q uniform within the joint limits, qd ~ N(0, 1.5²) rad/s,
  qdd ~ N(0, 3²) rad/s²; ``tau_in`` (N, 6) ~ N(0, (0.3 tau_max)²) N m;
* ``tau`` = ``rnea(q, qd, qdd)`` (armature included by pinocchio) and ``tau_alt`` with the
  gravity :data:`GRAVITY_ALT`;
* ``M`` = ``crba(q)`` (upper triangle mirrored), ``g`` = ``computeGeneralizedGravity``,
  ``C`` = ``computeCoriolisMatrix(q, qd)``;
* ``qdd_fd`` = ``aba(q, qd, tau_in − τ_f(qd))``: pinocchio applies no friction, so the
  friction ``τ_f = viscous q̇ + coulomb tanh(q̇ / coulomb_velocity)`` of the arm file is
  taken off the torque here, in plain numpy; for a rigid arm τ_f = 0;
* ``kinetic``, ``potential`` (N,): ``computeKineticEnergy`` (pinocchio 4 includes the
  rotors, ``½ Σ armature q̇²``) and ``computePotentialEnergy``;
* ``friction`` (N, 6): that numpy friction, so the tests can add it to ``tau``;
* ``pinocchio_version``, ``arm``, ``payload``: provenance.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import oracle  # noqa: E402

from cosim.robot.model import ArmModel, Payload, load_arm_model  # noqa: E402

ARMS = HERE.parents[1] / "models" / "arms"
SEED = 20240603
N_STATES = 250
#: A tool of 2.5 kg (the UR5e carries 5 kg) off the flange axis, with a full inertia.
PAYLOAD = Payload(
    mass=2.5,
    com=np.array([0.005, -0.01, 0.06]),
    inertia=np.array([[0.008, 0.0002, -0.0001], [0.0002, 0.009, 0.0003], [-0.0001, 0.0003, 0.004]]),
)
GRAVITY_ALT = np.array([0.5, -1.2, -9.6])
#: case name -> (arm file, with payload)
CASES = {
    "ur5e": ("ur5e", False),
    "ur5e_payload": ("ur5e", True),
    "ur5e_mdh_payload": ("ur5e_mdh", True),
    "ur5e_motors": ("ur5e_motors", False),
    "ur5e_motors_payload": ("ur5e_motors", True),
}


def case_model(case: str) -> ArmModel:
    """The ArmModel of a golden case (shared with the tests)."""
    arm, payload = CASES[case]
    model = load_arm_model(ARMS / f"{arm}.toml")
    return model.with_payload(PAYLOAD) if payload else model


def numpy_friction(model: ArmModel, qd: np.ndarray) -> np.ndarray:
    """``viscous q̇ + coulomb tanh(q̇ / coulomb_velocity)``, row by row."""
    return model.viscous * qd + model.coulomb * np.tanh(qd / model.coulomb_velocity)


def make(case: str) -> dict[str, np.ndarray]:
    import pinocchio

    model = case_model(case)
    pm = oracle.build_pinocchio_model(model)
    data = pm.createData()
    rng = np.random.default_rng(SEED)
    n = model.n
    q = rng.uniform(model.q_min, model.q_max, size=(N_STATES, n))
    qd = rng.normal(0.0, 1.5, size=(N_STATES, n))
    qdd = rng.normal(0.0, 3.0, size=(N_STATES, n))
    tau_in = rng.normal(0.0, 1.0, size=(N_STATES, n)) * 0.3 * model.tau_max
    fr = numpy_friction(model, qd)
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("tau", "tau_alt", "M", "g", "C", "qdd_fd", "kinetic", "potential")
    }
    pm_alt = oracle.build_pinocchio_model(model)
    pm_alt.gravity.linear = GRAVITY_ALT
    data_alt = pm_alt.createData()
    for k in range(N_STATES):
        out["tau"].append(pinocchio.rnea(pm, data, q[k], qd[k], qdd[k]).copy())
        out["tau_alt"].append(pinocchio.rnea(pm_alt, data_alt, q[k], qd[k], qdd[k]).copy())
        M = pinocchio.crba(pm, data, q[k]).copy()
        out["M"].append(np.triu(M) + np.triu(M, 1).T)
        out["g"].append(pinocchio.computeGeneralizedGravity(pm, data, q[k]).copy())
        out["C"].append(pinocchio.computeCoriolisMatrix(pm, data, q[k], qd[k]).copy())
        out["qdd_fd"].append(pinocchio.aba(pm, data, q[k], qd[k], tau_in[k] - fr[k]).copy())
        out["kinetic"].append(np.array(pinocchio.computeKineticEnergy(pm, data, q[k], qd[k])))
        out["potential"].append(np.array(pinocchio.computePotentialEnergy(pm, data, q[k])))
    arrays = {key: np.stack(v) for key, v in out.items()}
    return {
        "q": q,
        "qd": qd,
        "qdd": qdd,
        "tau_in": tau_in,
        "friction": fr,
        **arrays,
        "gravity_alt": GRAVITY_ALT,
        "pinocchio_version": np.array(pinocchio.__version__),
        "arm": np.array(CASES[case][0]),
        "payload": np.array(CASES[case][1]),
    }


def main() -> None:
    for case in CASES:
        path = HERE / f"dynamics_{case}.npz"
        np.savez_compressed(path, **make(case))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
