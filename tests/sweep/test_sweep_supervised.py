"""A sweep survives its runs: an FMU that crashes, aborts, exits or hangs in doStep makes
a failed row with the reason, every good row is kept and equals the same run made on its
own, and pool workers do not outlive the sweep's process.

The misbehaving FMU is built from tests/fmu/hostile (C, gcc); its input ``trigger``
(a Constant block the sweep varies) chooses per run what doStep does from t = 0.5 s on:
0 nothing, 1 SIGSEGV, 2 abort(), 3 exit(0), 4 a hang.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.fmu.build import build
from cosim.sweep import table as tbl
from cosim.sweep.driver import prepare, run_sweep
from cosim.sweep.engines import LocalPool, Serial
from cosim.sweep.spec import make_sweep

ROOT = Path(__file__).resolve().parents[2]
HOSTILE = ROOT / "tests" / "fmu" / "hostile"

OK, SEGV, ABORT, EXIT, HANG = 0, 1, 2, 3, 4


@pytest.fixture(scope="module")
def diagram(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # it compiles clean with -Wall -Wextra
        fmu = build("hostile", folder, 2, models=HOSTILE)
    path = folder / "hostile.toml"
    path.write_text(
        textwrap.dedent(
            f"""\
            name = "hostile"
            connections = ["c.y -> f.u", "sel.y -> f.trigger", "c.y -> ref.u"]

            [simulation]
            t_end = 1.0
            dt = 0.01

            [blocks.c]
            type = "Constant"
            value = 1.0

            [blocks.sel]
            type = "Constant"
            value = 0.0

            [blocks.ref]
            type = "Gain"
            k = 1.0

            [blocks.f]
            type = "FMU"
            path = "{fmu}"
            inputs = ["u", "trigger"]
            outputs = ["y"]
            """
        )
    )
    return path


def _prepared(diagram: Path, triggers: list[float], gains: list[float]) -> object:
    grid = [f"sel.value={triggers!r}", f"c.value={gains!r}"]
    return prepare(diagram, make_sweep(grid, [], None, None), reference="ref.y", actual="f.y")


REASONS = {
    SEGV: "block 'f' (FMU) crashed with SIGSEGV in fmi2DoStep near t = 0.5 s",
    ABORT: "block 'f' (FMU) crashed with SIGABRT in fmi2DoStep near t = 0.5 s",
    EXIT: "block 'f' (FMU) ended its worker process (exit code 0) in fmi2DoStep near t = 0.5 s",
    HANG: "block 'f' (FMU) made no progress in fmi2DoStep for 3 s (--unit-timeout) near "
    "t = 0.5 s: stopped",
}


def _with_bad_runs(diagram: Path, n_gains: int, bad: dict[int, int]) -> object:
    """n_gains x 4 runs of trigger 0, the runs ``bad`` names given their misbehaviour."""
    gains = [1.0 + 0.1 * i for i in range(n_gains)]
    p = _prepared(diagram, [float(OK)] * 4, gains)
    # the grid has only 0 triggers; the bad runs get theirs by editing their values
    runs = list(p.runs)
    for index, kind in bad.items():
        values = list(runs[index].values)
        values[0] = float(kind)
        runs[index] = replace(runs[index], values=tuple(values))
    p.runs = runs
    return p


def _check_rows(p: object, result: object, bad: dict[int, int], n: int) -> None:
    """The bad rows failed with their reasons, the good ones equal to the serial sweep of
    the same good runs (in this process), value for value."""
    rows = {r.index: r for r in result.rows}
    assert sorted(rows) == list(range(n))
    for index, kind in bad.items():
        assert rows[index].status == "failed", index
        if kind == EXIT:  # exit(0) runs the C exit handlers under the worker's other
            # threads, which now and then crash the process on its way out: either way
            # the run is failed with what happened in its FMU call
            assert rows[index].error in (REASONS[EXIT], REASONS[SEGV]), rows[index].error
        else:
            assert rows[index].error == REASONS[kind]
    good = [i for i in range(n) if i not in bad]
    assert all(rows[i].status == "ok" for i in good)
    runs = p.runs
    p.runs = [runs[i] for i in good]
    try:
        serial = run_sweep(p, Serial())
    finally:
        p.runs = runs
    np.testing.assert_array_equal(  # value for value, nan where a metric has none
        np.array([r.metrics for r in serial.rows]), np.array([rows[i].metrics for i in good])
    )


def test_crashing_and_hanging_runs_are_failed_rows_and_the_good_ones_are_kept(
    diagram: Path, tmp_path: Path
) -> None:
    """100 runs (25 gains x 4 triggers in the grid's order: a misbehaving kind among
    SIGSEGV, abort, exit(0), hang once each) on a pool of 2 with a 3 s unit timeout: the
    bad rows are failed with their reason (block, FMI call, time), the 96 good rows equal
    the serial sweep of the same good runs, value for value."""
    bad = {5: SEGV, 30: ABORT, 61: EXIT, 90: HANG}
    p = _with_bad_runs(diagram, 25, bad)
    pool = LocalPool(2, unit_timeout=3.0)
    try:
        result = run_sweep(p, pool, out=tmp_path / "pool", chunk=7)
    finally:
        pool.kill()
    _check_rows(p, result, bad, 100)
    table = (tmp_path / "pool" / tbl.TABLE).read_text().splitlines()
    assert len(table) == 101  # the header and every run, the failed ones included


@pytest.mark.slow
def test_on_dask_crashing_and_hanging_runs_are_failed_rows_too(
    diagram: Path, tmp_path: Path
) -> None:
    """The pool's 100 runs (a crash of each kind and a hang among them) on a Dask
    LocalCluster of 2 with a 3 s unit timeout: each Dask worker runs its tasks supervised,
    so the hang is stopped and every bad run is a failed row with the reason the local pool
    gives; the 96 good rows equal the serial sweep's."""
    pytest.importorskip("distributed")
    from cosim.sweep.engines import DaskEngine

    bad = {5: SEGV, 30: HANG, 61: ABORT, 90: EXIT}
    p = _with_bad_runs(diagram, 25, bad)
    engine = DaskEngine(local_workers=2, unit_timeout=3.0)
    try:
        result = run_sweep(p, engine, out=tmp_path / "dask", chunk=7)
    finally:
        engine.shutdown()
    _check_rows(p, result, bad, 100)
    # the rows name the Dask workers' processes, not the pools' children
    workers = {r.worker for r in result.rows}
    assert 1 <= len(workers) <= 2


def test_the_diagrams_unit_timeout_stops_a_hung_run_of_a_cli_sweep(
    diagram: Path, tmp_path: Path
) -> None:
    """simulation.unit_timeout in the diagram file bounds the FMU calls of a sweep's runs
    (no --unit-timeout given); the failed row names where the limit came from."""
    path = tmp_path / "timed.toml"
    path.write_text(diagram.read_text().replace("dt = 0.01\n", "dt = 0.01\nunit_timeout = 2\n"))
    out = tmp_path / "cli"
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", str(path), "--grid",
         f"sel.value=[{OK}, {HANG}]", "--workers", "1", "--reference", "ref.y",
         "--actual", "f.y", "--out", str(out), "--no-plot"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = (out / tbl.TABLE).read_text().splitlines()
    assert len(lines) == 3
    assert lines[2].endswith(
        ",failed,,,,,,,block 'f' (FMU) made no progress in fmi2DoStep for 2 s "
        "(simulation.unit_timeout) near t = 0.5 s: stopped"
    )
    assert ",ok," in lines[1]


def test_a_single_worker_pool_turns_a_crash_into_a_failed_row(
    diagram: Path, tmp_path: Path
) -> None:
    """``--workers 1`` is a pool of one supervised process, not the sweep's own: a
    SIGSEGV leaves the sweep alive and the other runs done."""
    p = _prepared(diagram, [float(OK), float(SEGV), float(OK)], [1.0])
    pool = LocalPool(1)
    try:
        result = run_sweep(p, pool)
    finally:
        pool.kill()
    assert [r.status for r in result.rows] == ["ok", "failed", "ok"]
    assert result.rows[1].error == REASONS[SEGV]


def test_the_cli_sweep_reports_failed_rows_and_exits_normally(
    diagram: Path, tmp_path: Path
) -> None:
    out = tmp_path / "cli"
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", str(diagram), "--grid",
         f"sel.value=[{OK}, {ABORT}, {OK}]", "--workers", "1", "--reference", "ref.y",
         "--actual", "f.y", "--out", str(out), "--unit-timeout", "5"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode in (0, 1), done.stderr
    assert "Traceback" not in done.stderr
    lines = (out / tbl.TABLE).read_text().splitlines()
    assert len(lines) == 4
    assert sum("SIGABRT" in line for line in lines) == 1


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not yet reaped by init) counts as gone
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_pool_workers_die_with_a_killed_sweep(diagram: Path, tmp_path: Path) -> None:
    """kill -9 of the process that runs the pool: its workers end too (they would be
    left running, reparented to init, holding ~150 MB each)."""
    script = textwrap.dedent(
        """\
        import sys, time
        from cosim.sweep.engines import LocalPool
        pool = LocalPool(2)
        print(*(w.process.pid for w in pool._pool), flush=True)
        time.sleep(60)
        """
    )
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        pids = [int(x) for x in child.stdout.readline().split()]
        assert len(pids) == 2
        assert all(_alive(p) for p in pids)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(p) for p in pids)
    finally:
        if child.poll() is None:
            child.kill()


class _Deserted:
    """A cluster engine whose every worker is gone: its tasks never finish."""

    name = "Dask scheduler tcp://127.0.0.1:1"
    workers = 1

    def __init__(self) -> None:
        self.killed = False

    def submit(self, fn: object, /, *args: object) -> object:
        import concurrent.futures as cf

        return cf.Future()

    def alive_workers(self) -> int:
        return 0

    def kill(self) -> None:
        self.killed = True


def test_a_cluster_without_workers_stops_the_sweep_after_a_bounded_wait(
    diagram: Path, tmp_path: Path
) -> None:
    from cosim.errors import SimulationError

    p = _prepared(diagram, [float(OK)], [1.0, 2.0])
    engine = _Deserted()
    t0 = time.monotonic()
    with pytest.raises(SimulationError) as info:
        run_sweep(p, engine, out=tmp_path / "t", worker_wait=1.5)
    waited = time.monotonic() - t0
    assert str(info.value) == (
        "every worker of the Dask scheduler tcp://127.0.0.1:1 is gone (none for 1.5 s): "
        f"0 of 2 runs done; the table in {tmp_path / 't' / tbl.TABLE} keeps them, --resume "
        "continues it"
    )
    assert engine.killed
    assert 1.5 <= waited < 30  # bounded: it neither waits for ever nor gives up at once
    assert (tmp_path / "t" / tbl.TABLE).read_text().count("\n") == 1  # the header only
