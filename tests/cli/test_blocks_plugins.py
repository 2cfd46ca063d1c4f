"""User block types without editing cosim (issue 19): installed entry points of the group
``cosim.blocks``, ``--plugin MODULE``, the unknown-type error that says how to register,
and ``cosim blocks [TYPE]`` from the blocks' own declarations."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import BLOCK_TYPES, PID, parameters_of_type, registry
from cosim.cli import main
from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.core.results import Results
from cosim.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "blocks"


@pytest.fixture(autouse=True)
def _fresh_plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test starts from the standard types alone (the registry is per process)."""
    monkeypatch.setattr(registry, "_PLUGINS", {})


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_diagram_names_a_user_type_only_after_plugin(tmp_path: Path, capsys) -> None:
    diagram = EXAMPLES / "rate_limited_step.toml"
    code, out, err = _run(["check", str(diagram)], capsys)
    assert code == 2
    assert err.startswith(f"cosim: error: {diagram}: blocks.limiter: unknown block type ")
    assert err.endswith(
        "; a type of your own is registered by an installed package's 'cosim.blocks' entry "
        "point or by --plugin MODULE (docs/writing-blocks.md)\n"
    )
    plugin = str(EXAMPLES / "rate_limiter.py")
    code, out, err = _run(["check", str(diagram), "--plugin", plugin], capsys)
    assert code == 0, err
    assert out.splitlines()[-1] == f"ok: {diagram} is valid"
    code, _out, err = _run(
        ["run", str(diagram), "--plugin", plugin, "--no-plot", "--out", str(tmp_path)], capsys
    )
    assert code == 0, err
    r = Results.load(tmp_path / "rate_limited_step.npz")
    # y_k = min((k + 1) h, 1): at most 1 per second from y_{-1} = 0 towards the unit step
    h = 0.125
    np.testing.assert_allclose(r["limiter.y"][:, 0], np.minimum((np.arange(17) + 1) * h, 1.0))


def test_the_spec_records_the_plugin_for_worker_processes() -> None:
    from cosim.config.loader import parse_diagram

    plugin = str(EXAMPLES / "rate_limiter.py")
    assert registry.load_plugin(plugin) == ["RateLimiter"]
    text = (EXAMPLES / "rate_limited_step.toml").read_text()
    spec = parse_diagram(text, file="d.toml", base_dir=EXAMPLES)
    assert spec.plugins == (plugin,)
    registry._PLUGINS.clear()  # a fresh worker: building the spec loads the plugin again
    from cosim.config.loader import build_diagram

    d = build_diagram(spec)
    assert type(d["limiter"]).__name__ == "RateLimiter"


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ("no_such_module_xyz", "no module named 'no_such_module_xyz' (a module on the Python "
         "path, or a .py file)"),
        ("{tmp}/missing.py", "no such file"),
        ("{tmp}/empty.py", "the module defines no BLOCK_TYPES = {name: Block class}"),
        ("{tmp}/clash.py", "'Gain' is a standard block type; choose another name"),
        ("{tmp}/notblock.py", "'Thing' is <class 'int'>, not a cosim Block class"),
        ("{tmp}/broken.py", "importing it failed (ZeroDivisionError: division by zero)"),
    ],
)  # fmt: skip
def test_plugin_errors_are_one_line(tmp_path: Path, source: str, message: str, capsys) -> None:
    (tmp_path / "empty.py").write_text("x = 1\n")
    (tmp_path / "clash.py").write_text(
        "from cosim.blocks import Sum\nBLOCK_TYPES = {'Gain': Sum}\n"
    )
    (tmp_path / "notblock.py").write_text("BLOCK_TYPES = {'Thing': int}\n")
    (tmp_path / "broken.py").write_text("1 / 0\n")
    module = source.format(tmp=tmp_path)
    code, _out, err = _run(["check", str(EXAMPLES / "rate_limited_step.toml"), "--plugin", module],
                          capsys)  # fmt: skip
    assert code == 2
    assert err == f"cosim: error: --plugin {module}: {message}\n"


def test_cosim_blocks_lists_every_type(capsys) -> None:
    code, out, _ = _run(["blocks", "--plugin", str(EXAMPLES / "rate_limiter.py")], capsys)
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()]
    assert names == [*BLOCK_TYPES, "RateLimiter"]
    assert out.splitlines()[-1].endswith(f"[--plugin {EXAMPLES / 'rate_limiter.py'}]")
    assert "PID  " in out
    assert "A discrete PID controller per channel" in out


def test_cosim_blocks_type_shows_ports_and_parameters_from_the_declarations(capsys) -> None:
    code, out, _ = _run(["blocks", "PID"], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "PID  (cosim: cosim.blocks.pid.PID)"
    block = PID("example")
    for port in (*block.in_ports.values(), *block.out_ports.values()):
        row = next(
            line.split() for line in lines if line.split()[:2] == [port.name, port.direction]
        )
        assert row[2] == "inherited"  # the width comes from the connection
        if port.direction == "out":
            assert " ".join(row[4:]) == "from every input"
    params = parameters_of_type(PID)
    start = lines.index("parameters (default; description):")
    shown = {line.split()[0]: line.split()[1] for line in lines[start + 1 :]}
    assert list(shown) == list(params)
    assert shown["kp"] == repr(params["kp"]) == "1.0"
    assert shown["u_max"] == "inf"
    servo = _run(["blocks", "ServoPlant"], capsys)[1]
    assert "  tau      out        inherited  N m   no (state)" in servo
    assert any(line.split()[0] == "rotor_inertia" and line.endswith("Jm [kg m²]")
               for line in servo.splitlines() if line.strip())  # fmt: skip


def test_cosim_blocks_of_an_unknown_type_is_one_line(capsys) -> None:
    code, _out, err = _run(["blocks", "Gian"], capsys)
    assert code == 2
    assert err.startswith("cosim: error: unknown block type 'Gian' (did you mean 'Gain'?); ")
    assert err.count("\n") == 1


DOUBLER = '''
"""A test plugin distribution's block: y = 2 u."""
from cosim.core.block import Block


class Doubler(Block):
    """Twice the input."""

    def __init__(self, name, *, rate=1):
        super().__init__(name, rate=rate)
        self.u = self.declare_input("u")
        self.y = self.declare_output("y", feedthrough=True)

    def outputs(self, k, t):
        self.y.value[:] = 2.0 * self.u.value
'''


def test_an_installed_entry_point_registers_a_type(tmp_path: Path) -> None:
    """A real ``.dist-info`` with ``entry_points.txt`` on a fresh process's path, as
    ``pip install`` of a package with ``[project.entry-points."cosim.blocks"]`` leaves it."""
    site = tmp_path / "site"
    (site / "doubler_pkg").mkdir(parents=True)
    (site / "doubler_pkg" / "__init__.py").write_text(textwrap.dedent(DOUBLER))
    info = site / "doubler_pkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: doubler-pkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[cosim.blocks]\nDoubler = doubler_pkg:Doubler\n")
    diagram = tmp_path / "double.toml"
    diagram.write_text(
        'connections = ["ramp.y -> twice.u"]\n[simulation]\nt_end = 1.0\ndt = 0.25\n'
        '[blocks.ramp]\ntype = "Ramp"\nslope = 3.0\n[blocks.twice]\ntype = "Doubler"\n'
    )
    script = (
        "import sys\nfrom cosim.cli import main\n"
        f"code = main(['run', {str(diagram)!r}, '--no-plot', '--out', {str(tmp_path)!r},"
        " '--engine', 'interpreted'])\n"
        "code = code or main(['blocks'])\nsys.exit(code)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)]),
           "COSIM_CACHE_DIR": str(tmp_path / "cache")}  # fmt: skip
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env,
                          cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    listed = [line for line in done.stdout.splitlines() if line.startswith("Doubler ")]
    assert listed == [
        "Doubler            Twice the input.  [entry point Doubler = 'doubler_pkg:Doubler' of "
        "doubler-pkg]"
    ]
    r = Results.load(tmp_path / "double.npz")
    np.testing.assert_allclose(r["twice.y"][:, 0], 2.0 * 3.0 * r.time, rtol=1e-15)


def test_a_plugin_type_is_run_like_a_standard_one() -> None:
    registry.load_plugin(str(EXAMPLES / "rate_limiter.py"))
    d = load_diagram(EXAMPLES / "rate_limited_step.toml", {"limiter.rising": 2.0})
    r = simulate(d, engine="interpreted")
    np.testing.assert_allclose(r["limiter.y"][:, 0], np.minimum((np.arange(17) + 1) * 0.25, 1))
    with pytest.raises(ConfigError, match="unknown parameter"):
        load_diagram(EXAMPLES / "rate_limited_step.toml", {"limiter.falling": 2.0})
