"""``cosim verify ik``: the report, its pass/fail logic, the figures and the command line."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.robot.arm import Arm
from cosim.robot.model import ArmModel
from cosim.verify.ik import random_configurations, verify_ik

ARMS = Path(__file__).resolve().parents[2] / "models" / "arms"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def arm() -> Arm:
    return Arm.load("ur5e")


def test_report_passes_and_writes_the_figures(arm: Arm, tmp_path: Path) -> None:
    report = verify_ik(arm, samples=200, seed=3, out=tmp_path / "figs")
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
