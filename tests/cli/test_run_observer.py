"""The summary of ``cosim run`` is an observer of the run (issue 17), and a figure that does
not fit on the disk does not hide the ``results`` line (issue 21).

The summary observer (:class:`cosim.cli.run.RunSummary`) saves the results file and prints
the summary at the run's end; the figures come after it. A figure write that fails (a full
disk, simulated here for the figures only: the results file is written by numpy, the
figures by matplotlib's savefig) is one error line naming the figure, exit code 2, after
the ``results`` line, and the results file stays.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.cli import main
from cosim.cli.run import RunSummary
from cosim.config import load_diagram
from cosim.core.master import Run
from cosim.core.results import Results
from tests.cli.test_run_check import BLOWUP, ROOT, SERVO


def test_the_summary_is_an_observer_of_a_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Attached to a Run made without the command line, it saves and prints at the end:
    nothing before the last tick, then the summary of that run's results."""
    report = RunSummary(tmp_path / "servo.npz")
    with load_diagram(SERVO) as diagram:
        run = Run(diagram, engine="interpreted", observers=[report])
        assert report in run.observers
        run.step(500)
        assert capsys.readouterr().out == ""
        assert not (tmp_path / "servo.npz").exists()
        run.step()
        out = capsys.readouterr().out.splitlines()
    saved = Results.load(tmp_path / "servo.npz")
    assert report.saved == tmp_path / "servo.npz"
    assert report.failure is None
    assert len(saved) == 1001
    assert saved.complete
    assert out[0] == "diagram   servo_tf  (" + str(SERVO) + ")"
    assert out[1] == "blocks    4: ref, joint, err, ctl"
    results = [line for line in out if line.startswith("results ")]
    assert results == [f"results   {tmp_path / 'servo.npz'}  (1001 samples x 4 columns)"]
    step = out[-1]
    assert step.startswith("step      joint.y following ref.y: rise ")
    assert "overshoot" in step


def test_cosim_run_prints_its_summary_from_the_observer(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The command registers the summary on the run: the summary lines come from the
    observer's on_end (called with the run it observes), then the figures line."""
    seen: list[Any] = []
    original = RunSummary.on_end

    def spy(self: RunSummary, run: Any, results: Any) -> None:
        seen.append((self in run.observers, run.done))
        original(self, run, results)

    monkeypatch.setattr(RunSummary, "on_end", spy)
    code = main(["run", str(SERVO), "--out", str(tmp_path), "--no-supervise"])
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    assert seen == [(True, True)]
    names = [line.split()[0] for line in out]
    assert names == ["diagram", "blocks", "scheme", "run", "results", "step", "figures"]
    r = Results.load(tmp_path / "servo_tf.npz")
    assert out[4] == f"results   {tmp_path / 'servo_tf.npz'}  ({len(r)} samples x 4 columns)"
    figures = out[-1].removeprefix("figures   ").split(", ")
    assert figures == [str(tmp_path / "servo_tf" / f) for f in ("step_response.png", "signals.png")]
    assert all(Path(f).stat().st_size > 0 for f in figures)


def test_a_failed_run_is_summarised_by_the_observer_with_its_partial_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "blowup.toml"
    path.write_text(BLOWUP)
    code = main(["run", str(path), "--out", str(tmp_path), "--no-plot", "--no-supervise"])
    captured = capsys.readouterr()
    assert code == 1
    assert f"results   {tmp_path / 'blowup.npz'}  (2 samples x 2 columns)  INCOMPLETE" in (
        captured.out.splitlines()
    )
    assert captured.err.startswith("cosim: error: block 'i' output 'y' is inf at tick 2")
    assert not Results.load(tmp_path / "blowup.npz").complete


def _no_space_for_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every figure write fails as on a full disk (numpy's results writes are untouched)."""
    from matplotlib.figure import Figure

    def full(self: Any, fname: Any, *args: Any, **kwargs: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full)


@pytest.mark.parametrize("supervised", [False, True])
@pytest.mark.parametrize("diagram", ["servo_tf", "arm_quintic"])
def test_a_figure_that_does_not_fit_comes_after_the_results_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    supervised: bool,
    diagram: str,
) -> None:
    """servo_tf draws in this process, arm_quintic's four figures on forked workers: both
    print the results line, then one error line naming the first figure, exit 2."""
    _no_space_for_figures(monkeypatch)
    path = ROOT / "models" / "diagrams" / f"{diagram}.toml"
    args = ["run", str(path), "--out", str(tmp_path), *([] if supervised else ["--no-supervise"])]
    code = main(args)
    captured = capsys.readouterr()
    assert code == 2
    results = tmp_path / f"{diagram}.npz"
    out = captured.out.splitlines()
    assert any(line.startswith(f"results   {results}  (") for line in out)
    assert not any(line.startswith("figures ") for line in out)
    first = "step_response" if diagram == "servo_tf" else "joint_tracking"
    assert captured.err.splitlines()[-1] == (
        f"cosim: error: {tmp_path / diagram / first}.png: could not write: No space left on device"
    )
    r = Results.load(results)  # the results file stays, complete
    assert r.complete
    assert np.all(np.isfinite(r.data))


@pytest.fixture
def full_figure_dir(tmp_path: Path, full_tmpfs: Callable[[Path], Path]) -> Path:
    """OUT with a full 64 kB tmpfs mounted as OUT/servo_tf, the figures' directory (the
    results go to OUT, which has room); skipped where mounting is not allowed."""
    out = tmp_path / "out"
    full_tmpfs(out / "servo_tf")
    return out


def test_a_full_disk_for_the_figures_keeps_the_results(
    full_figure_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", str(SERVO), "--out", str(full_figure_dir)])
    captured = capsys.readouterr()
    assert code == 2
    results = full_figure_dir / "servo_tf.npz"
    assert f"results   {results}  (1001 samples x 4 columns)" in captured.out.splitlines()
    assert captured.err.splitlines()[-1] == (
        f"cosim: error: {full_figure_dir / 'servo_tf' / 'step_response.png'}: could not write:"
        " No space left on device"
    )
    assert Results.load(results).complete
