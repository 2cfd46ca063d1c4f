"""Regenerate tests/golden/kinematics_<arm>.npz with pinocchio (the ``oracle`` extra).

    python tests/golden/make_golden_kinematics.py

For each shipped arm file (ur5e.toml, ur5e_mdh.toml) the file holds, from the pinocchio
model of :mod:`oracle` (a URDF whose frames are the canonical D-H link frames):

* ``q`` (N, 6): the special configurations (zero, upright, elbow stretched, wrist
  singular), then seeded uniform draws within the joint limits;
* ``frames`` (N, 7, 4, 4): base then every link frame (``framesForwardKinematics``);
* ``jacobian`` (N, 6, 6): the flange's geometric Jacobian, base-frame axes, rows [v; ω]
  (``computeFrameJacobian``, LOCAL_WORLD_ALIGNED);
* ``com`` (N, 3): the arm's centre of mass (``centerOfMass``), which checks the inertial
  placement of the oracle's links;
* ``pinocchio_version``, ``arm``: provenance.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import oracle  # noqa: E402

from cosim.robot.model import load_arm_model  # noqa: E402

ARMS = HERE.parents[1] / "models" / "arms"
SEED = 20240602
N_RANDOM = 300

SPECIAL = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # zero pose: stretched along -x, elbow and wrist singular
        [0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0],  # upright
        [0.3, -1.1, 0.0, -0.7, 1.2, 0.4],  # elbow stretched (q3 = 0)
        [0.3, -1.1, 1.3, -0.7, 0.0, 0.4],  # wrist singular (q5 = 0)
        [-2.0, -0.5, 2.5, 1.0, -1.5, 3.0],
    ]
)


def make(arm_file: Path) -> dict[str, np.ndarray]:
    import pinocchio

    model = load_arm_model(arm_file)
    pm = oracle.build_pinocchio_model(model)
    rng = np.random.default_rng(SEED)
    q = np.vstack([SPECIAL, rng.uniform(model.q_min, model.q_max, size=(N_RANDOM, model.n))])
    data = pm.createData()
    com = np.array([pinocchio.centerOfMass(pm, data, qi) for qi in q])
    return {
        "q": q,
        "frames": np.stack([oracle.frames(pm, qi) for qi in q]),
        "jacobian": np.stack([oracle.flange_jacobian(pm, qi) for qi in q]),
        "com": com,
        "pinocchio_version": np.array(pinocchio.__version__),
        "arm": np.array(arm_file.name),
    }


def main() -> None:
    for name in ("ur5e", "ur5e_mdh"):
        out = HERE / f"kinematics_{name}.npz"
        np.savez_compressed(out, **make(ARMS / f"{name}.toml"))
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
