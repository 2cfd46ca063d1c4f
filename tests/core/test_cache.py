"""The compile cache keeps within its size cap by evicting the least recently used
entries (cosim/core/cache.py), and ``cosim cache info|clear`` shows and empties it."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.core import cache, compiled
from cosim.errors import ConfigError

HOUR = 3600.0


def _entry(directory: Path, stem: str, size: int, used: float) -> None:
    """A fake entry: its source, numba's two files in __pycache__ and its use stamp."""
    (directory / "__pycache__").mkdir(parents=True, exist_ok=True)
    (directory / f"{stem}.py").write_bytes(b"#" * (size // 2))
    (directory / "__pycache__" / f"{stem}.run-12.py311.nbi").write_bytes(b"i" * (size // 4))
    (directory / "__pycache__" / f"{stem}.run-12.py311.1.nbc").write_bytes(b"c" * (size // 4))
    stamp = directory / f"{stem}.used"
    stamp.touch()
    os.utime(stamp, (used, used))


def test_entries_group_an_entrys_files_and_date_it_by_its_last_use(tmp_path: Path) -> None:
    now = time.time()
    _entry(tmp_path, "loop_new", 4000, now - HOUR)
    _entry(tmp_path, "wrap_old", 400, now - 5 * HOUR)
    (tmp_path / "unrelated.txt").write_text("not an entry")
    old, new = cache.entries(tmp_path)
    assert (old.stem, old.kind, old.last_used) == ("wrap_old", "kernel wrappers", now - 5 * HOUR)
    assert len(old.files) == 4
    assert old.size == 400  # 200 + 100 + 100 bytes of files, and the empty stamp
    assert (new.stem, new.size) == ("loop_new", 4000)


def test_eviction_removes_the_least_recently_used_entries_beyond_the_cap(tmp_path: Path) -> None:
    now = time.time()
    for i, hours in enumerate([5, 1, 3, 4, 2]):  # 1000 bytes each, used hours ago
        _entry(tmp_path, f"loop_{i}", 1000, now - hours * HOUR)
    _entry(tmp_path, "wrap_busy", 1000, now - 10)  # used just now by another process
    removed = cache.evict(tmp_path, limit=2500, keep=["loop_3"], now=now)
    # 6000 bytes: the oldest go first (5 h, then 3 h: the 4 h one is this process's),
    # then 2 h, down to 3000, then the 1 h one; the one used 10 s ago stays
    assert [e.stem for e in removed] == ["loop_0", "loop_2", "loop_4", "loop_1"]
    left = {e.stem for e in cache.entries(tmp_path)}
    assert left == {"loop_3", "wrap_busy"}
    assert not list((tmp_path / "__pycache__").glob("loop_0*"))
    assert cache.evict(tmp_path, limit=0, now=now + HOUR) != []  # once idle, all can go


def test_a_new_generated_module_stamps_its_use_and_evicts_beyond_the_cap(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """compiled._import_generated touches the entry it loads and, writing a new one,
    evicts the stale ones (an hour unused) beyond COSIM_CACHE_MAX_MB."""
    now = time.time()
    _entry(tmp_path, "loop_stale", 10_000, now - HOUR)
    monkeypatch.setenv("COSIM_CACHE_MAX_MB", "0.005")  # 5000 bytes
    module = compiled._import_generated(tmp_path / "loop_fresh.py", "x = 41 + 1\n", "t_fresh")
    assert module.x == 42
    (entry,) = cache.entries(tmp_path)
    assert entry.stem == "loop_fresh"
    assert now - 5 <= entry.last_used <= time.time() + 1


def test_the_cap_comes_from_cosim_cache_max_mb(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("COSIM_CACHE_MAX_MB", raising=False)
    assert cache.max_bytes() == 500_000_000
    monkeypatch.setenv("COSIM_CACHE_MAX_MB", "12.5")
    assert cache.max_bytes() == 12_500_000
    for bad in ("lots", "-1", "nan", "inf"):
        monkeypatch.setenv("COSIM_CACHE_MAX_MB", bad)
        with pytest.raises(ConfigError) as info:
            cache.max_bytes()
        assert str(info.value) == (
            f"COSIM_CACHE_MAX_MB: must be a number of megabytes >= 0, got '{bad}'"
        )


def test_cosim_cache_info_and_clear(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("COSIM_CACHE_MAX_MB", raising=False)
    loops = tmp_path / "loops"
    assert main(["cache", "info"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"cache: {loops}",
        "entries: none (cap 500.0 MB, COSIM_CACHE_MAX_MB)",
    ]
    _entry(loops, "loop_a", 3_000_000, 1_700_000_000.0)  # 2023-11-14 22:13:20 UTC
    _entry(loops, "wrap_b", 1_000_000, 1_700_003_600.0)
    _entry(loops, "wrap_c", 200_000, 1_700_007_200.0)
    assert main(["cache", "info"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"cache: {loops}",
        "entries: 3 (2 kernel wrappers, 1 loops)",
        "size: 4.2 MB of a cap of 500.0 MB (COSIM_CACHE_MAX_MB)",
        "least recently used: 2023-11-14 22:13:20 UTC (loop_a)",
        "most recently used: 2023-11-15 00:13:20 UTC (wrap_c)",
    ]
    assert main(["cache", "clear"]) == 0
    assert capsys.readouterr().out == f"removed 3 entries (4.2 MB) from {loops}\n"
    assert cache.entries(loops) == []
    assert main(["cache", "clear"]) == 0  # nothing left: still fine
    assert capsys.readouterr().out == f"removed 0 entries (0.0 MB) from {loops}\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["cache"], "cosim cache: the following arguments are required: action"),
        (["cache", "purge"], "cosim cache: argument action: invalid choice: 'purge'"),
        (["cache", "info"], "COSIM_CACHE_MAX_MB: must be a number of megabytes >= 0"),
    ],
)
def test_bad_use_of_cosim_cache_is_one_line_and_exit_2(
    argv: list[str],
    message: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("COSIM_CACHE_MAX_MB", "a lot")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cosim: error: {message}")
    assert err.count("\n") == 1
