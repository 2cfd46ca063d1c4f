"""Every option the README's command synopsis lists is accepted by the real parser (issue 19:
``cosim verify dynamics --out DIR`` was listed and refused)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from cosim.cli import UsageError, build_parser

ROOT = Path(__file__).resolve().parents[2]

#: placeholders the synopsis uses for positional arguments, and a value that parses for each
POSITIONALS = {"DIAGRAM": "d.toml", "RESULTS": "r.npz", "PATH": "x.fmu"}
#: candidate values for an option's argument, tried in order until one parses
VALUES = (
    "1",
    "0.001",
    "jacobi",
    "pid.kp=1:2:1",
    "pid.kp=±1%",
    "x=1",
    "itae",
    "tcp://127.0.0.1:1",
    "x",
)


def synopsis_commands() -> list[tuple[list[str], list[str], dict[str, str]]]:
    """(command words, positional values, options) of each synopsis entry of the README."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## The command line", 1)[1]
    block = re.search(r"```\n(.*?)```", section, flags=re.S)
    assert block is not None
    entries: list[str] = []
    for line in block.group(1).splitlines():
        if line.startswith("cosim "):
            entries.append(line)
        elif line.strip():
            entries[-1] += " " + line.strip()
    out = []
    for entry in entries:
        entry = re.split(r"\s{3,}", entry)[0]  # drop the right-hand remark
        words = entry.split()[1:]
        command = [words[0]]
        rest = words[1:]
        if rest and re.fullmatch(r"[a-z]+(\|[a-z]+)*", rest[0]):
            command.append(rest.pop(0).split("|")[0])  # verify ik|dynamics, fmu build
        tokens = [w.strip("[]") for w in rest]
        positionals = [
            POSITIONALS[w]
            for i, w in enumerate(tokens)
            if w in POSITIONALS and (i == 0 or not tokens[i - 1].startswith("-"))
        ]
        options: dict[str, str] = {}  # option -> the first value the synopsis shows
        for i, w in enumerate(tokens):
            if re.fullmatch(r"--?[a-z][a-z-]*", w):
                shown = tokens[i + 1] if i + 1 < len(tokens) else ""
                options[w] = shown.split("|")[0] if "|" in shown else ""
        out.append((command, positionals, options))
        if command[0] == "verify":  # both checks take the same options
            out.append((["verify", "dynamics"], positionals, options))
    return out


def _parses(parser: argparse.ArgumentParser, argv: list[str]) -> bool:
    try:
        parser.parse_args(argv)
    except (UsageError, SystemExit):
        return False
    return True


CASES = [
    pytest.param(command, positionals, option, shown, id=f"{' '.join(command)} {option}")
    for command, positionals, options in synopsis_commands()
    for option, shown in options.items()
]


def test_the_synopsis_is_found() -> None:
    commands = {tuple(c) for c, _, _ in synopsis_commands()}
    assert {("run",), ("check",), ("tune",), ("verify", "ik"), ("verify", "dynamics")} <= commands
    assert len(CASES) > 40


@pytest.mark.parametrize(("command", "positionals", "option", "shown"), CASES)
def test_every_listed_option_parses(
    command: list[str], positionals: list[str], option: str, shown: str
) -> None:
    parser = build_parser()
    base = [*command, *positionals]
    if command == ["diagram"] and option != "-o":
        base += ["-o", "d.svg"]
    if command == ["animate"] and option != "-o":
        base += ["-o", "a.gif"]
    values = [shown, *VALUES] if shown else VALUES
    tried = [[*base, option]] + [[*base, option, v] for v in values]
    assert any(_parses(parser, argv) for argv in tried), f"cosim {' '.join(base)} {option}"


def _helps(parser: argparse.ArgumentParser) -> list[str]:
    texts = [parser.format_help()]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                texts += _helps(sub)
    return texts


def test_every_file_a_help_example_names_exists() -> None:
    """``cosim tune --help``'s example wrote to models/diagrams/arm_pid.toml, which does not
    exist (issue 19)."""
    paths = {p for text in _helps(build_parser()) for p in re.findall(r"models/[\w/]+\.toml", text)}
    assert "models/diagrams/arm_quintic.toml" in paths
    assert [p for p in sorted(paths) if not (ROOT / p).is_file()] == []


def test_the_main_job_recipe_commands_check(capsys, monkeypatch) -> None:
    """The README's recipe for changing the main job: its example edit builds, and the
    payload line gives the gravity torque the shipped u0 and tau0 hold without payload."""
    import shlex
    import tomllib

    import numpy as np

    import cosim
    from cosim.cli import main

    text = (ROOT / "README.md").read_text()
    section = text.split("### Changing the main job", 1)[1].split("\n### ", 1)[0]
    commands = re.findall(r"`(cosim run [^`]+)`", section)
    assert commands
    monkeypatch.chdir(ROOT)
    for command in commands:
        argv = shlex.split(command)[1:]
        argv[0] = "check"
        assert main(argv) == 0, command
    capsys.readouterr()
    blocks = tomllib.loads((ROOT / "models/diagrams/arm_quintic.toml").read_text())["blocks"]
    g = cosim.Arm.load("ur5e_motors").gravity(np.array(blocks["arm"]["q0"]))
    np.testing.assert_allclose(blocks["pid"]["u0"], g, atol=1e-5)
    np.testing.assert_allclose(blocks["servo"]["tau0"], g, atol=1e-5)
