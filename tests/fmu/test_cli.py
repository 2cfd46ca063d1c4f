"""`cosim fmu build|info|validate`: output, exit codes and error messages word for word."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from cosim.cli import main


def test_build_prints_each_fmu_and_keeps_up_to_date_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fmu", "build", "feedthrough", "typed", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"built       {tmp_path / 'feedthrough.fmu'}",
        f"built       {tmp_path / 'typed.fmu'}",
    ]
    assert main(["fmu", "build", "typed", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"up to date  {tmp_path / 'typed.fmu'}"]
    assert main(["fmu", "build", "servo", "--fmi", "3", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"built       {tmp_path / 'servo_fmi3.fmu'}"]


def test_build_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fmu", "build", "servo", "srvo", "--out", str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # nothing built: every name is checked first
    assert err == (
        "cosim: error: unknown FMU 'srvo' (did you mean 'servo'?); available: bouncing_ball, "
        "dahlquist, faulty, feedthrough, me_only, servo, stair, typed, vanderpol\n"
    )
    assert main(["fmu", "build", "typed", "--fmi", "3"]) == 2
    assert capsys.readouterr().err == (
        "cosim: error: FMU 'typed' has no FMI 3.0 model "
        "description (modelDescription3.xml); FMI 3.0 builds: "
        "bouncing_ball, dahlquist, faulty, servo, stair, vanderpol\n"
    )
    assert main(["fmu", "build", "--fmi", "4"]) == 2
    assert "argument --fmi: invalid choice: 4" in capsys.readouterr().err


def test_info_reports_variables_capabilities_and_dependencies(
    fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fmu", "info", str(fmus["servo"])]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "servo.fmu: FMI 2.0 Co-Simulation, model 'servo' (identifier servo)"
    assert lines[1].startswith("  guid          {")
    assert (
        "  capabilities  canInterpolateInputs, canGetAndSetFMUstate, canSerializeFMUstate, "
        "canHandleVariableCommunicationStepSize; maxOutputDerivativeOrder 0"
    ) in lines
    assert "variables (22)" in lines
    header = lines.index("variables (22)") + 1
    assert lines[header].split() == [
        "name",
        "causality",
        "variability",
        "type",
        "start",
        "unit",
        "description",
    ]
    assert lines[header + 1].split()[:6] == ["u", "input", "continuous", "Real", "0", "N.m"]
    assert lines[-5:] == [
        "output dependencies (direct feedthrough)",
        "  tau      <- u, q, qd",
        "  theta    <- none (state only)",
        "  omega    <- none (state only)",
        "  current  <- u",
    ]


def test_info_and_validate_errors_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope.fmu"
    assert main(["fmu", "info", str(missing)]) == 2
    assert capsys.readouterr().err == f"cosim: error: {missing}: no such file\n"
    junk = tmp_path / "junk.fmu"
    junk.write_text("junk")
    assert main(["fmu", "validate", str(junk)]) == 2
    assert capsys.readouterr().err == f"cosim: error: {junk}: not an FMU (not a zip archive)\n"
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("readme.txt", "no model description")
    assert main(["fmu", "info", str(empty)]) == 2
    assert capsys.readouterr().err == (
        f"cosim: error: {empty}: no modelDescription.xml in the archive\n"
    )


def test_validate_exit_codes(
    fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fmu", "validate", str(fmus["servo"])]) == 0
    assert capsys.readouterr().out == f"{fmus['servo']}: no problems found\n"
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmus["feedthrough"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(
                    b'<Real start="0"/></ScalarVariable>', b"<Real/></ScalarVariable>", 1
                )
            zout.writestr(item.filename, data)
    assert main(["fmu", "validate", str(broken)]) == 1
    assert capsys.readouterr().out.splitlines() == [
        f'{broken}: Variable "u1" (line 18) has no start value.',
        f"{broken}: 1 problem found",
    ]


def test_every_action_has_help_with_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    for action in ([], ["build"], ["info"], ["validate"]):
        with pytest.raises(SystemExit) as done:
            main(["fmu", *action, "--help"])
        assert done.value.code == 0
        assert "cosim fmu " in capsys.readouterr().out.split("example")[-1]
