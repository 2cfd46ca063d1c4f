"""The drawing process ``cosim run`` starts before the run: a call's value or error comes
back, a process that is gone is said so, the figures it draws are the files drawn in this
process byte for byte, and one failing figure names its file while the others are still
written (drawn here, on forked workers, and in the drawing process)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from cosim.cli.run import draw_run_figures
from cosim.core.results import Results
from cosim.errors import InputError
from cosim.figures._process import DrawingProcess, ProcessGoneError
from cosim.figures.tracking import save_tracking_figures, tcp_reference
from cosim.robot.kinematics import fk
from cosim.robot.model import load_arm_model

FIGURES = ["joint_tracking.png", "tracking_error.png", "joint_torques.png", "tcp_path.png"]


def _arm_run(n: int = 121) -> Results:
    """A made-up arm run: q lagging a smooth q_ref, torques, the pose from FK."""
    t = np.linspace(0.0, 1.2, n)
    ref = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]) + 0.2 * np.sin(
        np.outer(t, np.arange(1, 7))
    )
    q = ref - 0.01 * np.outer(np.sin(2 * t), np.ones(6))
    tau = np.outer(np.cos(t), [90.0, -110.0, 50.0, 15.0, -8.0, 4.0])
    pose = fk(load_arm_model("ur5e"), q).reshape(n, 16)
    columns = {"planner.q": ref, "arm.q": q, "arm.pose": pose, "servo.tau": tau}
    signals, offset = {}, 0
    for key, block in columns.items():
        signals[key] = (offset, block.shape[1])
        offset += block.shape[1]
    data = np.column_stack(list(columns.values()))
    return Results(t, data, signals, metadata={"diagram": "made_up"})


def _double(x: float) -> float:
    return 2.0 * x


def _refuse(name: str) -> None:
    raise InputError(f"no such thing: {name}")


def _save_with_reference(r: Results, directory: Path, reference_path: tuple) -> list[Path]:
    return save_tracking_figures(r, directory, reference_path=reference_path)


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.fixture
def drawing():  # type: ignore[no-untyped-def]
    process = DrawingProcess.start()
    if process is None:
        pytest.skip("this process runs threads: no drawing process")
    yield process
    process.close()


def test_a_call_returns_its_value_and_raises_its_error_here(drawing: DrawingProcess) -> None:
    assert drawing.call(_double, 21.0) == 42.0
    with pytest.raises(InputError, match="no such thing: x"):
        drawing.call(_refuse, "x")
    assert drawing.call(_double, 1.5) == 3.0  # still answering after an error


def test_a_process_that_died_is_said_so_and_close_returns(drawing: DrawingProcess) -> None:
    with pytest.raises(ProcessGoneError, match="the drawing process ended"):
        drawing.call(_die)
    drawing.close()  # reaps it; no hang


def test_the_run_figures_drawn_there_are_the_files_drawn_here(
    drawing: DrawingProcess, tmp_path: Path
) -> None:
    r = _arm_run()
    there = draw_run_figures(r, tmp_path / "there", drawing)
    here = draw_run_figures(r, tmp_path / "here")
    assert [p.name for p in there] == [p.name for p in here] == FIGURES
    for a, b in zip(there, here, strict=True):
        assert a.parent == tmp_path / "there"
        assert a.read_bytes() == b.read_bytes(), a.name


@pytest.mark.parametrize("jobs", [1, 2])
def test_one_failing_figure_names_its_file_and_the_others_are_written(
    tmp_path: Path, jobs: int
) -> None:
    r = _arm_run()
    wrong = ("fk(planner.q)", np.zeros((3, 3)))  # not the run's length: tcp_path refuses it
    with pytest.raises(InputError, match=r"tcp_path\.png: reference_path: expected positions"):
        save_tracking_figures(r, tmp_path, jobs=jobs, reference_path=wrong)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(set(FIGURES) - {"tcp_path.png"})


def test_a_failing_figure_in_the_drawing_process_is_raised_here(
    drawing: DrawingProcess, tmp_path: Path
) -> None:
    r = _arm_run()
    name, path = tcp_reference(r)
    assert name == "fk(planner.q)"
    np.testing.assert_allclose(path, fk(load_arm_model("ur5e"), r["planner.q"])[:, :3, 3])
    with pytest.raises(InputError, match=r"tcp_path\.png"):
        drawing.call(_save_with_reference, r, tmp_path, (name, path[:5]))
