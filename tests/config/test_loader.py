"""Diagram files: parsing, overrides, paths, and every error word for word."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.config import load_diagram, loads_diagram, parse_override
from cosim.core.master import simulate
from cosim.errors import ConfigError, DiagramError

GOOD = """
connections = ["ref.y -> g.u"]

[simulation]
t_end = 1.0
dt = 0.25

[blocks.ref]
type = "Step"
time = 0.5

[blocks.g]
type = "Gain"
k = 2.0
"""


def _err(text: str, overrides: dict[str, object] | None = None) -> str:
    with pytest.raises(ConfigError) as info:
        loads_diagram(text, overrides, file="d.toml")
    return str(info.value)


def test_good_file_runs() -> None:
    d = loads_diagram(GOOD, file="d.toml")
    assert d.name == "d"
    r = simulate(d)
    np.testing.assert_array_equal(r["g.y"][:, 0], [0, 0, 2, 2, 2])


def test_overrides_replace_parameters_and_settings() -> None:
    d = loads_diagram(GOOD, {"g.k": 3, "simulation.dt": 0.5, "ref.after": [1.0, 2.0]})
    r = simulate(d)
    np.testing.assert_array_equal(r.time, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(r["g.y"], [[0, 0], [3, 6], [3, 6]])


def test_parse_override_reads_toml_values() -> None:
    assert parse_override("pid.kp=80") == ("pid.kp", 80)
    assert parse_override("pid.kp = 8e1") == ("pid.kp", 80.0)
    assert parse_override("ref.after=[1, 2.5]") == ("ref.after", [1, 2.5])
    assert parse_override("ctl.method=rk4") == ("ctl.method", "rk4")
    assert parse_override('ctl.method="zoh"') == ("ctl.method", "zoh")
    with pytest.raises(ConfigError, match=r"^override 'pid\.kp': expected KEY=VALUE"):
        parse_override("pid.kp")
    with pytest.raises(ConfigError) as info:  # a broken array is not taken as a string
        parse_override("ctl.num=[4,20")
    assert str(info.value) == (
        "override 'ctl.num=[4,20': the value is not valid TOML (Unclosed array)"
    )
    with pytest.raises(ConfigError, match=r"not valid TOML \(Unterminated string\)$"):
        parse_override('ctl.method="zoh')
    assert parse_override("ctl.unit=") == ("ctl.unit", "")  # an empty value is ""


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("connections = [\n", "d.toml: malformed TOML: "),
        (
            'conections = []\n[blocks.a]\ntype = "Step"\n',
            "d.toml: conections: unknown key (did you mean 'connections'?)",
        ),
        ("[simulation]\ndt = 0.1\n", "d.toml: blocks: no blocks: add [blocks.NAME] tables"),
        ("[blocks.a]\nk = 1\n", "d.toml: blocks.a.type: missing key"),
        (
            '[blocks.a]\ntype = "Gian"\n',
            "d.toml: blocks.a: unknown block type 'Gian' (did you mean 'Gain'?); a type of "
            "your own is registered by an installed package's 'cosim.blocks' entry point or by "
            "--plugin MODULE (docs/writing-blocks.md)",
        ),
        (
            '[blocks.a]\ntype = "Gain"\nkk = 1\n',
            "d.toml: blocks.a.kk: unknown parameter (did you mean 'k'?); parameters of Gain: "
            "k, unit, rate",
        ),
        (
            '[blocks.a]\ntype = "Gain"\nrate = 0\n',
            "d.toml: blocks.a.rate: must be an integer >= 1, got 0",
        ),
        (
            '[blocks.a]\ntype = "Gain"\nrate = 1.5\n',
            "d.toml: blocks.a.rate: must be an integer >= 1, got 1.5",
        ),
        (
            '[blocks.a]\ntype = "Gain"\nk = [1, "x"]\n',
            "d.toml: blocks.a.k: must be a number or an array of numbers, got [1, 'x']",
        ),
        (
            '[simulation]\ndtt = 1\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.dtt: unknown key (did you mean 'dt'?)",
        ),
        (
            '[simulation]\ndt = 0\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.dt: must be > 0, got 0.0",
        ),
        (
            '[simulation]\ndt = -0.1\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.dt: must be > 0, got -0.1",
        ),
        (
            '[simulation]\nt_end = -1\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.t_end: must be >= 0, got -1.0",
        ),
        (
            '[simulation]\nt_end = "1"\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.t_end: must be a finite number, got '1'",
        ),
        (
            '[simulation]\nscheme = "jacoby"\n[blocks.a]\ntype = "Step"\n',
            "d.toml: simulation.scheme: must be one of gauss-seidel, jacobi, got 'jacoby' "
            "(did you mean 'jacobi'?)",
        ),
        (
            '[blocks.a]\ntype = "StateSpace"\nB = 1\nC = 1\n',
            "d.toml: blocks.a.A: missing parameter of StateSpace",
        ),
        (
            'connections = [1]\n[blocks.a]\ntype = "Step"\n',
            "d.toml: connections[0]: must be a string 'block.port -> block.port', got 1",
        ),
    ],
)
def test_file_errors_word_for_word(text: str, message: str) -> None:
    msg = _err(text)
    if message.endswith(": "):
        assert msg.startswith(message)
    else:
        assert msg == message


def test_malformed_toml_names_line_and_column() -> None:
    msg = _err('[blocks.a]\ntype = "Step"\ntime = 1 2\n')
    assert msg == (
        "d.toml: malformed TOML: Expected newline or end of document after a statement "
        "(at line 3, column 10)"
    )


def test_override_errors() -> None:
    assert (
        _err(GOOD, {"gg.k": 1}) == "d.toml: override 'gg.k': unknown block 'gg' (did you mean 'g'?)"
    )
    assert _err(GOOD, {"g.kp": 1}) == (
        "d.toml: blocks.g.kp: unknown parameter (did you mean 'k'?); parameters of Gain: "
        "k, unit, rate"
    )
    assert _err(GOOD, {"simulation.dt": 0}) == "d.toml: simulation.dt: must be > 0, got 0.0"
    assert _err(GOOD, {"k": 1}) == (
        "d.toml: override 'k': expected 'block.parameter' or 'simulation.key'"
    )


def test_wiring_errors_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "w.toml"
    path.write_text(GOOD.replace('"ref.y -> g.u"', '"ref.y -> g.v"'))
    with pytest.raises(DiagramError) as info:
        load_diagram(path)
    assert str(info.value) == (
        f"{path}: connection 'ref.y -> g.v': block 'g' has no port 'v'; ports: u, y"
    )
    path.write_text(GOOD.replace('connections = ["ref.y -> g.u"]', "connections = []"))
    with pytest.raises(DiagramError) as info:
        load_diagram(path).build()
    assert str(info.value) == f"{path}: input 'g.u' is not connected"


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load_diagram(tmp_path / "none.toml")
    assert str(info.value) == f"{tmp_path / 'none.toml'}: no such diagram file"


def test_settings_and_text_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    d = load_diagram(path)
    assert d.settings.t_end == 1.0
    assert d.settings.dt == 0.25
    assert d.text == GOOD
    assert d.file == str(path)
    r = simulate(d)
    assert r.metadata["diagram_text"] == GOOD


def test_paths_are_relative_to_the_diagram_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "ref.csv").write_text("t,q\n0,0\n1,2\n")
    (tmp_path / "d.toml").write_text(
        "connections = []\n[simulation]\nt_end = 1.0\ndt = 0.5\n"
        '[blocks.ref]\ntype = "Table"\nfile = "data/ref.csv"\nmethod = "linear"\n'
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    r = simulate(load_diagram(Path("..") / "d.toml"))
    np.testing.assert_array_equal(r["ref.y"][:, 0], [0.0, 1.0, 2.0])


def test_errors_found_when_blocks_are_set_up_name_the_file_and_key() -> None:
    text = (
        'connections = ["c.y -> s.u"]\n[blocks.c]\ntype = "Constant"\nvalue = [1.0, 2.0]\n'
        '[blocks.s]\ntype = "Saturation"\nlower = 2.0\nupper = 1.0\n'
    )
    with pytest.raises(ConfigError) as info:
        loads_diagram(text, file="d.toml").build()
    assert str(info.value).startswith("d.toml: blocks.s.lower: ")


MODELS = Path(__file__).resolve().parents[2] / "models" / "diagrams"


def _numeric(value: object) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, list):
        return bool(value) and all(_numeric(v) for v in value)
    return isinstance(value, int | float)


def _quoted(value: object) -> object:
    return [_quoted(v) for v in value] if isinstance(value, list) else str(value)


@pytest.mark.parametrize("name", ["servo_step", "arm_quintic"])
def test_a_quoted_number_is_refused_wherever_a_number_is_expected(name: str) -> None:
    """``kp = "1691"`` was read as 1691 (issue 19): every numeric parameter of the shipped
    diagrams, given as strings instead, is an error naming its key."""
    import tomllib

    path = MODELS / f"{name}.toml"
    blocks = tomllib.loads(path.read_text())["blocks"]
    cases = [
        (b, p, v)
        for b, tab in blocks.items()
        for p, v in tab.items()
        if p != "rate" and _numeric(v)
    ]
    assert len(cases) >= 8
    for b, p, v in cases:
        with pytest.raises(ConfigError) as info:
            load_diagram(path, {f"{b}.{p}": _quoted(v)})
        assert f": blocks.{b}.{p}: must be a number" in str(info.value), (b, p)
        assert "(write numbers without quotes)" in str(info.value)


def test_a_quoted_gain_in_a_file_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    from cosim.cli import main

    path = tmp_path / "d.toml"
    path.write_text(GOOD.replace("k = 2.0", 'k = "1691"'))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"cosim: error: {path}: blocks.g.k: must be a number or an array of numbers, got the "
        "string '1691' (write numbers without quotes)\n"
    )


def test_an_arm_is_named_or_a_path_relative_to_the_diagram(tmp_path: Path) -> None:
    """``--set 'arm.model="ur5e_motors"'`` read the name as a file next to the diagram, and a
    copied diagram lost its ``../arms/…`` (issue 19): a bare name is a shipped arm, a path
    is relative to the diagram file, and a missing one says both."""
    main_job = MODELS / "arm_quintic.toml"
    from cosim.robot.model import load_arm_model

    for name in ("ur5e_motors", "ur5e_mdh"):
        model = load_diagram(main_job, {"arm.model": name})["arm"].model
        assert model.name == load_arm_model(name).name
    copy = tmp_path / "elsewhere" / "mine.toml"
    copy.parent.mkdir()
    copy.write_text(main_job.read_text())
    assert load_diagram(copy)["arm"].model.name == load_diagram(main_job)["arm"].model.name
    # a path is the diagram's: a file next to the copy is found, a missing one is reported
    (copy.parent / "my_arm.toml").write_text((MODELS.parent / "arms" / "ur5e.toml").read_text())
    assert load_diagram(copy, {"arm.model": "my_arm.toml"})["arm"].model.has_motors is False
    with pytest.raises(ConfigError) as info:
        load_diagram(copy, {"arm.model": "../arms/ur5e_motors.toml"})
    assert str(info.value) == (
        f"{copy}: blocks.arm.model: {copy.parent}/../arms/ur5e_motors.toml: no such arm file; "
        "a shipped arm is named without a path (ur5e, ur5e_mdh, ur5e_motors); a path is "
        "relative to the diagram file"
    )
    with pytest.raises(ConfigError, match=r"blocks.arm.model: unknown arm 'ur6'; shipped arms"):
        load_diagram(copy, {"arm.model": "ur6"})
