"""Traces for the screen: min/max decimation per pixel column and the binary frame.

A frame is one websocket binary message: a little-endian ``uint32`` header length, the
header as UTF-8 JSON (padded with spaces to a multiple of 4 bytes), then ``float32``
values: the time axis, then every series, each as long as the time axis. The header
names the series in that order.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Pixel columns a trace is decimated to (two points each: the min and the max).
COLUMNS = 800


def decimate(t: Array, y: Array, columns: int = COLUMNS) -> tuple[Array, Array]:
    """``(t, y)`` with at most ``2 * columns`` samples that keep every column's peaks.

    The samples are cut into ``columns`` consecutive buckets; each bucket keeps its
    minimum and its maximum (per channel, in the order they occur), placed at the bucket's
    first and last time. A signal of at most ``2 * columns`` samples is returned whole.

    Parameters
    ----------
    t
        (N,) times.
    y
        (N, C) values.
    """
    td, yd = decimate_channels(t, np.asarray(y, dtype=np.float64).reshape(len(t), -1).T, columns)
    return td, yd.T


def decimate_channels(t: Array, y: Array, columns: int = COLUMNS) -> tuple[Array, Array]:
    """:func:`decimate` of channel-major values: ``y`` is (C, N), the result (C, M).

    Each channel is one contiguous row, so the reductions run along memory (the record's
    (N, C) layout reduced over the middle axis costs several times more).
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64).reshape(-1, len(t))
    n = len(t)
    if n <= 2 * columns:
        return t, y
    size = -(-n // columns)
    buckets = -(-n // size)
    pad = buckets * size - n
    yp = np.concatenate([y, np.repeat(y[:, -1:], pad, axis=1)], axis=1) if pad else y
    blocks = yp.reshape(y.shape[0], buckets, size)
    i_min, i_max = blocks.argmin(axis=2), blocks.argmax(axis=2)
    lo = np.take_along_axis(blocks, i_min[:, :, None], axis=2)[:, :, 0]
    hi = np.take_along_axis(blocks, i_max[:, :, None], axis=2)[:, :, 0]
    min_first = i_min <= i_max
    out = np.empty((y.shape[0], 2 * buckets))
    out[:, 0::2] = np.where(min_first, lo, hi)
    out[:, 1::2] = np.where(min_first, hi, lo)
    starts = np.arange(buckets) * size
    ends = np.minimum(starts + size, n) - 1
    tt = np.empty(2 * buckets)
    tt[0::2], tt[1::2] = t[starts], t[ends]
    return tt, out


def encode_frame(header: Mapping[str, Any], t: Array, series: Sequence[Array]) -> bytes:
    """One binary frame (module docstring); ``series`` are 1-D, each as long as ``t``."""
    n = len(t)
    head = dict(header)
    head["length"] = n
    text = json.dumps(head, separators=(",", ":"), allow_nan=False).encode()
    text += b" " * (-len(text) % 4)
    body = np.empty((1 + len(series), n), dtype="<f4")
    with np.errstate(over="ignore"):  # a diverged run: inf on the screen, as in the data
        body[0] = t
        for i, s in enumerate(series):
            body[1 + i] = s
    return struct.pack("<I", len(text)) + text + body.tobytes()


def decode_frame(frame: bytes) -> tuple[dict[str, Any], np.ndarray]:
    """The header and the ``(1 + series, length)`` float32 values of a frame (tests)."""
    (size,) = struct.unpack_from("<I", frame)
    head = json.loads(frame[4 : 4 + size])
    values = np.frombuffer(frame, dtype="<f4", offset=4 + size).reshape(-1, head["length"])
    return head, values
