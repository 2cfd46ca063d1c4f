"""A full disk: every results and figure write names its file (issue 21).

The disk is a 64 kB tmpfs mounted by the test, filled up before the write; where mounting
is not allowed (not root, no CAP_SYS_ADMIN) the tests are skipped.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.cli import main as cli
from cosim.errors import OutputError

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def full_disk(tmp_path: Path, full_tmpfs: Callable[[Path], Path]) -> Path:
    """A mounted tmpfs of 64 kB with no space left on it."""
    return full_tmpfs(tmp_path / "disk")


def test_results_that_do_not_fit_name_their_file(
    full_disk: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    diagram = "models/diagrams/servo_step.toml"
    # in-process: the run is made, and writing its results fails
    args = ["run", diagram, "--out", str(full_disk), "--no-plot", "--engine", "interpreted"]
    code = cli([*args, "--no-supervise"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.splitlines()[-1] == (  # after the progress bar
        f"cosim: error: {full_disk / 'servo_step.npz'}: could not write: No space left on device"
    )
    # supervised (the default): the record's space is reserved before the first tick
    code = cli(args)
    err = capsys.readouterr().err
    assert code == 2
    record = full_disk / "servo_step.record"
    assert err.splitlines()[-1].startswith("cosim: error: cannot reserve ")
    assert err.splitlines()[-1].endswith(
        f"for the run's record at {record}: No space left on device"
    )


def test_a_figure_that_does_not_fit_names_its_file(full_disk: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.figures import style

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    target = full_disk / "line.png"
    try:
        with pytest.raises(OutputError) as info:
            style.save(fig, target)
    finally:
        plt.close(fig)
    assert str(info.value) == f"{target}: could not write: No space left on device"
    assert info.value.errno == errno.ENOSPC
