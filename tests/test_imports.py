"""Start-up cost: what a fresh interpreter imports for the command line and for a build.

``import control`` takes 4.5 s on the project's machines, ``scipy.signal`` 3 s,
``matplotlib`` 1.7 s: ``import cosim``, the command line's parser and building a diagram
must import none of them (nor fmpy), so ``cosim --help`` answers at once. Each check
runs in a subprocess, a fresh interpreter, reading ``sys.modules`` there.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy.signal", "control", "matplotlib", "fmpy")
DIAGRAMS = sorted((ROOT / "models" / "diagrams").glob("*.toml"))

_REPORT = """
import json, sys
import cosim
print(json.dumps({{"loaded": [m for m in {heavy!r} if m in sys.modules],
                  "cosim": cosim.__file__, **result}}))
"""


def _fresh(code: str) -> dict[str, Any]:
    """Run ``code`` (which sets a dict ``result``) in a fresh interpreter importing this
    worktree's cosim; returns ``result`` with the heavy modules it loaded."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    script = code + _REPORT.format(heavy=HEAVY)
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=False
    )
    assert run.returncode == 0, run.stderr
    out: dict[str, Any] = json.loads(run.stdout.strip().splitlines()[-1])
    assert Path(out["cosim"]).resolve().is_relative_to(ROOT)  # this worktree's package
    return out


def test_the_heavy_modules_are_really_seen_when_loaded() -> None:
    """The check can fail: a module in sys.modules shows up (a stand-in, not the 1.5 s
    of a real import of matplotlib: sys.modules is what is read)."""
    out = _fresh(
        "import sys, types\nsys.modules['matplotlib'] = types.ModuleType('matplotlib')\nresult = {}"
    )
    assert out["loaded"] == ["matplotlib"]


def test_import_cosim_and_the_command_line_parser_load_nothing_heavy() -> None:
    out = _fresh(
        "import cosim\nimport cosim.cli\nresult = {'help': cosim.cli.build_parser().format_help()}"
    )
    assert out["loaded"] == []
    for command in ("run", "check", "verify"):  # every command registered
        assert f"    {command} " in out["help"]


def test_a_bad_arm_or_out_is_answered_before_numba_is_imported(tmp_path: Path) -> None:
    """cosim verify judges --arm and --out with numpy only: the error comes at once."""
    blocker = tmp_path / "afile"
    blocker.write_text("")
    out = _fresh(
        "import contextlib, io, sys\nimport cosim.cli\nerr = io.StringIO()\n"
        "with contextlib.redirect_stderr(err):\n"
        "    codes = [cosim.cli.main(['verify', c, '--arm', 'ur6']) for c in ('ik', 'dynamics')]\n"
        f"    codes.append(cosim.cli.main(['verify', 'ik', '--out', {str(blocker)!r}]))\n"
        "result = {'codes': codes, 'numba': 'numba' in sys.modules, 'err': err.getvalue()}"
    )
    assert out["codes"] == [2, 2, 2]
    assert out["err"].count("unknown arm 'ur6'") == 2
    assert "cannot create the output directory" in out["err"]
    assert out["numba"] is False
    assert out["loaded"] == []


def test_the_run_figures_are_drawn_without_numba(tmp_path: Path) -> None:
    """cosim run's drawing process is forked before numba is imported and must not start
    it (a second of CPU): drawing an arm run's figures, its reference TCP path given as
    the run sends it, and the step and signal figures of a servo run import neither numba
    nor scipy; matplotlib only where drawn."""
    out = _fresh(
        "import sys\nfrom pathlib import Path\nimport numpy as np\nimport cosim.cli.run as run\n"
        "from cosim.core.results import Results\n"
        "before = 'matplotlib' in sys.modules\n"
        "t = np.linspace(0.0, 1.0, 51)\n"
        "q = np.outer(np.sin(t), np.ones(6))\n"
        "pose = np.tile(np.eye(4).ravel(), (51, 1))\n"
        "pose[:, 3] = t\n"
        "data = np.column_stack([q, q - 0.01, pose, 10.0 * q])\n"
        "signals = {'planner.q': (0, 6), 'arm.q': (6, 6), 'arm.pose': (12, 16),\n"
        "           'servo.tau': (28, 6)}\n"
        "arm = Results(t, data, signals, metadata={'diagram': 'made_up'})\n"
        "from cosim.figures.tracking import save_tracking_figures\n"
        "path = ('fk(planner.q)', pose.reshape(51, 4, 4)[:, :3, 3] + 0.001)\n"
        f"arm_files = save_tracking_figures(arm, {str(tmp_path / 'arm')!r}, reference_path=path)\n"
        "y = 1.0 - np.exp(-5.0 * t)\n"
        "servo = Results(t, np.column_stack([np.ones_like(t), y]),\n"
        "                {'step.y': (0, 1), 'plant.y': (1, 1)}, metadata={'diagram': 'step'})\n"
        f"servo_files = run._draw(servo, Path({str(tmp_path / 'servo')!r}), None)\n"
        "result = {'before': before, 'files': [p.name for p in arm_files + servo_files],\n"
        "          'numba': 'numba' in sys.modules, 'scipy': 'scipy' in sys.modules}"
    )
    assert out["before"] is False
    tracking = ["joint_tracking.png", "tracking_error.png", "joint_torques.png", "tcp_path.png"]
    assert out["files"][:4] == tracking
    assert "signals.png" in out["files"]
    assert out["numba"] is False
    assert out["scipy"] is False
    assert "matplotlib" in out["loaded"]


@pytest.fixture(scope="module")
def built() -> dict[str, Any]:
    """What building every shipped diagram loads (one fresh interpreter for both tests):
    those without an FMU first (``plain``: what they loaded), then those with one (an FMU
    block reads its model description with fmpy)."""
    return _fresh(
        "import sys\nfrom pathlib import Path\nimport cosim.config\n"
        f"paths = sorted(Path({str(ROOT / 'models' / 'diagrams')!r}).glob('*.toml'))\n"
        "fmu = [p for p in paths if 'type = \"FMU\"' in p.read_text()]\n"
        "for p in [p for p in paths if p not in fmu] + fmu:\n"
        "    if p is (fmu or [None])[0]:\n"
        f"        plain = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "    cosim.config.load_diagram(p).build()\n"
        f"plain = plain if fmu else [m for m in {HEAVY!r} if m in sys.modules]\n"
        "result = {'built': [p.name for p in paths], 'plain': plain}"
    )


def test_building_every_shipped_diagram_loads_no_control_matplotlib_or_fmpy(
    built: dict[str, Any],
) -> None:
    assert built["built"] == [p.name for p in DIAGRAMS]
    assert len(DIAGRAMS) >= 4
    assert built["plain"] == []  # scipy.signal included: tf2ss is ours
    assert set(built["loaded"]) <= {"fmpy"}  # only FMU diagrams read model descriptions


def test_the_suite_keeps_compiled_loops_out_of_the_users_cache(loop_cache: Path) -> None:
    """tests/conftest.py points COSIM_CACHE_DIR at the session's directory, and a
    subprocess started the plain way inherits it."""
    from cosim.core.compiled import cache_dir

    assert os.environ["COSIM_CACHE_DIR"] == str(loop_cache)
    assert cache_dir() == loop_cache / "loops"
    users = Path(os.path.expanduser("~/.cache")) / "cosim"
    assert not loop_cache.resolve().is_relative_to(users.resolve())
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.environ.get('COSIM_CACHE_DIR'))"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert child.stdout.strip() == str(loop_cache)
