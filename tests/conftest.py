"""Shared fixtures. Every random draw takes an explicit seed.

The compiled engine's loops
---------------------------
The compiled engine writes one generated loop per diagram structure (and numba's cache
of it, next to the file) into ``$COSIM_CACHE_DIR/loops`` (default
``~/.cache/cosim/loops``; :func:`cosim.core.compiled.cache_dir`). The suite builds about
80 structures, so it must not write them into the user's cache: at import of this file
-- before any test module is collected, so before anything can compile a loop --
``COSIM_CACHE_DIR`` is pointed at a fresh temporary directory for the session, removed
at its end (:func:`pytest_unconfigure`). Being in ``os.environ``, it is inherited by every
subprocess a test starts, and by pytest-xdist's workers, which share it: the controller
made it and removes it after the last worker has finished (two workers compiling the same
loop is safe: the loop's file and numba's cache files are written atomically). numba's
cache of the package's own kernels (``cosim/**/__pycache__``) is not redirected: it stays
warm between runs.

A fresh directory means every run compiles its loops again (about 30 s of a full run on
two cores). ``COSIM_TEST_CACHE_DIR=DIR`` keeps them in ``DIR`` instead, between runs
(never the user's cache unless they name it); whatever ``COSIM_CACHE_DIR`` the shell
exports is ignored either way.

The shipped kernels, compiled once
----------------------------------
On a cold tree (no numba cache in ``cosim/**/__pycache__``) every worker would compile
the kernels its test files use, each on one core, and two workers often the same ones
at once. So the controller of a whole-suite run with workers first has every shipped
diagram set up (nothing run; the FMUs they name built), its compilations spread over the
cores (:mod:`cosim.core.warm`), in a process of its own (``tests/_warm.py``) while the
workers start and collect, and hands out the first test when it has ended: the workers
then load those kernels from the disk cache. On a warm tree it costs the loading, a
few seconds. ``COSIM_TEST_NO_WARM=1`` skips it.
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARMS = ROOT / "models" / "arms"
GOLDEN = Path(__file__).resolve().parent / "golden"

# Python's bytecode cache is written even where the environment turns it off
# (PYTHONDONTWRITEBYTECODE). The suite starts about sixty Python processes: the xdist
# workers, the warm-up, the CLI runs, the fresh processes of the cache tests. Without the
# cache, each of them compiles cosim's modules, and pytest's rewritten test modules, from
# source again: about 30 s of CPU in a cold run on 2 cores. The variable is removed here,
# in the controller, before its workers start, so they and every subprocess inherit that.
if os.environ.pop("PYTHONDONTWRITEBYTECODE", None) is not None:
    sys.dont_write_bytecode = False


#: Set by the session that made the loop cache, for its pytest-xdist workers: they inherit
#: the environment, and must share that one directory, not make one each.
_SHARED = "_COSIM_TEST_SESSION_CACHE"


def _session_cache() -> tuple[Path, bool]:
    """The loop cache of this test session and whether this process owns (removes) it:
    the kept ``COSIM_TEST_CACHE_DIR``; an xdist worker's controller's directory; else a
    fresh one, owned."""
    kept = os.environ.get("COSIM_TEST_CACHE_DIR")
    if kept:
        return Path(kept).resolve(), False
    shared = os.environ.get(_SHARED)
    if shared and os.environ.get("PYTEST_XDIST_WORKER"):
        return Path(shared), False
    path = Path(tempfile.mkdtemp(prefix="cosim-test-cache-"))
    os.environ[_SHARED] = str(path)
    return path, True


LOOP_CACHE, _OWNED = _session_cache()
os.environ["COSIM_CACHE_DIR"] = str(LOOP_CACHE)


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """``-n auto`` (the suite's default, pyproject's addopts) on one test file or test
    runs in this process: workers would only add their start-up. Otherwise one worker
    more than the CPUs this process may use: many tests wait rather than compute
    (subprocesses starting, FMU hangs and unit timeouts waited out, the SIGINT test,
    Dask's scheduler, chromium), and the extra worker computes meanwhile. Measured cold
    on 2 cores: 2 workers kept the cores 64 % busy (9:01), 3 workers 86 % (7:08)
    (``PYTEST_XDIST_AUTO_NUM_WORKERS`` overrides it, as in xdist)."""
    args = [str(a).split("::")[0] for a in config.args]
    if len(args) == 1 and args[0].endswith(".py"):
        return 0
    given = os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS")
    if given:
        return int(given)
    from cosim.core.forking import cores

    return cores() + 1


#: Test files that must be their worker's first: the drawing process ``cosim run`` forks
#: is only started from a process that runs no other thread, and a worker that has run a
#: parallel batch (numba's thread pool) runs threads until it ends; these files' tests
#: would be skipped there. Handed out first, each is a worker's first file.
FIRST = ("tests/figures/test_drawing_process.py",)

#: The test files that take longest (measured cold on 2 cores, longest first): they are
#: handed to the pytest-xdist workers first, the many short files after them, so both
#: workers stay busy to the end instead of one finishing a long file alone. (xdist's own
#: order, by number of tests per file, sent files of a few long tests last; pyproject's
#: ``--no-loadscope-reorder`` keeps this order.) A file not listed runs after these, in
#: collection order; a listed file that is gone is ignored.
LONG_POLES = (
    "tests/serve/test_browser.py",
    "tests/core/test_batch.py",
    "tests/integration/test_diagrams.py",
    "tests/cli/test_supervised_run.py",
    "tests/blocks/test_fmu_block.py",
    "tests/blocks/test_engines.py",
    "tests/fmu/test_isolate.py",
    "tests/sweep/test_sweep_supervised.py",
    "tests/cli/test_figures_cli.py",
    "tests/sweep/test_sweep_runs.py",
    "tests/cli/test_sweep_cli.py",
    "tests/blocks/test_registry.py",
    "tests/core/test_cache_repair.py",
    "tests/figures/test_tracking_figures.py",
    "tests/core/test_fingerprint.py",
    "tests/figures/test_figure_registry.py",
    "tests/fmu/test_export.py",
    "tests/core/test_semantics.py",
    "tests/robot/test_dynamics.py",
    "tests/core/test_segments.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files of :data:`FIRST`, then of :data:`LONG_POLES`, in their order; every
    file's tests stay in their order."""
    rank = {name: i for i, name in enumerate(FIRST + LONG_POLES)}
    position = {id(item): i for i, item in enumerate(items)}
    items.sort(
        key=lambda item: (
            rank.get(item.nodeid.split("::")[0], len(rank)),
            position[id(item)],
        )
    )


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of pytest-xdist workers running the whole suite: start the
    warm-up (:func:`_start_warm_up`); the workers start and collect beside it."""
    workers = getattr(config.option, "numprocesses", 0) or 0
    whole = any(
        Path(str(a).split("::")[0]).resolve() in (ROOT, ROOT / "tests") for a in config.args
    )
    if workers and whole and not hasattr(config, "workerinput") and not os.environ.get(_NO_WARM):
        config.stash[_WARM_UP] = _start_warm_up()


#: set (to anything) to skip the controller's warm-up
_NO_WARM = "COSIM_TEST_NO_WARM"
#: the controller's warm-up process, while it may still run
_WARM_UP = pytest.StashKey[subprocess.Popen[bytes]]()


def _start_warm_up() -> subprocess.Popen[bytes]:
    """``tests/_warm.py`` in a process of its own: it compiles the kernels of the shipped
    diagrams once, on every core, into the caches the workers load from (see there).

    It runs while the workers start and collect the tests (about 10 s of a core each),
    and they run no test before it has ended (:func:`pytest_xdist_node_collection_finished`
    waits for it): the workers' start-up no longer waits for the warm-up, nor the warm-up
    for them. The child imports the ``cosim`` this session imports (found, not imported
    here) and inherits the session's ``COSIM_CACHE_DIR``."""
    import importlib.util

    spec = importlib.util.find_spec("cosim")
    home = Path(spec.origin).parents[1] if spec and spec.origin else ROOT
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("_warm.py")), str(home)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _end_warm_up(config: pytest.Config, stop: bool = False) -> None:
    """Wait for the warm-up process to end (``stop``: end it first)."""
    warm = config.stash.get(_WARM_UP, None)
    if warm is None:
        return
    if stop and warm.poll() is None:
        warm.terminate()
    warm.wait()
    del config.stash[_WARM_UP]


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node: object, ids: list[str]) -> None:
    """The controller hands out no test before the warm-up has ended (pytest-xdist calls
    this when a worker has collected, before it schedules)."""
    _end_warm_up(node.config)  # type: ignore[attr-defined]


def pytest_unconfigure(config: pytest.Config) -> None:
    """Remove the session's loop cache once, at the very end, in the process that made
    it (the xdist controller, after every worker has finished; or the only process)."""
    _end_warm_up(config, stop=True)  # a session that ended before scheduling
    if _OWNED:
        shutil.rmtree(LOOP_CACHE, ignore_errors=True)


@pytest.fixture(scope="session", autouse=True)
def loop_cache() -> Path:
    """``COSIM_CACHE_DIR`` of the session (set at import of this file, shared by the
    xdist workers); removed by :func:`pytest_unconfigure` unless it is the kept
    ``COSIM_TEST_CACHE_DIR``."""
    assert os.environ["COSIM_CACHE_DIR"] == str(LOOP_CACHE)
    return LOOP_CACHE


@pytest.fixture(scope="session")
def fmus(loop_cache: Path) -> dict[str, Path]:
    """name -> .fmu (FMI 2.0) for every FMU of fmus/, plus ``name_fmi3`` (FMI 3.0) for
    those with an FMI 3.0 description, built once for the whole test session (compiler
    warnings are errors here: every shipped FMU compiles clean with -Wall -Wextra).

    They are built into the session's shared folder (beside the loop cache) under a file
    lock: the first pytest-xdist worker to get here compiles them, the other finds them
    up to date (:func:`cosim.fmu.build.build` rebuilds only an archive older than its
    sources), so gcc runs once per FMU, not once per worker and test module. Tests
    only read these files (an edited copy goes to the test's own ``tmp_path``)."""
    import fcntl
    import warnings

    from cosim.fmu.build import available, build

    out = loop_cache / "test-fmus"
    out.mkdir(exist_ok=True)
    with (loop_cache / "test-fmus.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a BuildWarning fails the session
            built = {name: build(name, out, 2) for name in available(2)}
            built.update({f"{name}_fmi3": build(name, out, 3) for name in available(3)})
    return built


@pytest.fixture(scope="session")
def ur5e_path() -> Path:
    return ARMS / "ur5e.toml"


@pytest.fixture(scope="session")
def ur5e_mdh_path() -> Path:
    return ARMS / "ur5e_mdh.toml"


def _fill(path: Path) -> int:
    """Write zeros to ``path`` until the disk refuses; the refusal's errno."""
    with path.open("wb", buffering=0) as f:
        while True:
            try:
                f.write(b"\0" * 4096)
            except OSError as exc:
                return exc.errno or 0


@pytest.fixture
def full_tmpfs() -> Iterator[Callable[[Path], Path]]:
    """``mount(folder)``: a 64 kB tmpfs mounted at ``folder`` (made), filled until no space
    is left, unmounted after the test; the test is skipped where mounting is not allowed."""
    mounted: list[Path] = []

    def mount(folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)], capture_output=True
        )
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
        mounted.append(folder)
        assert _fill(folder / "filler") == errno.ENOSPC
        return folder

    try:
        yield mount
    finally:
        for folder in reversed(mounted):
            subprocess.run(["umount", str(folder)], check=True)
