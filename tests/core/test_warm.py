"""Compiling a set-up in several processes (cosim.core.warm): a helper compiles its share
into numba's disk cache and this process loads it; errors, a hung helper and warm caches
behave as without helpers.

The jitted functions are written into a module of the test's own temporary folder, so
their disk cache starts empty and is the test's alone.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest

from cosim.core import warm
from cosim.errors import ConfigError

SOURCE = """
from numba import njit


@njit(cache=True)
def shared(x):
    return x * 3.0 + 1.0


@njit(cache=True)
def uses_shared_a(x):
    return shared(x) - 2.0


@njit(cache=True)
def uses_shared_b(x):
    return shared(x) * shared(x)
"""
# f0 .. f5: independent functions of equal size
SOURCE += "".join(
    f"\n\n@njit(cache=True)\ndef f{i}(x):\n    s = 0.0\n    for k in range(x.shape[0]):\n"
    f"        s += x[k] * {i + 1}.0\n    return s\n"
    for i in range(6)
)


def _module(tmp_path: Path, name: str, source: str = SOURCE) -> Any:
    path = tmp_path / f"{name}.py"
    path.write_text(textwrap.dedent(source))
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _job(fn: Any, *types: Any) -> warm.Job:
    return warm.Job(fn.py_func.__name__, lambda: fn.compile(types), (fn,), ((fn, types),))


ARRAY = numba.float64[::1]


@pytest.fixture
def two_processes(monkeypatch: pytest.MonkeyPatch) -> None:
    if not hasattr(os, "fork") or not sys.platform.startswith("linux"):
        pytest.skip("helpers are forked: Linux only")
    monkeypatch.setenv("COSIM_COMPILE_PROCESSES", "2")
    # a test worker (pytest-xdist) has a thread of its own, which compiles nothing here
    monkeypatch.setattr(warm, "_other_threads", lambda: False)


def _loaded(fn: Any) -> bool:
    """Whether ``fn`` was loaded from numba's disk cache (not compiled) in this process."""
    return sum(fn._cache_hits.values()) > 0 and sum(fn._cache_misses.values()) == 0


def test_the_helper_compiles_its_share_and_this_process_loads_it(
    tmp_path: Path, two_processes: None
) -> None:
    m = _module(tmp_path, "warm_six")
    fns = [getattr(m, f"f{i}") for i in range(6)]
    jobs = [_job(f, ARRAY) for f in fns]
    shares = warm._shares(jobs, 2)
    assert sorted(len(s) for s in shares) == [3, 3]  # equal sizes: three each
    warm.compile_all(jobs)
    mine = {j.name for j in shares[0]}
    for f in fns:
        assert list(f.overloads) == [(ARRAY,)]
        assert _loaded(f) == (f.py_func.__name__ not in mine), f.py_func.__name__
    x = np.arange(4.0)
    assert [f(x) for f in fns] == [f.py_func(x) for f in fns]


def test_jobs_with_a_common_callee_share_a_process(tmp_path: Path, two_processes: None) -> None:
    m = _module(tmp_path, "warm_shared")
    jobs = [
        _job(m.uses_shared_a, numba.float64),
        _job(m.f0, ARRAY),
        _job(m.uses_shared_b, numba.float64),
    ]
    shares = warm._shares(jobs, 2)
    together = next(s for s in shares if jobs[0] in s)
    assert jobs[2] in together
    assert jobs[1] not in together
    warm.compile_all(jobs)
    assert m.uses_shared_a(1.0) == 2.0
    assert m.uses_shared_b(1.0) == 16.0


def test_a_job_that_fails_is_left_to_the_call_that_names_its_block(
    tmp_path: Path, two_processes: None
) -> None:
    """The pre-pass swallows a compile error: the others are compiled all the same, and
    the failing function raises at its own first call (where a run blames its block, as
    tests/core/test_master.py's untypable kernel checks in both engines)."""
    m = _module(tmp_path, "warm_bad", SOURCE + "\n\n@njit(cache=True)\ndef bad(x):\n"
                "    return undefined_name(x)\n")  # fmt: skip
    jobs = [_job(m.bad, numba.float64), *(_job(getattr(m, f"f{i}"), ARRAY) for i in range(3))]
    warm.compile_all(jobs)
    assert all(len(getattr(m, f"f{i}").signatures) == 1 for i in range(3))
    assert not m.bad.signatures
    with pytest.raises(numba.core.errors.TypingError, match="undefined_name"):
        m.bad(1.0)


def test_a_hung_helper_is_killed_and_its_share_compiled_here(
    tmp_path: Path, two_processes: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    m = _module(tmp_path, "warm_hung")
    monkeypatch.setattr(warm, "HELPER_GRACE_S", 0.2)

    def stuck_in_helper(fn: Any) -> warm.Job:
        def compile_() -> Any:
            if warm._IN_HELPER in os.environ:
                time.sleep(60.0)
            return fn.compile((ARRAY,))

        return warm.Job(fn.py_func.__name__, compile_, (fn,), ((fn, (ARRAY,)),))

    fns = [m.f0, m.f1]
    start = time.monotonic()
    warm.compile_all([stuck_in_helper(f) for f in fns])
    assert time.monotonic() - start < 30.0
    for f in fns:
        assert list(f.overloads) == [(ARRAY,)]
        assert not _loaded(f)


def test_warm_jobs_fork_no_helper(
    tmp_path: Path, two_processes: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    m = _module(tmp_path, "warm_again")
    jobs = [_job(getattr(m, f"f{i}"), ARRAY) for i in range(4)]
    warm.compile_all(jobs)  # compiled (in part by a helper) and cached
    assert all(warm._cached(j) for j in jobs)

    def no_fork() -> int:
        raise AssertionError("forked a helper for compiled jobs")

    monkeypatch.setattr(os, "fork", no_fork)
    warm.compile_all(jobs)


def test_the_number_of_processes_is_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COSIM_COMPILE_PROCESSES", "1")
    assert warm.processes() == 1
    if hasattr(os, "fork") and sys.platform.startswith("linux"):
        monkeypatch.setenv("COSIM_COMPILE_PROCESSES", "3")
        monkeypatch.setattr(warm, "_other_threads", lambda: False)
        assert warm.processes() == 3
        release = threading.Event()
        other = threading.Thread(target=release.wait)
        other.start()
        try:
            monkeypatch.undo()
            monkeypatch.setenv("COSIM_COMPILE_PROCESSES", "3")
            assert warm.processes() == 1  # another thread's locks would not be in a fork
        finally:
            release.set()
            other.join()
        monkeypatch.setattr(warm, "_other_threads", lambda: False)
        monkeypatch.setenv(warm._IN_HELPER, "1")  # a helper forks no helpers
        assert warm.processes() == 1
        monkeypatch.delenv(warm._IN_HELPER)
        for bad in ("0", "two"):
            monkeypatch.setenv("COSIM_COMPILE_PROCESSES", bad)
            with pytest.raises(ConfigError, match="COSIM_COMPILE_PROCESSES: must be an integer"):
                warm.processes()
