"""A compile cache that is broken or cannot be written costs time, never the run: a
truncated or corrupt numba cache file of a loop is discarded and compiled again with a
warning (it used to break every later run, blaming the first block with an
UnpicklingError), and an unwritable cache folder gives way to a temporary one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = ROOT / "models" / "diagrams" / "servo_tf.toml"


def _run(cache: Path, out: Path, engine: str = "compiled") -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache)}
    return subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(DIAGRAM), "--no-plot", "--engine",
         engine, "--out", str(out)],
        capture_output=True, text=True, timeout=600, env=env, check=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def first(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """A cache holding the compiled loop, and the run's data."""
    base = tmp_path_factory.mktemp("repair")
    done = _run(base / "cache", base / "out")
    assert done.returncode == 0, done.stderr
    assert "warning" not in done.stderr
    wrappers = _run(base / "cache", base / "interpreted", "interpreted")  # its wrappers too
    assert wrappers.returncode == 0, wrappers.stderr
    with np.load(next((base / "out").glob("*.npz"))) as f:
        return base / "cache", f["data"]


def _data(out: Path) -> np.ndarray:
    with np.load(next(out.glob("*.npz"))) as f:
        return f["data"]


@pytest.mark.parametrize("which", ["nbc", "nbi"])
def test_a_truncated_loop_cache_file_is_discarded_and_compiled_again(
    first: tuple[Path, np.ndarray], tmp_path: Path, which: str
) -> None:
    cache, data = first
    broken = tmp_path / "cache"
    shutil.copytree(cache, broken)
    files = sorted((broken / "loops" / "__pycache__").glob(f"loop_*.{which}"))
    assert files, "the loop's numba cache files"
    for f in files:
        f.write_bytes(f.read_bytes()[:100])  # a process killed while writing it
    done = _run(broken, tmp_path / "a")
    assert done.returncode == 0, done.stderr
    warning = [line for line in done.stderr.splitlines() if line.startswith("cosim: warning:")]
    assert len(warning) == 1, done.stderr
    assert "could not be loaded" in warning[0]
    assert "discarded and compiled again" in warning[0]
    np.testing.assert_array_equal(_data(tmp_path / "a"), data)  # the same run, bit for bit
    again = _run(broken, tmp_path / "b")  # repaired: it loads, silently
    assert again.returncode == 0, again.stderr
    assert "warning" not in again.stderr
    np.testing.assert_array_equal(_data(tmp_path / "b"), data)


def test_an_unwritable_cache_folder_falls_back_to_a_temporary_one(
    first: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    _, data = first
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    done = _run(blocker / "cache", tmp_path / "out")  # cannot be created: ENOTDIR
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("cosim: warning:")]
    assert len(lines) == 1, done.stderr
    assert f"the compile cache {blocker / 'cache'} cannot be written" in lines[0]
    assert "set COSIM_CACHE_DIR to a writable folder" in lines[0]
    assert "Traceback" not in done.stderr
    np.testing.assert_array_equal(_data(tmp_path / "out"), data)


def test_truncated_kernel_wrapper_caches_are_repaired_in_the_interpreted_engine(
    first: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    """Every wrapper's numba cache truncated: each is compiled again once (a warning
    each), and the run equals the compiled engine's, bit for bit."""
    cache, data = first
    broken = tmp_path / "cache"
    shutil.copytree(cache, broken)
    files = sorted((broken / "loops" / "__pycache__").glob("wrap_*.nbc"))
    assert files
    for f in files:
        f.write_bytes(f.read_bytes()[:50])
    done = _run(broken, tmp_path / "a", "interpreted")
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("cosim: warning:")]
    assert 1 <= len(warnings) <= len(files), done.stderr
    assert all("discarded and compiled again" in w for w in warnings)
    np.testing.assert_array_equal(_data(tmp_path / "a"), data)
    again = _run(broken, tmp_path / "b", "interpreted")
    assert "warning" not in again.stderr, again.stderr
