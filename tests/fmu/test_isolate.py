"""``isolate = true``: an FMU in a process of its own (cosim.blocks._fmu_isolate).

The isolated block runs the same FMU block's kernels in its child, so its results are the
in-process block's bit for bit (both engines; FMI 2.0 and 3.0 Co-Simulation, Model
Exchange, input derivatives, a loop closed through an FMU in process, checkpoints). A
hostile FMU (tests/fmu/hostile: from t = 0.5 s its doStep dereferences NULL, aborts,
exits or hangs, as its input ``trigger`` says) then fails its block's run in one line
naming the FMU call and the tick, the results up to the failure kept and equal to a
normal run's, the other blocks' columns intact, this process alive — from ``simulate``
and ``cosim run --no-supervise``, where nothing else could save it — and no child
process left behind.
"""

from __future__ import annotations

import ctypes
import os
import re
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Constant, Sine
from cosim.blocks._fmu_isolate import IsolatedFMU
from cosim.blocks.fmu import FMU
from cosim.config import loads_diagram
from cosim.core.block import Block, StopRequest
from cosim.core.diagram import Diagram
from cosim.core.master import Run, simulate
from cosim.core.results import Results
from cosim.errors import ConfigError, SimulationError
from cosim.fmu.build import build

ROOT = Path(__file__).resolve().parents[2]
HOSTILE = ROOT / "tests" / "fmu" / "hostile"
ENGINES = ("interpreted", "compiled")
OK, SEGV, ABORT, EXIT, HANG = 0, 1, 2, 3, 4


@pytest.fixture(scope="module")
def built(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The session's shipped FMUs (tests/conftest.py) and the hostile test FMU."""
    folder = tmp_path_factory.mktemp("isolate")
    return {
        "servo": fmus["servo"],
        "servo3": fmus["servo_fmi3"],
        "feedthrough": fmus["feedthrough"],
        "bouncing_ball": fmus["bouncing_ball"],
        "hostile": build("hostile", folder, 2, models=HOSTILE),
        "faulty": fmus["faulty"],
        "faulty3": fmus["faulty_fmi3"],
    }


def _children() -> list[int]:
    """The pids of this process's living children (zombies too: not reaped), less the
    helpers multiprocessing keeps for the whole process (its resource tracker, a forkserver
    another test file in this worker started)."""
    me, out = os.getpid(), []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) != me:  # fields: state, ppid, ...
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:
            cmdline = b""
        if b"resource_tracker" in cmdline or b"forkserver" in cmdline:
            continue
        out.append(int(entry))
    return out


def _assert_same(a: Results, b: Results) -> None:
    assert a.names == b.names
    np.testing.assert_array_equal(a.time, b.time)
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


# ---------------------------------------------------------------------------- equality


def _servo(fmu: Path, isolate: bool, extrapolation: str | None = None) -> Diagram:
    d = Diagram("servo").add(
        Sine("s", amplitude=30.0, frequency=2.0, unit="N m"),
        FMU("f", path=str(fmu), inputs=["u"], isolate=isolate, extrapolation=extrapolation),
    )
    return d.connect("s.y -> f.u")


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    ("fmu", "extrapolation"), [("servo", None), ("servo", "linear"), ("servo3", None)]
)
def test_an_isolated_fmu_gives_the_in_process_results_bit_for_bit(
    built: dict[str, Path], engine: str, fmu: str, extrapolation: str | None
) -> None:
    results = [
        simulate(_servo(built[fmu], iso, extrapolation), t_end=0.5, dt=1e-3, engine=engine)
        for iso in (False, True)
    ]
    tau = results[0]["f.tau"]
    assert np.ptp(tau) > 1.0  # a signal worth comparing
    assert np.all(np.isfinite(tau))
    _assert_same(*results)
    assert not _children()


@pytest.mark.parametrize("engine", ENGINES)
def test_a_loop_through_an_isolated_and_an_in_process_fmu_is_bit_identical(
    built: dict[str, Path], engine: str
) -> None:
    """The servo on a bench whose load is a spring computed by another FMU, both ways."""

    def diagram(isolate: bool) -> Diagram:
        d = Diagram("two").add(
            FMU("servo", path=str(built["servo"]), inputs=["tau_load"], outputs=["theta"],
                parameters={"mode": 2, "u": 1.0}, isolate=isolate),
            FMU("spring", path=str(built["feedthrough"]), inputs=["u1"], outputs=["y3"]),
        )  # fmt: skip
        return d.connect("servo.theta -> spring.u1").connect("spring.y3 -> servo.tau_load")

    a, b = (simulate(diagram(iso), t_end=0.25, dt=1e-3, engine=engine) for iso in (False, True))
    assert np.ptp(a["servo.theta"]) > 0
    _assert_same(a, b)


@pytest.mark.parametrize("engine", ENGINES)
def test_an_isolated_model_exchange_fmu_keeps_its_events(
    built: dict[str, Path], engine: str
) -> None:
    def diagram(isolate: bool) -> Diagram:
        return Diagram("ball").add(
            FMU("b", path=str(built["bouncing_ball"]), interface="me", isolate=isolate)
        )

    a, b = (simulate(diagram(iso), t_end=2.0, dt=1e-2, engine=engine) for iso in (False, True))
    v = a["b.v"].ravel()
    assert np.any(np.diff(np.sign(v)) > 0)  # it bounced: v went from negative to positive
    _assert_same(a, b)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("fmu", ["faulty", "faulty3"])
def test_an_isolated_fmu_that_asks_to_terminate_ends_the_run_normally(
    built: dict[str, Path], engine: str, fmu: str
) -> None:
    """fmi2Discard with fmi2Terminated (FMI 3.0: terminateSimulation) at t_fail: the run
    ends there, complete, as with the block in process (core.block.StopRequest)."""

    def diagram(isolate: bool) -> Diagram:
        d = Diagram("faulty").add(
            Constant("c", value=2.0),
            FMU("f", path=str(built[fmu]), parameters={"t_fail": 0.375}, isolate=isolate),
        )
        return d.connect("c.y -> f.u")

    a, b = (simulate(diagram(iso), 1.0, 0.125, engine=engine) for iso in (False, True))
    assert b.complete
    assert b.time[-1] == 0.375
    _assert_same(a, b)
    assert b.metadata["stopped"] == a.metadata["stopped"]
    assert b.metadata["stopped"]["reason"].startswith(
        f"fmi{2 if fmu == 'faulty' else 3}DoStep asked to terminate the simulation at t = 0.375 s"
    )


class _Countdown(Block):
    """y = t until t reaches ``t_stop``, where its outputs ask to end the run."""

    def __init__(self, name: str, t_stop: float):
        super().__init__(name)
        self.t_stop = t_stop
        self.declare_output("y", 1)

    def outputs(self, k: int, t: float) -> None:
        if t >= self.t_stop:
            raise StopRequest(f"the countdown reached t = {t:g} s")
        self.port("y").value[0] = t


@pytest.mark.parametrize("engine", ENGINES)
def test_a_python_block_may_end_the_run_normally(engine: str) -> None:
    d = Diagram("countdown").add(_Countdown("c", 0.25), Constant("k", value=1.0))
    r = simulate(d, 1.0, 0.125, engine=engine)
    assert r.complete
    np.testing.assert_array_equal(r.time, [0.0, 0.125])  # tick 2's outputs never came
    np.testing.assert_array_equal(r["c.y"][:, 0], [0.0, 0.125])
    assert r.metadata["stopped"] == {
        "block": "c", "tick": 2, "t": 0.25, "reason": "the countdown reached t = 0.25 s"
    }  # fmt: skip


def test_checkpoints_go_through_the_child(built: dict[str, Path]) -> None:
    """save_state / restore / fork of a run with an isolated FMU replay the run."""
    whole = simulate(_servo(built["servo"], False), t_end=0.5, dt=1e-3, engine="interpreted")
    d = _servo(built["servo"], True)
    with Run(d, t_end=0.5, dt=1e-3, engine="interpreted") as run:
        run.step(200)
        snap = run.save_state()
        run.step()
        first = run.results()
        run.restore(snap)
        run.step()
        _assert_same(run.results(), first)
    _assert_same(first, whole)
    with Run(d, t_end=0.5, dt=1e-3, engine="compiled") as run:
        run.step(300)
        branch = run.fork()  # two live runs share the child: its state moves between them
        branch.step(50)
        run.step()
        branch.step()
        _assert_same(run.results(), whole)
        _assert_same(branch.results(), whole)
        branch.close()
    d.close()
    assert not _children()


def test_the_child_dies_with_its_parent(built: dict[str, Path], tmp_path: Path) -> None:
    """kill -9 of the process running an isolated FMU leaves no child behind."""
    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent(
            f"""\
            import os, sys, time
            from cosim.blocks import Sine
            from cosim.blocks.fmu import FMU
            from cosim.core.diagram import Diagram
            from cosim.core.master import Run
            d = Diagram("servo").add(Sine("s", amplitude=1.0, frequency=1.0, unit="N m"),
                                     FMU("f", path={str(built["servo"])!r}, isolate=True))
            d.connect("s.y -> f.u")
            run = Run(d, t_end=1.0, dt=1e-3, engine="interpreted")
            print(d.blocks["f"]._child.pid, flush=True)
            time.sleep(600)
            """
        )
    )
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        assert _alive(child)
    finally:
        parent.kill()
        parent.wait()
    for _ in range(600):  # PR_SET_PDEATHSIG: the kernel kills it (then init reaps it)
        if not _alive(child):
            break
        time.sleep(0.05)
    assert not _alive(child)


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for init to reap it does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


# ---------------------------------------------------------------------------- failures


def _hostile(fmu: Path, trigger: int, **kw: object) -> Diagram:
    d = Diagram("hostile").add(
        Constant("c", value=1.5),
        Constant("sel", value=float(trigger)),
        FMU("f", path=str(fmu), inputs=["u", "trigger"], outputs=["y"], isolate=True, **kw),
        FMU("g", path=str(fmu), inputs=["u"], outputs=["y"]),  # in process, behaves
    )
    return d.connect("c.y -> f.u").connect("sel.y -> f.trigger").connect("c.y -> g.u")


@pytest.fixture(scope="module")
def normal(built: dict[str, Path]) -> Results:
    return simulate(_hostile(built["hostile"], OK), t_end=1.0, dt=0.01, engine="interpreted")


def _assert_prefix(result: Results, normal: Results) -> None:
    """Incomplete, every row up to t = 0.5 s kept, each equal to the normal run's (the
    trigger's column aside), the in-process block's too."""
    assert not result.complete
    m = len(result)
    assert m == 51  # the outputs of t = 0.5 s are recorded before its step fails
    np.testing.assert_array_equal(result.time, normal.time[:m])
    assert np.ptp(result["f.y"]) > 0.5
    for name in normal.names:
        if name != "sel.y":
            np.testing.assert_array_equal(result[name], normal[name][:m], err_msg=name)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    ("kind", "said"),
    [
        (SEGV, "(FMU, isolated) crashed with SIGSEGV in fmi2DoStep"),
        (ABORT, "(FMU, isolated) crashed with SIGABRT in fmi2DoStep"),
        (EXIT, "(FMU, isolated) exited (code 0) in fmi2DoStep"),
        (HANG, "(FMU, isolated) did not return from fmi2DoStep within 0.5 s: stopped"),
    ],
)
def test_a_crash_or_hang_of_an_isolated_fmu_fails_its_block_only(
    built: dict[str, Path], normal: Results, engine: str, kind: int, said: str
) -> None:
    # a bound on the calls only for the hang: a crashing child's teardown may take longer
    # than half a second on a loaded machine (its exit status waits for it)
    d = _hostile(built["hostile"], kind, **({"timeout": 0.5} if kind == HANG else {}))
    with pytest.raises(SimulationError) as info:
        simulate(d, t_end=1.0, dt=0.01, engine=engine)
    message = str(info.value)
    assert message == (f"block 'f' {said} at tick 50 (t = 0.5 s); 51 samples kept")
    _assert_prefix(info.value.result, normal)
    assert not _children()  # reaped, and killed when it hung
    # the block runs again: a new child (which fails the same way)
    with pytest.raises(SimulationError, match=re.escape(said)):
        simulate(d, t_end=1.0, dt=0.01, engine=engine)
    d.close()
    assert not _children()


_EXIT_HANDLER = """
import ctypes, os, sys
from cosim import simulate
from cosim.errors import SimulationError
sys.path.insert(0, sys.argv[2])
from test_isolate import EXIT, _hostile

parent = os.getpid()


@ctypes.CFUNCTYPE(None, ctypes.c_void_p)
def handler(arg):  # a library's exit handler that crashes in a copy of its process
    if os.getpid() != parent:
        ctypes.string_at(0)


ctypes.CDLL(None).__cxa_atexit(handler, None, None)  # what a C++ library's static does
try:
    simulate(_hostile(sys.argv[1], EXIT), t_end=1.0, dt=0.01, engine="interpreted")
except SimulationError as e:
    print(e, flush=True)
os._exit(0)  # this process never runs the handler (after Python's end it could not)
"""


def test_an_exit_in_the_fmu_ends_the_child_without_its_parents_exit_handlers(
    built: dict[str, Path],
) -> None:
    """A forked child inherits the exit handlers its parent's libraries registered; the
    FMU's ``exit(0)`` ends it with code 0 without running them (one that crashes in the
    copy made a SIGSEGV of it before)."""
    if not hasattr(ctypes.CDLL(None), "on_exit"):
        pytest.skip("not glibc: exit() runs the handlers")
    done = subprocess.run(
        [sys.executable, "-c", _EXIT_HANDLER, str(built["hostile"]), str(Path(__file__).parent)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == (
        "block 'f' (FMU, isolated) exited (code 0) in fmi2DoStep at tick 50 (t = 0.5 s); "
        "51 samples kept"
    )


def test_an_fmu_error_in_the_child_is_its_message(built: dict[str, Path]) -> None:
    """A failing FMI call (not a crash) says what the block in process says."""
    d = Diagram("bad").add(
        FMU("f", path=str(built["hostile"]), isolate=True, parameters={"mode": 7})
    )
    with pytest.raises(ConfigError) as info:
        simulate(d, t_end=0.1, dt=0.01)
    assert str(info.value) == (
        "f.parameters.mode: fmi2SetInteger returned Error for mode = 7: "
        "hostile: mode must be 0..6, got 7"
    )
    d.close()
    assert not _children()


def test_a_process_with_threads_starts_a_fresh_interpreter(
    built: dict[str, Path], normal: Results
) -> None:
    """Forking a process that runs other threads can deadlock the child: the child is then
    a new interpreter (``python -c``), with the same results and failures."""
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        d = _servo(built["servo"], True, "linear")
        with Run(d, t_end=0.25, dt=1e-3, engine="interpreted") as run:
            (child,) = _children()
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            assert b"from cosim.blocks._fmu_isolate import _spawned; _spawned()" in cmdline
            run.step()
            isolated = run.results()
        d.close()
        inside = simulate(_servo(built["servo"], False, "linear"), t_end=0.25, dt=1e-3)
        _assert_same(isolated, inside)
        d = _hostile(built["hostile"], SEGV)
        with Run(d, t_end=1.0, dt=0.01, engine="compiled") as run:
            (child,) = _children()
            unpacked = list(Path(tempfile.gettempdir()).glob(f"cosim-fmu-pid{child}-*"))
            assert unpacked  # a new interpreter unpacks the FMU itself
            with pytest.raises(SimulationError, match="crashed with SIGSEGV in fmi2DoStep") as info:
                run.step()
        _assert_prefix(info.value.result, normal)
        assert not any(folder.exists() for folder in unpacked)  # removed for the dead child
        d.close()
    finally:
        stop.set()
        other.join()
    assert not _children()


# ---------------------------------------------------------------------------- the file


def _toml(fmu: Path, isolate: str, extra: str = "") -> str:
    return textwrap.dedent(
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
        isolate = {isolate}
        {extra}
        """
    )


def test_isolate_in_a_diagram_file_and_its_bad_values(built: dict[str, Path]) -> None:
    d = loads_diagram(_toml(built["hostile"], "true"))
    assert isinstance(d.blocks["f"], IsolatedFMU)
    assert d.blocks["f"].parameters["isolate"] is True
    d.close()
    with pytest.raises(ConfigError) as info:
        loads_diagram(_toml(built["hostile"], '"yes"'))
    assert str(info.value) == "blocks.f.isolate: must be true or false, got 'yes'"
    with pytest.raises(ConfigError) as info:
        loads_diagram(_toml(built["hostile"], "true", "timeout = -1"))
    assert str(info.value) == "blocks.f.timeout: must be a number of seconds > 0, got -1"
    with pytest.raises(ConfigError) as info:
        loads_diagram(_toml(built["hostile"], "false", "timeout = 1"))
    assert str(info.value) == "blocks.f.timeout: applies to an isolated FMU (isolate = true)"


def test_cosim_blocks_fmu_describes_isolate() -> None:
    from cosim.cli.blocks import describe_type

    text = describe_type("FMU")
    assert re.search(r"^\s*isolate\b.*False", text, re.M), text
    assert "child process" in text
    assert re.search(r"^\s*timeout\b", text, re.M)


def _cli(path: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(path), "--out", str(out), "--no-plot",
         "--engine", "interpreted", *extra],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "extra", "said"),
    [
        (SEGV, ("--no-supervise",), "(FMU, isolated) crashed with SIGSEGV in fmi2DoStep"),
        (EXIT, ("--no-supervise",), "(FMU, isolated) exited (code 0) in fmi2DoStep"),
        (
            HANG,
            ("--unit-timeout", "1"),  # supervised: the block's bound names the call first
            "(FMU, isolated) did not return from fmi2DoStep within 1 s: stopped",
        ),
    ],
)
def test_cosim_run_reports_the_isolated_block_and_keeps_the_results(
    built: dict[str, Path],
    normal: Results,
    tmp_path: Path,
    kind: int,
    extra: tuple[str, ...],
    said: str,
) -> None:
    path = tmp_path / "hostile.toml"
    path.write_text(_toml(built["hostile"], "true").replace("value = 0.0", f"value = {kind}.0"))
    done = _cli(path, tmp_path, *extra)
    assert done.returncode == 1, done.stderr
    errors = [ln for ln in done.stderr.splitlines() if ln.startswith("cosim: error:")]
    assert errors == [f"cosim: error: block 'f' {said} at tick 50 (t = 0.5 s); 51 samples kept"], (
        done.stderr
    )
    assert "Traceback" not in done.stderr
    result = Results.load(tmp_path / "hostile.npz")
    m = len(result)
    assert m == 51
    assert not result.complete
    for name in ("c.y", "f.y"):
        np.testing.assert_array_equal(result[name], normal[name][:m], err_msg=name)
