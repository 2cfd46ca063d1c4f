"""Surgical edits of a diagram file's text: values replaced in place, comments and layout
kept, verified with tomllib, written atomically (``cosim tune --write``, the workbench's
"save").

It lives under :mod:`cosim.config` so that every writer of diagram files (the command
line, ``cosim serve``) shares it without importing the command line.
"""

from __future__ import annotations

import os
import re
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.errors import CosimError


class TomlEditError(CosimError):
    """The file cannot be edited safely (one line naming it)."""


def toml_float(x: float) -> str:
    text = f"{x:.6g}"
    if not any(c in text for c in ".eEn"):  # a TOML float, not an integer
        text += ".0"
    return text


def replace_file(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file beside it, then a rename),
    keeping its mode; a symlink is followed: its target is edited, the link kept."""
    path = Path(os.path.realpath(path))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# ----------------------------------------------------------- surgical TOML editing


class _UnsupportedError(Exception):
    """The scanner met TOML it does not edit (the file parsed: it is valid TOML)."""


_BARE = re.compile(r"[A-Za-z0-9_-]+")
_SCALAR = re.compile(r"[^\s,\]\}#]+")


@dataclass
class _KeyValue:
    path: tuple[str, ...]  # table path + dotted key
    start: int  # the key's first character
    value: tuple[int, int]  # the value's span
    line_end: int  # index of the newline ending the statement (or len(text))
    elements: list[tuple[int, int]] | None  # spans of an array's elements


@dataclass
class _Header:
    path: tuple[str, ...]
    start: int
    line_end: int
    array: bool


class _Scanner:
    """Statement spans of a TOML document: headers and key/value pairs with their values'
    extents (strings, multi-line strings and arrays, inline tables, comments inside
    arrays). Keys are decoded by tomllib itself."""

    def __init__(self, text: str):
        self.s = text
        self.n = len(text)

    def ws(self, i: int, *, newlines: bool = False) -> int:
        s = self.s
        while i < self.n:
            c = s[i]
            if c in " \t" or (newlines and c in "\r\n"):
                i += 1
            elif newlines and c == "#":
                while i < self.n and s[i] != "\n":
                    i += 1
            else:
                break
        return i

    def eol(self, i: int) -> int:
        """After a statement: optional comment, then a newline (its index) or the end."""
        i = self.ws(i)
        if i < self.n and self.s[i] == "#":
            while i < self.n and self.s[i] != "\n":
                i += 1
        if i < self.n and self.s[i] == "\r":
            i += 1
        if i < self.n and self.s[i] != "\n":
            raise _UnsupportedError(f"unexpected text at offset {i}")
        return i

    def key(self, i: int, stop: str) -> tuple[tuple[str, ...], int]:
        s, start = self.s, i
        while True:
            i = self.ws(i)
            if i < self.n and s[i] in "\"'":
                i = self.string(i)
            else:
                m = _BARE.match(s, i)
                if not m:
                    raise _UnsupportedError(f"a key expected at offset {i}")
                i = m.end()
            i = self.ws(i)
            if i < self.n and s[i] == ".":
                i += 1
                continue
            break
        if not s.startswith(stop, i):
            raise _UnsupportedError(f"{stop!r} expected at offset {i}")
        parsed = tomllib.loads(f"{s[start:i]} = 0")
        parts: list[str] = []
        node: Any = parsed
        while isinstance(node, dict):
            (name,) = node.keys()
            parts.append(name)
            node = node[name]
        return tuple(parts), i

    def string(self, i: int) -> int:
        s = self.s
        for quote in ('"""', "'''"):
            if s.startswith(quote, i):
                j = i + 3
                while True:
                    k = s.find(quote, j)
                    if k < 0:
                        raise _UnsupportedError("unterminated multi-line string")
                    if quote == '"""':
                        bs = 0
                        while s[k - 1 - bs] == "\\":
                            bs += 1
                        if bs % 2:
                            j = k + 1
                            continue
                    end = k + 3
                    while end < self.n and s[end] == quote[0] and end - k < 5:
                        end += 1
                    return end
        quote = s[i]
        j = i + 1
        while j < self.n and s[j] != quote:
            if s[j] == "\n":
                raise _UnsupportedError("newline in a string")
            j += 2 if (quote == '"' and s[j] == "\\") else 1
        return j + 1

    def value(self, i: int) -> tuple[int, list[tuple[int, int]] | None]:
        s = self.s
        if i >= self.n:
            raise _UnsupportedError("a value expected")
        c = s[i]
        if c in "\"'":
            return self.string(i), None
        if c == "[":
            elements = []
            j = self.ws(i + 1, newlines=True)
            while True:
                if j < self.n and s[j] == "]":
                    return j + 1, elements
                a = j
                j, _ = self.value(j)
                elements.append((a, j))
                j = self.ws(j, newlines=True)
                if j < self.n and s[j] == ",":
                    j = self.ws(j + 1, newlines=True)
                elif j < self.n and s[j] == "]":
                    return j + 1, elements
                else:
                    raise _UnsupportedError(f"',' or ']' expected at offset {j}")
        if c == "{":
            j = self.ws(i + 1)
            while True:
                if j < self.n and s[j] == "}":
                    return j + 1, None
                _, j = self.key(j, "=")
                j, _ = self.value(self.ws(j + 1))
                j = self.ws(j)
                if j < self.n and s[j] == ",":
                    j = self.ws(j + 1)
                elif j < self.n and s[j] == "}":
                    return j + 1, None
                else:
                    raise _UnsupportedError(f"',' or '}}' expected at offset {j}")
        m = _SCALAR.match(s, i)
        if not m:
            raise _UnsupportedError(f"a value expected at offset {i}")
        return m.end(), None

    def statements(self) -> list[_KeyValue | _Header]:
        out: list[_KeyValue | _Header] = []
        table: tuple[str, ...] = ()
        i = 0
        while True:
            i = self.ws(i, newlines=True)
            if i >= self.n:
                return out
            if self.s[i] == "[":
                array = self.s.startswith("[[", i)
                parts, j = self.key(i + (2 if array else 1), "]]" if array else "]")
                end = self.eol(j + (2 if array else 1))
                table = (*parts, "[[]]") if array else parts  # arrays of tables: never edited
                out.append(_Header(table, i, end, array))
                i = end
            else:
                parts, j = self.key(i, "=")
                v0 = self.ws(j + 1)
                v1, elements = self.value(v0)
                end = self.eol(v1)
                out.append(_KeyValue((*table, *parts), i, (v0, v1), end, elements))
                i = end


def edit_block(text: str, block: str, new: dict[str, Any], *, n: int | None, where: str) -> str:
    """``text`` with ``blocks.<block>.<key>`` set for each entry of ``new``.

    An entry is a TOML scalar text (replaces the value), a list of texts (replaces the
    elements of an existing array of that length one by one, keeping its layout and
    comments; else the whole value) or ``(index, text)`` (replaces element ``index`` of an existing
    array of ``n`` values; a scalar is expanded to ``n`` copies first, a missing key to
    ``n`` zeros). Missing keys are added after the table's last key. The result is parsed
    with tomllib and compared with the original: only these keys may differ.

    Raises
    ------
    TomlEditError
        The block cannot be edited safely (no ``[blocks.<block>]`` table for a missing key,
        an array of the wrong length, a construct the scanner does not handle).
    """
    try:
        stmts = _Scanner(text).statements()
    except (_UnsupportedError, tomllib.TOMLDecodeError, ValueError) as exc:
        raise TomlEditError(f"{where}: cannot edit the file safely ({exc})") from None
    table = ("blocks", block)
    header = next((h for h in stmts if isinstance(h, _Header) and h.path == table), None)
    found = {st.path[-1]: st for st in stmts if isinstance(st, _KeyValue) and st.path[:-1] == table}
    inside = [st for st in stmts if isinstance(st, _KeyValue) and st.path[:2] == table]
    old = tomllib.loads(text)
    spec = old["blocks"][block]
    edits: list[tuple[int, int, str]] = []
    added: list[str] = []
    expected_block = dict(spec)
    for key, value in new.items():
        st = found.get(key)
        if isinstance(value, tuple):
            index, elem = value
            current = spec.get(key, 0.0)
            if isinstance(current, list):
                if len(current) != n:
                    raise TomlEditError(
                        f"{where}: blocks.{block}.{key} has {len(current)} values, "
                        f"the arm has {n} joints"
                    )
                assert st is not None
                assert st.elements is not None
                a, b = st.elements[index]
                edits.append((a, b, elem))
                expected = list(current)
                expected[index] = float(elem)
            else:
                expected = [current] * (n or 1)
                expected[index] = float(elem)
                texts = [
                    toml_float(float(v)) if not isinstance(v, bool) else str(v) for v in expected
                ]
                texts[index] = elem
                value = "[" + ", ".join(texts) + "]"
                expected = [float(t) for t in texts]
                if st is not None:
                    edits.append((*st.value, value))
                else:
                    added.append(f"{key} = {value}")
            expected_block[key] = expected
            continue
        expected_block[key] = float(value) if isinstance(value, str) else [float(v) for v in value]
        if (
            st is not None
            and not isinstance(value, str)
            and st.elements is not None
            and len(st.elements) == len(value)
        ):
            # an array of the same length: element by element, keeping its layout
            edits += [(a, b, v) for (a, b), v in zip(st.elements, value, strict=True)]
            continue
        rendered = value if isinstance(value, str) else "[" + ", ".join(value) + "]"
        if st is not None:
            edits.append((*st.value, rendered))
        else:
            added.append(f"{key} = {rendered}")
    if added:
        if header is None:
            raise TomlEditError(
                f"{where}: blocks.{block} has no [blocks.{block}] table to add "
                f"{', '.join(a.split(' =')[0] for a in added)} to"
            )
        last = max((st.line_end for st in inside), default=header.line_end)
        newline = "\r\n" if "\r\n" in text else "\n"
        edits.append((last, last, "".join(newline + a for a in added)))
    out = text
    for a, b, rep in sorted(edits, reverse=True):
        out = out[:a] + rep + out[b:]
    try:
        result = tomllib.loads(out)
    except tomllib.TOMLDecodeError as exc:
        raise TomlEditError(
            f"{where}: cannot edit the file safely (the edit broke it: {exc})"
        ) from None
    expected_doc = dict(old)
    expected_doc["blocks"] = dict(old["blocks"])
    expected_doc["blocks"][block] = expected_block
    if result != expected_doc:
        raise TomlEditError(f"{where}: cannot edit the file safely (the edit changed other values)")
    return out
