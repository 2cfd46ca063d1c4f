"""Hostile input to the command line: each is one line on stderr and exit 2, never a
traceback, and nothing from the input reaches the terminal unescaped."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import printable

ROOT = Path(__file__).resolve().parents[2]
SERVO_STEP = ROOT / "models" / "diagrams" / "servo_step.toml"


def _error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_printable_escapes_every_control_character() -> None:
    text = "a\x1b[31mred\x07\tb\nc\rd\x9b2J\u202egnp.exe\x00"
    shown = printable(text)
    assert shown == "a\\x1b[31mred\\x07\\tb\\nc\\rd\\x9b2J\\u202egnp.exe\\x00"
    assert all(ch.isprintable() for ch in shown)
    assert printable("z [m] · rad·s² ok") == "z [m] · rad·s² ok"  # printable text is kept


def test_a_control_character_in_a_toml_key_is_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n"evil\\u001b]0;owned\\u0007key" = 1\n')
    line = _error(capsys, ["check", str(bad)])
    assert "\x1b" not in line
    assert "\x07" not in line
    assert "evil\\x1b]0;owned\\x07key" in line
    assert line.startswith(f"cosim: error: {bad}: evil")


@pytest.mark.parametrize("opener", ["[", "{a = "])
def test_toml_nested_thousands_deep_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], opener: str
) -> None:
    deep = tmp_path / "deep.toml"
    closer = "]" if opener == "[" else "}"
    deep.write_text(f"name = {opener * 5000}1{closer * 5000}\n")
    line = _error(capsys, ["check", str(deep)])
    assert line == f"cosim: error: {deep}: malformed TOML: arrays or tables nested too deeply"


def test_an_override_nested_thousands_deep_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    line = _error(capsys, ["check", str(SERVO_STEP), "--set", "pid.kp=" + "[" * 5000])
    assert line.endswith("override 'pid.kp': the value is nested too deeply")
