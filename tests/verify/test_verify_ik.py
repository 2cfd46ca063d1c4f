"""``cosim verify ik``: the report, its pass/fail logic, the figures and the command line."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import cosim.verify.ik
from cosim.cli import main
from cosim.figures.kinematics import ik_report_figures
from cosim.robot.arm import Arm
from cosim.robot.model import ArmModel
from cosim.verify.ik import FIGURES, random_configurations, verify_ik

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


def test_report_passes_and_writes_the_figures(arm: Arm, tmp_path: Path) -> None:
    report = ik_report_figures(arm, verify_ik(arm, samples=200, seed=3), tmp_path / "figs")
    assert report.passed
    assert report.samples == 200
    assert report.closed_form is not None
    assert report.closed_form_solved == 1.0
    assert report.closed_form.position[2] <= 1e-10
    assert report.closed_form.orientation[2] <= 1e-10
    assert 1.0 <= report.closed_form_solutions <= 8.0
    assert report.numerical_success >= 0.999
    assert report.numerical.position[2] <= 1e-10
    assert report.numerical.orientation[2] <= 1e-9
    names = sorted(p.name for p in report.figures)
    assert names == ["arm_poses.png", "ik_convergence.png", "ik_error_histogram.png"]
    # the list the command line checks before the run is the list written
    assert names == sorted(FIGURES) == sorted(p.name for p in (tmp_path / "figs").iterdir())
    for p in report.figures:
        assert p.read_bytes()[:8] == PNG
        assert p.stat().st_size > 10_000
    text = report.table()
    assert text.startswith("cosim verify ik: UR5e, 200 random configurations, seed 3")
    assert "closed form (ik_all)     position [m]" in text
    assert "numerical (ik from q0)   position [m]" in text
    assert text.endswith("PASSED")


def test_report_is_deterministic(arm: Arm) -> None:
    a = verify_ik(arm, samples=30, seed=4)
    b = verify_ik(arm, samples=30, seed=4)
    assert a.figures == []
    strip = lambda r: r.table().split("\n", 1)[1]  # noqa: E731 -- drop the timing line
    assert strip(a) == strip(b)
    assert strip(a) != strip(verify_ik(arm, samples=30, seed=5))


def test_random_configurations_respect_the_limits(arm: Arm) -> None:
    q = random_configurations(arm, 5000, 1)
    assert np.all(q >= arm.model.q_min)
    assert np.all(q <= arm.model.q_max)
    assert np.abs(q[:, 2]).max() <= np.pi  # the elbow within its physical range
    assert np.abs(q[:, 0]).max() > 6.0  # the others over the full ±2π


class _BrokenClosedForm(Arm):
    """An arm whose ik_all returns solutions perturbed by 1e-6 rad: the check must fail."""

    def ik_all(self, T, q6=0.0, *, with_reason=False):  # type: ignore[no-untyped-def, override]
        sols = super().ik_all(T, q6, with_reason=with_reason)
        return [s + 1e-6 for s in sols] if isinstance(sols, list) else sols + 1e-6


def test_report_fails_when_closed_form_solutions_are_wrong(arm: Arm) -> None:
    report = verify_ik(_BrokenClosedForm(arm.model), samples=20, seed=1)
    assert report.closed_form_solved == 0.0
    assert not report.passed
    assert report.table().endswith("FAILED")


class _WeakNumerical(Arm):
    """An arm whose numerical IK stops after 3 iterations without restarts."""

    def ik(self, T, q0, **options):  # type: ignore[no-untyped-def, override]
        return super().ik(T, q0, max_iterations=3, restarts=0)


def test_report_fails_when_numerical_ik_falls_short(arm: Arm) -> None:
    report = verify_ik(_WeakNumerical(arm.model), samples=20, seed=1)
    assert report.numerical_success < 0.5
    assert not report.passed


def test_non_ur_arm_skips_the_closed_form(tmp_path: Path) -> None:
    with (ARMS / "ur5e.toml").open("rb") as fh:
        raw = tomllib.load(fh)
    raw["dh"]["a"][0] = 0.05  # a shoulder offset: not UR-type
    report = verify_ik(Arm(ArmModel.from_dict(raw, file="offset.toml")), samples=20, seed=2)
    assert report.closed_form is None
    assert "closed form skipped: offset.toml: dh: closed-form IK needs a UR-type chain" in (
        report.table()
    )
    assert report.numerical_success >= 0.95


@pytest.mark.slow
def test_cli_verify_ik_writes_pngs_and_exits_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "verify-ik"
    code = main(["verify", "ik", "--samples", "60", "--seed", "2", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0
    assert "cosim verify ik: UR5e, 60 random configurations, seed 2" in captured.out
    assert captured.out.rstrip().endswith("PASSED")
    assert sorted(p.name for p in out.glob("*.png")) == [
        "arm_poses.png",
        "ik_convergence.png",
        "ik_error_histogram.png",
    ]


@pytest.mark.slow
def test_cli_verify_ik_modified_dh_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["verify", "ik", "--arm", str(ARMS / "ur5e_mdh.toml"), "--samples", "30",
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    assert "UR5e (modified D-H), 30 random configurations" in capsys.readouterr().out


def test_cli_verify_ik_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "ik", "--samples", "0"]) == 2
    assert "must be >= 1, got 0" in capsys.readouterr().err
    assert main(["verify", "ik", "--arm", "no_such_arm.toml"]) == 2
    assert "no_such_arm.toml: no such arm file" in capsys.readouterr().err


@pytest.mark.parametrize("check", ["ik", "dynamics"])
def test_cli_unknown_arm_lists_the_shipped_arms(
    check: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["verify", check, "--arm", "ur6", "--samples", "5"]) == 2
    captured = capsys.readouterr()
    assert captured.err == (
        "cosim: error: unknown arm 'ur6'; shipped arms: ur5e, ur5e_mdh, ur5e_motors "
        "(or give a path to an arm file)\n"
    )
    assert captured.out == ""


@pytest.mark.parametrize("where", ["file", "below_a_file", "directory_where_a_figure_goes"])
def test_cli_verify_ik_refuses_an_out_it_cannot_write_before_the_run(
    where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """One line, exit 2, and nothing computed: the check comes before the draw."""
    calls: list[object] = []
    monkeypatch.setattr(cosim.verify.ik, "verify_ik", lambda *a, **k: calls.append(a))
    blocker = tmp_path / "afile"
    blocker.write_text("not a directory")
    if where == "file":
        out, message = (
            blocker,
            f"--out '{blocker}': cannot create the output directory (File exists)",
        )
    elif where == "below_a_file":
        out = blocker / "sub"
        message = f"--out '{out}': cannot create the output directory (Not a directory)"
    else:
        out = tmp_path / "out"
        (out / "ik_convergence.png").mkdir(parents=True)  # a figure's place is taken
        message = (
            f"--out '{out / 'ik_convergence.png'}': cannot write the output file (Is a directory)"
        )
    assert main(["verify", "ik", "--samples", "5", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"cosim: error: {message}\n"
    assert captured.out == ""
    assert calls == []
    assert not [p for p in tmp_path.rglob("*.png") if p.is_file()]
