"""``cosim run`` survives its units: an FMU that crashes, aborts, exits or hangs in doStep
or in its set-up, SIGINT, SIGTERM and ``kill -9`` of ``cosim run`` itself leave the
results up to the last committed tick, readable, and equal to the same rows of a normal
in-process run; the one error line names the block, the FMI call and the time.

The FMU is built from tests/fmu/hostile (C, gcc); its input ``trigger`` (the Constant
``sel``) chooses what doStep does from t = 0.5 s on: 0 nothing, 1 SIGSEGV, 2 abort(),
3 exit(0), 4 a hang; its parameter ``mode`` 5 hangs and 6 crashes in
fmi2ExitInitializationMode; HOSTILE_INSTANTIATE=K in the environment makes
fmi2Instantiate do what mode K does.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.config import load_diagram
from cosim.core.master import simulate
from cosim.core.results import Results, load_partial
from cosim.errors import InputError
from cosim.fmu.build import build

ROOT = Path(__file__).resolve().parents[2]
HOSTILE = ROOT / "tests" / "fmu" / "hostile"

OK, SEGV, ABORT, EXIT, HANG = 0, 1, 2, 3, 4


@pytest.fixture(scope="module")
def diagram(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    fmu = build("hostile", folder, 2, models=HOSTILE)
    path = folder / "hostile.toml"
    path.write_text(
        textwrap.dedent(
            f"""\
            name = "hostile"
            connections = ["c.y -> f.u", "sel.y -> f.trigger"]

            [simulation]
            t_end = 1.0
            dt = 0.01

            [blocks.c]
            type = "Constant"
            value = 1.5

            [blocks.sel]
            type = "Constant"
            value = 0.0

            [blocks.f]
            type = "FMU"
            path = "{fmu}"
            inputs = ["u", "trigger"]
            outputs = ["y"]
            """
        )
    )
    return path


@pytest.fixture(scope="module")
def normal(diagram: Path) -> Results:
    """The same diagram with trigger 0, run in this process by the library."""
    return simulate(load_diagram(diagram, {"sel.value": 0.0}), engine="interpreted")


def _cli(diagram: Path, out: Path, *extra: str, engine: str = "interpreted") -> list[str]:
    return [sys.executable, "-m", "cosim", "run", str(diagram), "--out", str(out), "--no-plot",
            "--engine", engine, *extra]  # fmt: skip


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), **extra}


def _error_line(stderr: str) -> str:
    """The one ``cosim: error:`` line (and no traceback)."""
    errors = [ln for ln in stderr.splitlines() if ln.startswith("cosim: error:")]
    assert len(errors) == 1, stderr
    assert "Traceback" not in stderr
    return errors[0]


def _sigint_default() -> None:
    """Ctrl-C's default in the child even when the tests run with SIGINT ignored (a
    background job): Python then turns it into KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _assert_prefix(result: Results, normal: Results, before: float) -> None:
    """Incomplete, some rows kept, all before ``before``, each equal to the normal run's
    (the trigger's column aside)."""
    assert not result.complete
    m = len(result)
    assert 0 < m < len(normal)
    assert result.time[-1] < before
    assert result.names == normal.names
    np.testing.assert_array_equal(result.time, normal.time[:m])
    for name in normal.names:  # the trigger aside, which is what differs
        if name != "sel.y":
            np.testing.assert_array_equal(result[name], normal[name][:m], err_msg=name)


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
@pytest.mark.parametrize(
    ("kind", "said"),
    [
        (SEGV, "block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t = 0.5 s"),
        (ABORT, "block 'f' (FMU) crashed with SIGABRT in fmi2DoStep near t = 0.5 s"),
        (EXIT, "block 'f' (FMU) ended the process (exit code 0) in fmi2DoStep near t = 0.5 s"),
    ],
)
def test_a_crashing_fmu_fails_the_run_in_one_line_and_keeps_its_results(
    diagram: Path, normal: Results, tmp_path: Path, kind: int, said: str, engine: str
) -> None:
    """Each crash kind, in both engines: exit 1, one line naming the block, the call and
    the time of the call (doStep from t = 0.5 s), the rows before it kept and equal to a
    normal run's."""
    done = subprocess.run(
        _cli(diagram, tmp_path, "--set", f"sel.value={kind}", engine=engine),
        capture_output=True, text=True, env=_env(), timeout=300,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert _error_line(done.stderr) == f"cosim: error: {said}"
    result = Results.load(tmp_path / "hostile.npz")
    _assert_prefix(result, normal, before=0.5)
    assert result.error == said
    assert "INCOMPLETE" in done.stdout
    assert not (tmp_path / "hostile.record").exists()  # saved as the results file


@pytest.mark.parametrize("engine", ["interpreted", "compiled"])
def test_a_hung_fmu_is_stopped_by_the_unit_timeout_and_its_results_kept(
    diagram: Path, normal: Results, tmp_path: Path, engine: str
) -> None:
    start = time.monotonic()
    done = subprocess.run(
        _cli(diagram, tmp_path, "--set", f"sel.value={HANG}", "--unit-timeout", "1",
             engine=engine),
        capture_output=True, text=True, env=_env(), timeout=300,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert time.monotonic() - start < 250  # stopped, not waited out by the harness
    assert _error_line(done.stderr) == (
        "cosim: error: block 'f' (FMU) made no progress in fmi2DoStep for 1 s "
        "(--unit-timeout) near t = 0.5 s: stopped"
    )
    _assert_prefix(Results.load(tmp_path / "hostile.npz"), normal, before=0.5)


def _with_simulation_keys(diagram: Path, folder: Path, **keys: object) -> Path:
    """A copy of the diagram with ``keys`` added to its [simulation] table."""
    extra = "".join(f"{k} = {v}\n" for k, v in keys.items())
    path = folder / "hostile_keys.toml"
    path.write_text(diagram.read_text().replace("dt = 0.01\n", f"dt = 0.01\n{extra}"))
    return path


@pytest.mark.parametrize(
    ("source", "extra", "said"),
    [
        ("simulation.unit_timeout", (), "for 1 s (simulation.unit_timeout)"),
        ("--unit-timeout", ("--unit-timeout", "2"), "for 2 s (--unit-timeout)"),
    ],
)
def test_a_hang_in_the_set_up_is_stopped_by_the_unit_timeout_of_the_file_or_the_flag(
    diagram: Path, tmp_path: Path, source: str, extra: tuple[str, ...], said: str
) -> None:
    """fmi2ExitInitializationMode never returns (mode 5): the diagram's
    simulation.unit_timeout stops it (the flag, when given, wins), before any tick."""
    path = _with_simulation_keys(diagram, tmp_path, unit_timeout=1.0)
    done = subprocess.run(
        _cli(path, tmp_path, "--set", "f.parameters={mode = 5}", *extra),
        capture_output=True, text=True, env=_env(), timeout=300,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert _error_line(done.stderr) == (
        f"cosim: error: block 'f' (FMU) made no progress in fmi2ExitInitializationMode {said} "
        "near t = 0 s: stopped (before the first tick: no results)"
    ), source
    assert not (tmp_path / "hostile_keys.npz").exists()


@pytest.mark.parametrize(
    ("env", "parameters", "said"),
    [
        ({}, "{mode = 6}", "crashed with SIGSEGV in fmi2ExitInitializationMode near t = 0 s"),
        ({"HOSTILE_INSTANTIATE": str(SEGV)}, "{}", "crashed with SIGSEGV in fmi2Instantiate"),
        ({"HOSTILE_INSTANTIATE": str(ABORT)}, "{}", "crashed with SIGABRT in fmi2Instantiate"),
        (
            {"HOSTILE_INSTANTIATE": str(HANG)},
            "{}",
            "made no progress in fmi2Instantiate for 1 s (--unit-timeout): stopped",
        ),
    ],
)
def test_a_crash_or_hang_in_the_set_up_names_the_call(
    diagram: Path, tmp_path: Path, env: dict[str, str], parameters: str, said: str
) -> None:
    done = subprocess.run(
        _cli(diagram, tmp_path, "--set", f"f.parameters={parameters}", "--unit-timeout", "1"),
        capture_output=True, text=True, env=_env(**env), timeout=300,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    assert _error_line(done.stderr) == (
        f"cosim: error: block 'f' (FMU) {said} (before the first tick: no results)"
    )
    assert not (tmp_path / "hostile.npz").exists()
    assert not (tmp_path / "hostile.record").exists()


@pytest.mark.parametrize("value", ["-1", "0", "'soon'", "nan", "true"])
def test_a_bad_unit_timeout_in_the_file_is_one_line_naming_the_key(
    diagram: Path, tmp_path: Path, value: str
) -> None:
    path = _with_simulation_keys(diagram, tmp_path, unit_timeout=value)
    done = subprocess.run(
        _cli(path, tmp_path), capture_output=True, text=True, env=_env(), timeout=300
    )
    assert done.returncode == 2, done.stderr
    line = _error_line(done.stderr)
    assert f"{path}: simulation.unit_timeout: must be a finite number > 0, got " in line


def _wait_for_commit(record: Path, process: subprocess.Popen, rows: int = 1) -> Results:
    """The record once it holds ``rows`` committed rows (the run is under way)."""
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        try:
            partial = load_partial(record)
        except InputError:  # not there yet, or its header not yet written
            partial = None
        if partial is not None and len(partial) >= rows:
            return partial
        time.sleep(0.05)
    raise AssertionError("the run committed nothing in 240 s")


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sigint_and_sigterm_during_a_hang_stop_the_run_and_keep_its_results(
    diagram: Path, normal: Results, tmp_path: Path, signum: int, code: int
) -> None:
    process = subprocess.Popen(
        _cli(diagram, tmp_path, "--set", f"sel.value={HANG}"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        preexec_fn=_sigint_default,
    )  # fmt: skip
    try:
        partial = _wait_for_commit(tmp_path / "hostile.record", process, rows=48)
        time.sleep(0.5)  # in the hang
        process.send_signal(signum)
        _out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == code, err
    assert "did not stop within" in err  # hung in the FMU: killed after the grace
    result = Results.load(tmp_path / "hostile.npz")
    _assert_prefix(result, normal, before=0.5)
    assert len(result) == len(partial)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sigint_and_sigterm_during_a_long_run_save_it_as_interrupted(
    diagram: Path, tmp_path: Path, signum: int, code: int
) -> None:
    process = subprocess.Popen(
        _cli(diagram, tmp_path, "--t-end", "5000"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        preexec_fn=_sigint_default,
    )  # fmt: skip
    try:
        _wait_for_commit(tmp_path / "hostile.record", process, rows=100)
        process.send_signal(signum)
        _out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == code, err
    assert "interrupted" in err
    assert "did not stop" not in err
    result = Results.load(tmp_path / "hostile.npz")
    assert not result.complete
    assert len(result) >= 100
    # the same rows as the same diagram run in-process to the last saved tick
    t_last = float(result.time[-1])
    again = simulate(load_diagram(diagram), t_end=t_last, engine="interpreted")
    np.testing.assert_array_equal(result.time, again.time)
    np.testing.assert_array_equal(result.data, again.data)


def test_kill_9_of_cosim_run_leaves_a_record_readable_to_the_last_committed_tick(
    diagram: Path, normal: Results, tmp_path: Path
) -> None:
    process = subprocess.Popen(
        _cli(diagram, tmp_path, "--set", f"sel.value={HANG}"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        preexec_fn=_sigint_default,
    )  # fmt: skip
    try:
        _wait_for_commit(tmp_path / "hostile.record", process, rows=48)
        process.kill()
        process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == -signal.SIGKILL
    assert not (tmp_path / "hostile.npz").exists()  # nobody saved it
    result = load_partial(tmp_path / "hostile.record")
    _assert_prefix(result, normal, before=0.5)
    assert "samples committed" in str(result.error)


def test_the_supervised_run_works_from_main_in_process(
    diagram: Path, normal: Results, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``cosim.cli.main`` called in this process supervises too: the child's output reaches
    this process's (captured) streams, and a crash is this process's return code."""
    argv = ["run", str(diagram), "--out", str(tmp_path), "--no-plot", "--engine", "interpreted"]
    assert main([*argv, "--set", f"sel.value={SEGV}"]) == 1
    err = capsys.readouterr().err
    assert "block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t = 0.5 s" in err
    _assert_prefix(Results.load(tmp_path / "hostile.npz"), normal, before=0.5)
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "results   " in out
    assert "INCOMPLETE" not in out
    result = Results.load(tmp_path / "hostile.npz")
    np.testing.assert_array_equal(result.data, normal.data)


def test_no_room_for_the_record_refuses_the_run_before_its_first_tick(
    diagram: Path, tmp_path: Path
) -> None:
    """A file size limit (RLIMIT_FSIZE: a full disk's refusal without mounting one) below
    the record's size: one line naming the record's path and size, exit 2, nothing run."""
    import resource

    def small_files() -> None:
        _sigint_default()
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, resource.RLIM_INFINITY))

    done = subprocess.run(
        _cli(diagram, tmp_path, "--t-end", "5000"),
        capture_output=True, text=True, env=_env(), timeout=300, preexec_fn=small_files,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    record = tmp_path / "hostile.record"
    size = 4096 + 500_001 * 4 * 8  # the header's page, then 500,001 rows of time + 3 columns
    assert done.stderr.strip() == (
        f"cosim: error: cannot reserve {size / 1e6:.3g} MB ({size} bytes) for the run's "
        f"record at {record}: File too large"
    )
    assert not record.exists()
    assert not (tmp_path / "hostile.npz").exists()
