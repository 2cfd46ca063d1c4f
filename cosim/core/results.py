"""Results of a run: the recorded signals, time-major, and their files (npz, CSV, MAT).

The master builds a :class:`Results` from its preallocated record buffer; users read it::

    result.time                 # (N,) s
    result["arm.q"]             # (N, 6): every channel of port q of block arm (a view)
    result["servo.tau[2]"]      # (N,): channel 2 of that port
    result["servo.tau[0:3]"]    # (N, 3): channels 0, 1, 2
    result.columns()            # ["arm.q[0]", ..., "servo.tau[5]"]: the flat column names
    result.save("out/run.csv"); Results.load("out/run.csv")

Data layout
-----------
``data`` is one ``(N, W)`` float64 array, one row per recorded tick (time-major). Each
signal (``"block.port"``, or a channel selection, see below) owns the contiguous columns
``offset .. offset + width - 1``; the signals tile the columns exactly (no gap, no
overlap), and the flat column names ``block.port[i]`` (width-1 ports too:
``block.port[0]``) name the columns in data order (a channel recorded both with its port
and on its own appears twice). :attr:`Results.names` lists the signals in that order.

A Results is read-only: ``time``, ``data`` and every signal returned are read-only views
of the arrays given to the constructor (copy them to modify). An incomplete result (a run
that failed or was interrupted) has ``complete=False`` and ``error`` set to the reason;
that mark survives every file format.

File formats
------------
Every format stores the same *header*, a JSON object::

    {"format": "cosim-results", "version": 1,
     "signals": {"block.port": [offset, width], ...},
     "units": {"block.port": "rad", ...}, "metadata": {...},
     "complete": true, "error": null}

``.npz`` (:func:`numpy.savez`, uncompressed)
    arrays ``time`` (N,), ``data`` (N, W) and ``header`` (a 0-d unicode array holding the
    JSON). Bitwise round trip.
``.csv`` (UTF-8, ``\\n`` line ends)
    six leading comment lines ``# key: <one-line JSON>`` for ``cosim-results`` (the
    version), ``signals``, ``units``, ``metadata``, ``complete`` and ``error``; then the
    header row ``time,block.port[0],block.port[1],...`` (:meth:`Results.columns`) and one
    row per sample. Numbers are written with :func:`repr` (the shortest string that reads
    back to the same double, ``nan``, ``inf``), so the round trip is exact.
    ``pandas.read_csv(path, comment="#")`` reads it with the column names; the header row
    is line 7, so ``numpy.loadtxt(path, delimiter=",", skiprows=7)`` gives the
    ``(N, 1 + W)`` table. On loading, the comment lines are optional and other comment
    lines are ignored, so a plain ``time,...`` CSV loads: without a ``signals`` line,
    consecutive columns ``name[0]``, ``name[1]``, ... form the signal ``name``, columns
    ``name[2]``, ``name[3]`` the selection ``name[2:4]``, and a bare ``name`` column is a
    width-1 signal.
``.mat`` (MATLAB 5, :func:`scipy.io.savemat`)
    MATLAB names cannot contain ``.``, so the file holds: ``time`` (N x 1), ``data``
    (N x W), ``columns`` (W x 1 cellstr of ``block.port[i]``), ``signals`` (a struct with
    one field per signal, holding the 1-based column indices of that signal, so that
    ``data(:, signals.arm_q)`` is ``result["arm.q"]``), ``complete`` (0/1), ``error``
    (char, empty when none) and ``header`` (char, the JSON above, ASCII-escaped;
    ``jsondecode(header)`` in MATLAB). A field name is the signal name with every
    character outside ``[A-Za-z0-9]`` replaced by ``_`` (``arm.q`` -> ``arm_q``),
    prefixed with ``s`` when it does not start with a letter, cut to 63 characters and
    suffixed ``_2``, ``_3``, ... on a clash. Loading reads ``time``, ``data`` and
    ``header`` only (the authoritative copy), so the round trip is exact whatever the
    names.

Signal names
------------
A signal is a whole port, ``block.port``, or a recorded selection of its channels,
``block.port[i]`` (one channel) or ``block.port[i:j]`` (channels ``i .. j-1``; results
built by hand may hold such selections — the master records whole ports). ``block`` and
``port`` are non-empty, with no whitespace and none of ``. , [ ] " # :`` (the characters
the CSV header and the channel syntax reserve). Lookups use the port's own channel
numbers whatever was recorded: with ``arm.q[1:3]`` recorded, ``result["arm.q[2]"]`` is
its second column.
"""

from __future__ import annotations

import difflib
import json
import os
import re
import zipfile
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, NoReturn

import numpy as np
from numpy.typing import NDArray

from cosim.errors import ConfigError, CosimError, InputError, did_you_mean

Array = NDArray[np.float64]
Format = Literal["npz", "csv", "mat"]

#: The file formats :meth:`Results.save` writes and :meth:`Results.load` reads.
FORMATS: tuple[str, ...] = ("npz", "csv", "mat")

_TAG = "cosim-results"
_VERSION = 1
_PART = r'[^\s.,\[\]"#:]+'
# A signal name: a whole port, or the channels [lo] / [lo:hi] of one (the master names a
# recorded channel selection so).
_NAME = re.compile(rf"(?P<base>{_PART}\.{_PART})(?:\[(?P<lo>\d+)(?::(?P<hi>\d+))?\])?")
# A lookup key with a channel selection; the base is checked against the recorded ones.
_REF = re.compile(r"(?P<base>.+?)\[(?P<lo>\d+)(?::(?P<hi>\d+))?\]")
_CSV_KEYS = ("cosim-results", "signals", "units", "metadata", "complete", "error")
_MAT_FIELD_MAX = 63  # MATLAB namelengthmax


class UnknownSignalError(CosimError, KeyError):
    """A signal name (``"block.port"`` or ``"block.port[i]"``) that is not in the results."""

    def __str__(self) -> str:
        # KeyError.__str__ would wrap the message in quotes.
        return str(self.args[0]) if self.args else ""


class Results:
    """Recorded signals of one run, time-major.

    Parameters
    ----------
    time
        ``(N,)`` sample times [s], strictly increasing.
    data
        ``(N, W)`` samples, one row per record; float64 input is kept without a copy.
    signals
        ``"block.port" -> (column offset, width)``; the signals tile the ``W`` columns
        exactly.
    units
        ``"block.port" -> unit`` (``"rad"``, ``"N m"``, ``"1"``) for some or all signals.
    metadata
        JSON-able facts about the run (diagram text, cosim version, dt, t0, scheme, ticks,
        wall time, ...). Numpy scalars and arrays are converted to numbers and lists;
        tuples become lists (the stored form is what every file gives back). The key
        ``"name"`` (else ``"diagram"``) titles the figures (see
        :func:`cosim.figures.signals.plot_signals`).
    complete
        False for a run that stopped early; then ``error`` must give the reason.
    error
        Why the run stopped (``None`` for a complete run).

    Raises
    ------
    InputError
        A shape, a signal table, a unit or the metadata is invalid (the message names it).
    """

    __slots__ = (
        "_complete",
        "_data",
        "_error",
        "_index",
        "_metadata",
        "_names",
        "_ports",
        "_time",
        "_units",
    )

    def __init__(
        self,
        time: Array,
        data: Array,
        signals: Mapping[str, tuple[int, int]],
        units: Mapping[str, str] | None = None,
        metadata: Mapping[str, Any] | None = None,
        complete: bool = True,
        error: str | None = None,
    ):
        t = _float_array(time, "time")
        x = _float_array(data, "data")
        if t.ndim != 1:
            raise InputError(f"time: expected shape (N,), got {t.shape}")
        if x.ndim != 2 or x.shape[0] != t.shape[0]:
            raise InputError(f"data: expected shape (N, W) with N = {t.shape[0]}, got {x.shape}")
        if not np.all(np.isfinite(t)):
            raise InputError("time: contains NaN or inf")
        if t.shape[0] > 1 and not np.all(np.diff(t) > 0.0):
            k = int(np.argmin(np.diff(t) > 0.0))
            raise InputError(
                f"time: must be strictly increasing; sample {k + 1} ({float(t[k + 1])!r}) "
                f"follows {float(t[k])!r}"
            )
        self._index = _check_signals(signals, x.shape[1])
        self._names = tuple(self._index)
        # "block.port" -> [(first channel, end channel, column offset), ...] in data order
        self._ports: dict[str, list[tuple[int, int, int]]] = {}
        for name, (offset, width) in self._index.items():
            base, lo = _base_and_first(name)
            self._ports.setdefault(base, []).append((lo, lo + width, offset))
        self._units = MappingProxyType(_check_units(units, self._index))
        self._metadata = MappingProxyType(_normalise_metadata(metadata))
        if not isinstance(complete, bool | np.bool_):
            raise InputError(f"complete: expected a bool, got {type(complete).__name__}")
        complete = bool(complete)
        if error is not None and not isinstance(error, str):
            raise InputError(f"error: expected a str or None, got {type(error).__name__}")
        if complete and error is not None:
            raise InputError("error: a complete result carries no error (got one)")
        if not complete and not error:
            raise InputError("error: an incomplete result needs the reason it stopped")
        self._complete = complete
        self._error = error
        self._time = t.view()
        self._time.flags.writeable = False
        self._data = x.view()
        self._data.flags.writeable = False

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """Pickle by the constructor's arguments: a result crosses process boundaries (a
        sweep's worker, a Dask task, ``multiprocessing``) and is checked again on arrival."""
        return (
            type(self),
            (
                np.asarray(self._time),
                np.asarray(self._data),
                dict(self._index),
                dict(self._units),
                dict(self._metadata),
                self._complete,
                self._error,
            ),
        )

    # ------------------------------------------------------------------ access

    @property
    def time(self) -> Array:
        """``(N,)`` sample times [s] (read-only)."""
        return self._time

    @property
    def data(self) -> Array:
        """``(N, W)`` every recorded column, in the order of :meth:`columns` (read-only)."""
        return self._data

    @property
    def names(self) -> tuple[str, ...]:
        """The recorded signals ``"block.port"``, in data (column) order."""
        return self._names

    @property
    def signals(self) -> Mapping[str, tuple[int, int]]:
        """``"block.port" -> (column offset, width)``, in data order (read-only)."""
        return MappingProxyType(self._index)

    @property
    def units(self) -> Mapping[str, str]:
        """``"block.port" -> unit`` for the signals that declared one (read-only)."""
        return self._units

    @property
    def metadata(self) -> Mapping[str, Any]:
        """The run's metadata in its stored (JSON) form (read-only mapping)."""
        return self._metadata

    @property
    def complete(self) -> bool:
        """Whether the run reached its end (False: failed or interrupted, see :attr:`error`)."""
        return self._complete

    @property
    def error(self) -> str | None:
        """Why the run stopped early, or ``None`` for a complete run."""
        return self._error

    def width(self, name: str) -> int:
        """Number of channels of the recorded signal ``name`` (a key of :attr:`signals`)."""
        hit = self._index.get(name)
        if hit is None:
            self._unknown(name)
        return hit[1]

    def columns(self) -> list[str]:
        """The flat column names ``block.port[i]`` in data order (width 1: ``block.port[0]``).

        ``i`` is the channel of the port: a recorded selection ``arm.q[1:3]`` gives
        ``arm.q[1]``, ``arm.q[2]``.
        """
        out: list[str] = []
        for name, (_, width) in self._index.items():
            base, lo = _base_and_first(name)
            out += [f"{base}[{lo + i}]" for i in range(width)]
        return out

    def column_range(self, key: str) -> range:
        """The columns of :attr:`data` that ``key`` reads (what ``self[key]`` views)."""
        cols, _ = self._resolve(key)
        return range(cols.start, cols.stop)

    def __getitem__(self, key: str) -> Array:
        """The recorded values of ``key``, a read-only view of :attr:`data`.

        ``"block.port"`` (or any name in :attr:`signals`) -> ``(N, width)``;
        ``"block.port[i]"`` -> ``(N,)`` channel ``i`` of the port;
        ``"block.port[i:j]"`` -> ``(N, j - i)`` channels ``i .. j-1``.
        """
        cols, single = self._resolve(key)
        return self._data[:, cols.start] if single else self._data[:, cols]

    def __contains__(self, key: object) -> bool:
        if not isinstance(key, str):
            return False
        try:
            self._resolve(key)
        except UnknownSignalError:
            return False
        return True

    def __len__(self) -> int:
        """Number of samples N."""
        return int(self._time.shape[0])

    # A Results is not a sequence of samples; iterate over ``names`` or ``time`` instead.
    __iter__ = None

    def __repr__(self) -> str:
        n = len(self)
        span = f"t = {self._time[0]:g} .. {self._time[-1]:g} s" if n else "no samples"
        state = "complete" if self._complete else f"INCOMPLETE: {self._error}"
        head = (
            f"<Results: {n} sample{'s' if n != 1 else ''}, {span}, "
            f"{len(self._names)} signal{'s' if len(self._names) != 1 else ''} "
            f"({self._data.shape[1]} columns), {state}>"
        )
        shown = self._names[:20]
        pad = max((len(s) for s in shown), default=0)
        lines = [head]
        for s in shown:
            unit = self._units.get(s)
            lines.append(
                f"  {s:<{pad}}  width {self._index[s][1]}" + (f"  [{unit}]" if unit else "")
            )
        if len(self._names) > len(shown):
            lines.append(f"  ... and {len(self._names) - len(shown)} more")
        return "\n".join(lines)

    def _resolve(self, key: str) -> tuple[slice, bool]:
        """``key`` -> (column slice of data, whether it names a single channel)."""
        if not isinstance(key, str):
            raise UnknownSignalError(
                f"signal names are strings like 'block.port', got {type(key).__name__}"
            )
        m = _REF.fullmatch(key)
        single = m is not None and m["hi"] is None
        hit = self._index.get(key)
        if hit is not None:
            return slice(hit[0], hit[0] + hit[1]), single
        if m is None:
            self._unknown(key)
        base, lo = m["base"], int(m["lo"])
        hi = lo + 1 if single else int(m["hi"])
        spans = self._ports.get(base)
        if spans is None:
            self._unknown(base, key[len(base) :])
        if hi <= lo:
            raise UnknownSignalError(f"'{key}': empty channel range (need i < j in [i:j])")
        for first, end, offset in spans:
            if first <= lo and hi <= end:
                return slice(offset + lo - first, offset + hi - first), single
        what = f"channel {lo}" if single else f"channels {lo}..{hi - 1}"
        if base in self._index:
            width = self._index[base][1]
            raise UnknownSignalError(
                f"signal '{base}' has {width} channel{'s' if width > 1 else ''} "
                f"(0..{width - 1}); no {what}"
            )
        recorded = ", ".join(n for n in self._names if _base_and_first(n)[0] == base)
        raise UnknownSignalError(f"{what} of '{base}' not recorded (recorded: {recorded})")

    def _unknown(self, name: str, suffix: str = "") -> NoReturn:
        pool = list(self._ports) if suffix else list(self._names)
        close = difflib.get_close_matches(name, pool, n=1)
        if close:
            hint = f" (did you mean '{close[0]}{suffix}'?)"
        elif not self._names:
            hint = " (no signals were recorded)"
        else:
            listed = ", ".join(self._names[:5]) + (", ..." if len(self._names) > 5 else "")
            hint = f" (recorded: {listed})"
        raise UnknownSignalError(f"unknown signal '{name}{suffix}'{hint}")

    # ------------------------------------------------------------------ files

    def save(self, path: str | os.PathLike[str], format: Format | None = None) -> Path:
        """Write the results to ``path`` (see the module docstring for each format).

        The format comes from the suffix (``.npz``, ``.csv``, ``.mat``) unless ``format``
        is given. Parent directories are created; the file is written to a temporary
        name first and then renamed, so an interrupted save leaves no partial file.

        Returns
        -------
        Path
            The path written.
        """
        p = Path(path)
        fmt = _format(p, format)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(f".{p.name}.tmp")
        try:
            with tmp.open("wb") as fh:
                if fmt == "npz":
                    self._write_npz(fh)
                elif fmt == "mat":
                    self._write_mat(fh)
                else:
                    fh.write(self._csv_text().encode("utf-8"))
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str], format: Format | None = None) -> Results:
        """Read a results file written by :meth:`save` (format from the suffix unless given).

        Raises
        ------
        ConfigError
            The file is missing or is not a valid results file (names the file).
        InputError
            The format cannot be told from the suffix, or ``format`` is unknown.
        """
        p = Path(path)
        fmt = _format(p, format)
        if not p.is_file():
            raise ConfigError("no such results file", file=p)
        try:
            if fmt == "npz":
                return _read_npz(p)
            if fmt == "mat":
                return _read_mat(p)
            return _read_csv(p)
        except (ConfigError, InputError) as exc:
            if isinstance(exc, ConfigError) and exc.file is not None:
                raise
            raise ConfigError(str(exc), file=p) from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"cannot read {fmt} results: {exc}", file=p) from None

    def _header(self) -> dict[str, Any]:
        return {
            "format": _TAG,
            "version": _VERSION,
            "signals": {name: list(ow) for name, ow in self._index.items()},
            "units": dict(self._units),
            "metadata": dict(self._metadata),
            "complete": self._complete,
            "error": self._error,
        }

    def _write_npz(self, fh: Any) -> None:
        header = json.dumps(self._header(), ensure_ascii=False)
        np.savez(fh, time=self._time, data=self._data, header=np.array(header))

    def _write_mat(self, fh: Any) -> None:
        import scipy.io

        fields = _mat_fields(self._names)
        struct = {
            field: np.arange(off + 1, off + w + 1, dtype=np.float64).reshape(1, w)
            for field, (off, w) in zip(fields, self._index.values(), strict=True)
        }
        cols = np.empty((self._data.shape[1], 1), dtype=object)
        for i, c in enumerate(self.columns()):
            cols[i, 0] = c
        scipy.io.savemat(
            fh,
            {
                "time": self._time.reshape(-1, 1),
                "data": self._data,
                "columns": cols,
                "signals": struct,
                "complete": np.uint8(self._complete),
                "error": self._error or "",
                "header": json.dumps(self._header(), ensure_ascii=True),
            },
            long_field_names=True,
        )

    def _csv_text(self) -> str:
        h = self._header()
        lines = [f"# cosim-results: {_VERSION}"]
        lines += [f"# {key}: {json.dumps(h[key], ensure_ascii=False)}" for key in _CSV_KEYS[1:]]
        lines.append(",".join(["time", *self.columns()]))
        table = np.column_stack([self._time, self._data]).tolist()
        lines += [",".join(map(repr, row)) for row in table]
        return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- validation


def _float_array(value: Any, what: str) -> Array:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what}: expected a float array ({exc})") from None


def _check_signals(signals: Mapping[str, Any], n_columns: int) -> dict[str, tuple[int, int]]:
    """Validate ``name -> (offset, width)`` and return it sorted by offset."""
    if not isinstance(signals, Mapping):
        raise InputError(f"signals: expected a mapping, got {type(signals).__name__}")
    table: list[tuple[int, int, str]] = []
    for name, ow in signals.items():
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise InputError(
                f"signals: invalid name {name!r} (expected 'block.port', 'block.port[i]' or "
                "'block.port[i:j]'; no whitespace or any of , [ ] \" # : in the names)"
            )
        try:
            offset, width = ow
            if isinstance(offset, bool) or isinstance(width, bool):
                raise TypeError
            offset, width = int(offset.__index__()), int(width.__index__())
        except (TypeError, ValueError, AttributeError):
            raise InputError(
                f"signals['{name}']: expected (offset, width) integers, got {ow!r}"
            ) from None
        if offset < 0 or width < 1:
            raise InputError(
                f"signals['{name}']: need offset >= 0 and width >= 1, got ({offset}, {width})"
            )
        m = _NAME.fullmatch(name)
        if m["lo"] is not None:
            lo = int(m["lo"])
            hi = lo + 1 if m["hi"] is None else int(m["hi"])
            if hi - lo != width:
                raise InputError(
                    f"signals['{name}']: the name selects {max(hi - lo, 0)} channel"
                    f"{'s' if hi - lo != 1 else ''} but the width is {width}"
                )
        table.append((offset, width, name))
    table.sort()
    end = 0
    previous = ""
    for offset, width, name in table:
        if offset < end:
            raise InputError(
                f"signals: '{name}' (columns {offset}..{offset + width - 1}) overlaps "
                f"'{previous}' (columns ..{end - 1})"
            )
        if offset > end:
            raise InputError(f"signals: columns {end}..{offset - 1} belong to no signal")
        end = offset + width
        previous = name
    if end != n_columns:
        if end > n_columns:
            raise InputError(
                f"signals: '{previous}' ends at column {end - 1} but data has "
                f"{n_columns} column{'s' if n_columns != 1 else ''}"
            )
        raise InputError(f"signals: columns {end}..{n_columns - 1} belong to no signal")
    return {name: (offset, width) for offset, width, name in table}


def _base_and_first(name: str) -> tuple[str, int]:
    """``"arm.q[1:3]"`` -> ``("arm.q", 1)``; ``"arm.q"`` -> ``("arm.q", 0)``."""
    m = _NAME.fullmatch(name)
    assert m is not None  # names are validated on construction
    return m["base"], 0 if m["lo"] is None else int(m["lo"])


def _check_units(
    units: Mapping[str, str] | None, index: Mapping[str, tuple[int, int]]
) -> dict[str, str]:
    if units is None:
        return {}
    if not isinstance(units, Mapping):
        raise InputError(f"units: expected a mapping, got {type(units).__name__}")
    out: dict[str, str] = {}
    for name in index:  # data order
        if name in units:
            unit = units[name]
            if not isinstance(unit, str):
                raise InputError(f"units['{name}']: expected a str, got {type(unit).__name__}")
            out[name] = unit
    for name in units:
        if name not in index:
            raise InputError(f"units: unknown signal {name!r}{did_you_mean(name, index)}")
    return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serializable")


def _normalise_metadata(metadata: Mapping[str, Any] | None) -> dict[str, Any]:
    if metadata is None:
        return {}
    if not isinstance(metadata, Mapping):
        raise InputError(f"metadata: expected a mapping, got {type(metadata).__name__}")
    out: dict[str, Any] = {}
    for key, value in metadata.items():
        if not isinstance(key, str):
            raise InputError(f"metadata: keys must be str, got {key!r}")
        try:
            out[key] = json.loads(json.dumps(value, default=_json_default))
        except (TypeError, ValueError) as exc:
            raise InputError(f"metadata['{key}']: not JSON-serializable ({exc})") from None
    return out


def _format(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in FORMATS:
            hint = did_you_mean(format, FORMATS)
            raise InputError(f"format: unknown format {format!r}{hint}; use one of npz, csv, mat")
        return format
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise InputError(
            f"{path}: cannot tell the format from the suffix {path.suffix!r}; "
            "use .npz, .csv or .mat, or pass format="
        )
    return suffix


def _mat_fields(names: tuple[str, ...]) -> list[str]:
    """MATLAB struct field names for ``names`` (see the module docstring)."""
    fields: list[str] = []
    taken: set[str] = set()
    for name in names:
        base = re.sub(r"[^A-Za-z0-9]", "_", name)
        if not base[0].isalpha():
            base = "s" + base
        base = base[:_MAT_FIELD_MAX]
        field, k = base, 1
        while field in taken:
            k += 1
            tail = f"_{k}"
            field = base[: _MAT_FIELD_MAX - len(tail)] + tail
        taken.add(field)
        fields.append(field)
    return fields


# --------------------------------------------------------------------------- readers


def _from_header(time: Array, data: Array, text: str) -> Results:
    try:
        h = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"malformed header JSON ({exc})") from None
    if not isinstance(h, dict) or h.get("format") != _TAG:
        raise ConfigError("not a cosim results file (no 'cosim-results' header)")
    if h.get("version") != _VERSION:
        raise ConfigError(f"unsupported results version {h.get('version')!r} (expected 1)")
    missing = [k for k in ("signals", "units", "metadata", "complete", "error") if k not in h]
    if missing:
        raise ConfigError(f"header lacks {', '.join(missing)}")
    signals = h["signals"]
    if not isinstance(signals, dict):
        raise ConfigError("header: 'signals' is not a table")
    return Results(
        time,
        data,
        {k: tuple(v) if isinstance(v, list) else v for k, v in signals.items()},
        units=h["units"],
        metadata=h["metadata"],
        complete=h["complete"],
        error=h["error"],
    )


def _read_npz(path: Path) -> Results:
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"cannot read npz results: {exc}") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise ConfigError("not a cosim results file (a single .npy array, not an .npz archive)")
    with z:
        missing = [k for k in ("time", "data", "header") if k not in z.files]
        if missing:
            raise ConfigError(f"not a cosim results file (no {', '.join(missing)} array)")
        return _from_header(z["time"], z["data"], str(z["header"][()]))


def _read_mat(path: Path) -> Results:
    import scipy.io

    try:
        m = scipy.io.loadmat(path, variable_names=["time", "data", "header"])
    except Exception as exc:  # scipy raises many types (MatReadError, NotImplementedError)
        raise ConfigError(f"cannot read mat results: {exc}") from None
    missing = [k for k in ("time", "data", "header") if k not in m]
    if missing:
        raise ConfigError(f"not a cosim results file (no {', '.join(missing)} variable)")
    header = m["header"]
    text = str(header[0]) if header.size else ""
    time = np.ascontiguousarray(m["time"], dtype=np.float64).reshape(-1)
    data = np.ascontiguousarray(m["data"], dtype=np.float64)
    if data.size == 0:  # MAT keeps no shape for empty arrays: take W from the header
        try:
            width = sum(int(v[1]) for v in json.loads(text)["signals"].values())
        except (ValueError, TypeError, KeyError, IndexError, AttributeError):
            width = 0  # _from_header reports the malformed header
        data = np.zeros((time.shape[0], width))
    return _from_header(time, data, text)


def _read_csv(path: Path) -> Results:
    header: dict[str, Any] = {}
    with path.open("r", encoding="utf-8", newline=None) as fh:
        line_no = 0
        row = ""
        for row in fh:
            line_no += 1
            if not row.startswith("#"):
                break
            key, sep, value = row[1:].strip().partition(": ")
            if sep and key in _CSV_KEYS:
                try:
                    header[key] = json.loads(value)
                except ValueError as exc:
                    raise ConfigError(f"line {line_no}: malformed '{key}' JSON ({exc})") from None
        else:
            row = ""
        cols = row.rstrip("\n").split(",")
        if not row or cols[0] != "time":
            raise ConfigError(f"line {line_no}: expected a header row starting with 'time'")
        body = fh.read()
    if header.get("cosim-results", _VERSION) != _VERSION:
        raise ConfigError(f"unsupported results version {header['cosim-results']!r}")
    if "signals" in header:
        if not isinstance(header["signals"], dict):
            raise ConfigError("the '# signals' line is not a table")
        signals = {k: tuple(v) if isinstance(v, list) else v for k, v in header["signals"].items()}
    else:
        signals = _csv_signals(cols[1:], line_no)
    if body.strip():
        try:
            table = np.loadtxt(
                body.splitlines(), delimiter=",", dtype=np.float64, ndmin=2, comments=None
            )
        except ValueError as exc:
            raise ConfigError(f"data rows after line {line_no}: {exc}") from None
        if table.shape[1] != len(cols):
            raise ConfigError(
                f"data rows have {table.shape[1]} columns, the header row {len(cols)}"
            )
    else:
        table = np.empty((0, len(cols)))
    result = Results(
        np.ascontiguousarray(table[:, 0]),
        np.ascontiguousarray(table[:, 1:]),
        signals,
        units=header.get("units"),
        metadata=header.get("metadata"),
        complete=header.get("complete", True),
        error=header.get("error"),
    )
    if "signals" in header and result.columns() != cols[1:]:
        raise ConfigError(f"line {line_no}: the header row does not match the '# signals' line")
    return result


def _csv_signals(cols: list[str], line_no: int) -> dict[str, tuple[int, int]]:
    """Signals from header columns alone: consecutive channels of one port form a signal.

    ``a.y[0], a.y[1]`` -> ``a.y`` (width 2); ``a.y[2], a.y[3]`` -> ``a.y[2:4]``;
    ``a.y[2]`` -> ``a.y[2]``; a bare ``a.y`` -> ``a.y`` (width 1).
    """
    groups: list[list[Any]] = []  # [base, first channel, end channel, offset, bare]
    for j, col in enumerate(cols):
        m = _REF.fullmatch(col)
        if m is not None and m["hi"] is None:
            base, channel, bare = m["base"], int(m["lo"]), False
        else:
            base, channel, bare = col, 0, True
        last = groups[-1] if groups else None
        if last is not None and not bare and not last[4] and last[0] == base and last[2] == channel:
            last[2] += 1
        else:
            groups.append([base, channel, channel + 1, j, bare])
    signals: dict[str, tuple[int, int]] = {}
    for base, first, end, offset, _ in groups:
        if first == 0:
            name = base
        elif end == first + 1:
            name = f"{base}[{first}]"
        else:
            name = f"{base}[{first}:{end}]"
        if name in signals:
            raise ConfigError(f"line {line_no}: the columns of '{name}' appear twice")
        signals[name] = (offset, end - first)
    return signals


# ---------------------------------------------------------------------------- the run's record file

_RECORD_MAGIC = b"COSIMREC"
_RECORD_FIXED = 40  # magic, header length, rows, width, committed rows (8 bytes each)
_RECORD_COMMITTED = 32  # offset of the committed-rows counter


class RecordSpaceError(CosimError):
    """The run's record file could not be reserved (a full disk): refused before the run."""


class RecordFile:
    """A run's record on disk, written as the run goes: a file that holds the results up
    to the last committed row whatever happens to the process that writes it (a crash,
    ``kill -9``), read back by :func:`load_partial`.

    Layout (little-endian): ``b"COSIMREC"``, then four uint64 — the JSON header's length
    H, the rows reserved R, the record's width W, the rows committed — then the header (a
    :meth:`Results.save` header: signals, units, metadata), then, from the next 4096-byte
    boundary, R rows of ``1 + W`` float64 (time, then the record's columns). The whole
    file is reserved at :meth:`create` (``posix_fallocate``), so a disk without room
    refuses the run before its first tick, naming the path and the size. A chunk's rows
    are written first and the counter after them: a reader never sees a row half written.
    """

    def __init__(self, path: Path, rows: int, width: int, offset: int, fh: Any, mm: Any):
        self.path, self.rows, self.width = path, rows, width
        self._fh, self._mm = fh, mm
        self.table = np.ndarray((rows, 1 + width), np.float64, mm, offset)
        self.committed = 0

    @classmethod
    def create(cls, path: str | os.PathLike[str], rows: int, empty: Results) -> RecordFile:
        """Reserve the record of ``rows`` rows laid out as ``empty`` (a run's results at
        its start: the signals, units and metadata) at ``path``."""
        import mmap

        path = Path(path)
        width = int(empty.data.shape[1])
        header = json.dumps(empty._header(), default=_json_default).encode()
        offset = -(-(_RECORD_FIXED + len(header)) // 4096) * 4096
        size = offset + max(rows, 1) * (1 + width) * 8
        try:
            fh = open(path, "w+b")  # noqa: SIM115 - kept open for the mapping's life
        except OSError as exc:
            raise RecordSpaceError(
                f"cannot create the run's record {path}: {exc.strerror or exc}"
            ) from None
        try:
            if hasattr(os, "posix_fallocate"):
                os.posix_fallocate(fh.fileno(), 0, size)
            else:  # pragma: no cover - not Linux
                fh.truncate(size)
            fh.write(_RECORD_MAGIC)
            fh.write(np.array([len(header), rows, width, 0], "<u8").tobytes())
            fh.write(header)
            fh.flush()
            mm = mmap.mmap(fh.fileno(), size)
        except OSError as exc:
            fh.close()
            path.unlink(missing_ok=True)
            raise RecordSpaceError(
                f"cannot reserve {_megabytes(size)} for the run's record at {path}: "
                f"{exc.strerror or exc}"
            ) from None
        return cls(path, rows, width, offset, fh, mm)

    def commit(self, m0: int, time: Array, data: Array) -> None:
        """Write rows ``m0 ..`` (their times and records), then mark them committed."""
        m1 = m0 + len(time)
        self.table[m0:m1, 0] = time
        self.table[m0:m1, 1:] = data
        self.committed = m1
        self._mm[_RECORD_COMMITTED : _RECORD_COMMITTED + 8] = int(m1).to_bytes(8, "little")

    def close(self, remove: bool = False) -> None:
        """Unmap and close the file (``remove``: and delete it, the run's results saved)."""
        del self.table
        self._mm.close()
        self._fh.close()
        if remove:
            self.path.unlink(missing_ok=True)


def _megabytes(size: int) -> str:
    return f"{size / 1e6:.3g} MB ({size} bytes)"


def load_partial(path: str | os.PathLike[str], error: str | None = None) -> Results:
    """The results in a run's record file (:class:`RecordFile`) up to its last committed
    row, however the run that wrote it ended. They are marked incomplete with ``error``
    (default: the record's own words, how many rows it holds and where it stopped), unless
    every tick was committed and no error is given."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the run's record: {exc.strerror or exc}") from None
    if len(raw) < _RECORD_FIXED or raw[:8] != _RECORD_MAGIC:
        raise InputError(f"{path}: not a cosim run record (no {_RECORD_MAGIC!r} header)")
    n_header, rows, width, committed = (int(v) for v in np.frombuffer(raw, "<u8", 4, 8))
    offset = -(-(_RECORD_FIXED + n_header) // 4096) * 4096
    if committed > rows or len(raw) < offset + committed * (1 + width) * 8:
        raise InputError(f"{path}: a damaged run record ({committed} of {rows} rows, cut short)")
    try:
        header = json.loads(raw[_RECORD_FIXED : _RECORD_FIXED + n_header].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: a damaged run record header: {exc}") from None
    table = np.frombuffer(raw, np.float64, committed * (1 + width), offset)
    table = table.reshape(committed, 1 + width).copy()
    full = committed == rows
    if error is None and not full:
        last = f"t = {table[-1, 0]:.9g} s" if committed else "before its first tick"
        error = f"the run's record ends at {last} ({committed} of {rows} samples committed)"
    header["complete"] = error is None
    header["error"] = error
    return _from_header(table[:, 0].copy(), table[:, 1:].copy(), json.dumps(header))
