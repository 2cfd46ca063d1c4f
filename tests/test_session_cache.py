"""tests/conftest.py under pytest-xdist: every worker uses the one loop cache the
controller made, and the controller removes it once, after the last worker is done; a
single file under ``-n auto`` runs in-process (no worker start-up)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("xdist")

CONFTEST = Path(__file__).resolve().parent / "conftest.py"
# each test writes which process it ran in and the loop cache it saw, and checks the
# directory exists while it runs
PROBE = """
import json, os
from pathlib import Path

def test_probe_{i}(tmp_path_factory):
    cache = os.environ["COSIM_CACHE_DIR"]
    assert Path(cache).is_dir()
    out = Path(os.environ["PROBE_OUT"]) / "{i}.json"
    out.write_text(json.dumps([os.environ.get("PYTEST_XDIST_WORKER", "-"), os.getpid(), cache]))
"""


def _run(tmp_path: Path, args: list[str], files: int) -> list[list]:  # type: ignore[type-arg]
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(CONFTEST, suite / "conftest.py")
    for i in range(files):
        (suite / f"test_p{i}.py").write_text(PROBE.format(i=i))
    out = tmp_path / "out"
    out.mkdir()
    # a clean start: not the outer session's cache, nor its xdist worker's identity
    drop = ("COSIM_", "_COSIM_", "PYTEST_")
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env["PROBE_OUT"] = str(out)
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir",
         str(suite), *args], cwd=suite, env=env, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    return [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]


def test_workers_share_one_loop_cache_removed_once_at_the_end(tmp_path: Path) -> None:
    seen = _run(tmp_path, ["-n", "2", "--dist", "loadfile"], files=4)
    assert len(seen) == 4
    assert {w for w, _, _ in seen} == {"gw0", "gw1"}  # both workers ran tests
    caches = {c for _, _, c in seen}
    assert len(caches) == 1  # ... in the one directory
    (cache,) = caches
    assert Path(cache).name.startswith("cosim-test-cache-")
    assert not Path(cache).exists()  # removed after the last worker finished


def test_one_file_under_n_auto_runs_in_process(tmp_path: Path) -> None:
    seen = _run(tmp_path, ["-n", "auto", "test_p0.py"], files=1)
    assert [w for w, _, _ in seen] == ["-"]
    assert not Path(seen[0][2]).exists()
