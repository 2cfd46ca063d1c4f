"""The sweep's table: one row per run, written as the runs finish, readable to resume.

Files in the output directory
-----------------------------
``sweep.csv``
    ``index,seed,KEY...,status,METRIC...,error``: one row per run. A key's value is JSON
    (``120.0``, ``[1.0, 2.0]``, ``"forward"``: exactly what the run set); a metric is
    ``repr`` of the double (exact; ``nan``, ``inf``), empty for a failed run; ``status`` is
    ``ok`` or ``failed``, ``error`` the failed run's one-line message. During the sweep
    rows are appended as each task's result arrives (one write and flush per task);
    at the end the file is rewritten, atomically, in the order of ``index``. The same
    sweep gives the same bytes whatever the engine.
``sweep.json``
    What the sweep is (diagram file and the SHA-256 of its text, fixed overrides, specs,
    seed, signals, columns): ``--resume`` continues a table only for the same sweep.
``sweep_log.csv``
    Provenance, one line per executed run: ``index,worker,mode,wall_s,finished``
    (``host:pid``, ``batch`` | ``run``, the run's wall time, an ISO timestamp). A resumed
    sweep appends to it; a run that is executed twice appears twice.
``sweep.parquet``
    The table again, typed, when pyarrow is installed.

Resume: the rows of ``sweep.csv`` whose index, seed and values are those of the planned
run are kept and not run again; a last line cut short (the process was killed while
writing it) is dropped.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError
from cosim.sweep.runner import Row

TABLE, DEFINITION, LOG, PARQUET = "sweep.csv", "sweep.json", "sweep_log.csv", "sweep.parquet"
LOG_HEADER = ("index", "worker", "mode", "wall_s", "finished")


def header(keys: Sequence[str], metrics: Sequence[str]) -> list[str]:
    return ["index", "seed", *keys, "status", *metrics, "error"]


def row_cells(row: Row) -> list[str]:
    """The CSV cells of ``row``."""
    if row.status == "ok":
        metrics = [repr(float(v)) for v in row.metrics]
    else:
        metrics = [""] * len(row.metrics)
    return [str(row.index), str(row.seed), *(json.dumps(v) for v in row.values), row.status,
            *metrics, row.error]  # fmt: skip


def _csv_text(rows: Iterable[list[str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


@dataclass
class TableWriter:
    """Appends rows (and the log) as tasks finish; :meth:`finish` sorts, atomically."""

    directory: Path
    columns: list[str]

    @property
    def path(self) -> Path:
        return self.directory / TABLE

    def start(self, kept: Sequence[Row]) -> None:
        """A new table with the rows ``kept`` (resumed), and the log opened for appending."""
        self._write(kept)
        log = self.directory / LOG
        if not log.exists() or log.stat().st_size == 0:
            log.write_text(_csv_text([list(LOG_HEADER)]))

    def append(self, rows: Sequence[Row]) -> None:
        """One write and flush per task (fsync'd: a kill loses at most the task in flight)."""
        with open(self.path, "a", encoding="utf-8", newline="") as f:
            f.write(_csv_text(row_cells(r) for r in rows))
            f.flush()
            os.fsync(f.fileno())
        stamp = [
            [str(r.index), r.worker, r.mode, f"{r.wall:.6f}",
             time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(r.finished))
             + f".{int((r.finished % 1) * 1e6):06d}Z"]
            for r in rows
        ]  # fmt: skip
        with open(self.directory / LOG, "a", encoding="utf-8", newline="") as f:
            f.write(_csv_text(stamp))
            f.flush()

    def finish(self, rows: Sequence[Row]) -> Path:
        """The table in index order (atomic replace; Parquet is write_parquet's)."""
        self._write(sorted(rows, key=lambda r: r.index))
        return self.path

    def _write(self, rows: Sequence[Row]) -> None:
        """The table: the header and ``rows`` (atomic replace)."""
        _atomic_write(self.path, _csv_text([self.columns, *(row_cells(r) for r in rows)]))


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# --------------------------------------------------------------------------- reading


@dataclass
class Table:
    """A sweep table read back: its columns and rows of cells (strings)."""

    columns: list[str]
    rows: list[list[str]]

    def column(self, name: str) -> list[str]:
        i = self.columns.index(name)
        return [r[i] for r in self.rows]

    def values(self, name: str) -> list[Any]:
        """A key column decoded (JSON) or a metric column as floats (nan when empty)."""
        cells = self.column(name)
        if name in ("index", "seed"):
            return [int(c) for c in cells]
        if name in ("status", "error"):
            return cells
        return [decode(c) for c in cells]


def decode(cell: str) -> Any:
    """A cell of a key column (JSON) or a metric (``repr`` of a double; empty: nan)."""
    if cell in ("", "nan", "inf", "-inf"):
        return float(cell or "nan")
    return json.loads(cell)


def read_table(path: str | os.PathLike[str]) -> Table:
    """Read ``sweep.csv``; a last line cut short (no newline, or too few cells) is
    dropped."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("no such sweep table", file=p) from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ConfigError("empty sweep table (no header)", file=p)
    columns = rows[0]
    body = [r for r in rows[1:] if len(r) == len(columns)]
    return Table(columns, body)


def write_parquet(directory: Path, columns: Sequence[str], rows: Sequence[Row],
                  keys: Sequence[str]) -> Path | None:  # fmt: skip
    """``sweep.parquet`` (typed columns), or None without pyarrow."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    ordered = sorted(rows, key=lambda r: r.index)
    data: dict[str, Any] = {
        "index": pa.array([r.index for r in ordered], pa.int64()),
        "seed": pa.array([r.seed for r in ordered], pa.uint64()),
    }
    for i, k in enumerate(keys):
        vals = [r.values[i] for r in ordered]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            data[k] = pa.array([float(v) for v in vals], pa.float64())
        else:
            data[k] = pa.array([json.dumps(v) for v in vals], pa.string())
    data["status"] = pa.array([r.status for r in ordered], pa.string())
    metrics = columns[3 + len(keys) : -1]
    for i, m in enumerate(metrics):
        data[m] = pa.array(
            [float(r.metrics[i]) if r.status == "ok" else None for r in ordered], pa.float64()
        )
    data["error"] = pa.array([r.error for r in ordered], pa.string())
    path = directory / PARQUET
    tmp = directory / f".{PARQUET}.{os.getpid()}.tmp"
    pq.write_table(pa.table(data), tmp)
    os.replace(tmp, path)
    return path
