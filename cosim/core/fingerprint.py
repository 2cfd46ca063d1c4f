"""What a compiled function calls: the source it depends on, found from its code.

A cached loop or kernel wrapper is valid as long as the code it calls is unchanged, and
nothing else matters to it. That code is found by walking the functions themselves: the
names a jitted function's code reads (``co_names`` of its code and of the code nested in
it) are looked up in its globals and closure; a numba dispatcher (or plain function)
found there contributes its own source text and is walked in turn; a module reached by
name is followed through the attribute names the code reads (``_dk.rnea``); a constant
(a number, a string, a tuple of them, an array: numba freezes globals into the machine
code) contributes its value; a class or an ``@intrinsic`` contributes its module's whole
source (its numba typing and lowering live beside it). numpy, numba, llvmlite, scipy and
the standard library are not followed: numba's cache index already keys on its own
version. So an edit of a function that a kernel does not call, or of a module that only
imports the kernel's, keeps every cached loop.

numba's own disk cache does not do this: a dispatcher's index is keyed by the signature,
the function's bytecode and closure, and a hash of *its own* source file. A kernel whose
callee in another file was edited is loaded stale from disk, and so is every loop
compiled against it. :func:`key_disk_caches` therefore re-keys the disk cache of every
reached dispatcher that calls code of another module by the fingerprint of what it
calls (:class:`_CalleeKeyedCache`); one already compiled in this process from the old
cache is compiled again (loaded from the re-keyed cache when present).

Limitations: mutually recursive jitted functions may see part of each other's callees;
an ``@overload`` registered elsewhere for a plain function a kernel calls is not seen
(the plain function's own source is); a kernel called from Python before any loop or
wrapper reached it (a block's own ``outputs()``) runs what numba's own index held until
then.
"""

from __future__ import annotations

import builtins
import hashlib
import linecache
import sys
import types
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba.core.caching import FunctionCache
from numba.core.dispatcher import Dispatcher
from numba.core.extending import _Intrinsic

#: top-level packages whose code is not followed (numba's cache keys on its own version)
_NOT_FOLLOWED = frozenset(sys.stdlib_module_names) | {"numpy", "numba", "llvmlite", "scipy"}


class Piece(NamedTuple):
    """One piece of code (or a constant) compiled code depends on."""

    module: str  #: the module that defines it
    name: str  #: a function's qualname, ``module.constant`` for a constant, ``*``: the module
    digest: str  #: sha256 of its source (of its value, for a constant), 12 hex digits


class Fingerprint(NamedTuple):
    """The pieces of code a compiled function calls, sorted; ``complete`` is False when one
    has no source file (defined in ``python -c``, a REPL, a notebook): such code cannot be
    told apart from another session's code of the same name, so it is not cached."""

    pieces: tuple[Piece, ...]
    complete: bool

    def stamps(self) -> str:
        """The pieces as comment lines, one per piece, for a generated file."""
        return "\n".join(f"#   {p.module}:{p.name} {p.digest}" for p in self.pieces)

    def files(self) -> set[Path]:
        """The source files of the pieces (those that have one)."""
        found = (_module_file(p.module) for p in self.pieces)
        return {f for f in found if f is not None}


def fingerprint(roots: Iterable[Any]) -> Fingerprint:
    """The code ``roots`` (numba dispatchers, functions, classes, modules; None, a block's
    missing kernel, is skipped) call, transitively; each function is read once per
    process."""
    pieces: set[Piece] = set()
    complete = True
    for root in roots:
        if root is None:
            continue
        reached = _reach(root)
        pieces |= reached.pieces
        complete &= reached.complete
    return Fingerprint(tuple(sorted(pieces)), complete)


def key_disk_caches(roots: Iterable[Any]) -> None:
    """Key numba's disk cache of every dispatcher ``roots`` reach, that calls code of
    another module, by the fingerprint of what it calls (callees first). Call it before
    anything compiles against them."""
    done: set[int] = set()
    recompiled: set[int] = set()

    def visit(obj: Any) -> None:
        if id(obj) in done:
            return
        done.add(id(obj))
        reached = _reach(obj)
        for callee in reached.callees:
            visit(callee)
        if isinstance(obj, Dispatcher) and _key(obj, reached, recompiled):
            recompiled.add(id(obj))

    for root in roots:
        if root is not None:
            visit(root)


# ---------------------------------------------------------------------------- the walk


class _Reached(NamedTuple):
    obj: Any  # kept alive, so that its id stays its own
    pieces: frozenset[Piece]
    complete: bool
    callees: tuple[Any, ...]  # the objects it refers to directly that are walked


_reached: dict[int, _Reached] = {}
_module_digest: dict[str, str | None] = {}


def _reach(obj: Any) -> _Reached:
    hit = _reached.get(id(obj))
    if hit is not None and hit.obj is obj:
        return hit
    # while it is walked, a recursive reference to it adds nothing
    _reached[id(obj)] = _Reached(obj, frozenset(), True, ())
    own, callees = _describe(obj)
    pieces = set(own)
    complete = all(p.digest != "" for p in own)
    for callee in callees:
        sub = _reach(callee)
        pieces |= sub.pieces
        complete &= sub.complete
    result = _Reached(obj, frozenset(pieces), complete, tuple(callees))
    _reached[id(obj)] = result
    return result


def _describe(obj: Any) -> tuple[list[Piece], list[Any]]:
    """``obj``'s own pieces (digest "" when it has no source) and what it refers to."""
    if isinstance(obj, Dispatcher):
        obj = obj.py_func
    if isinstance(obj, types.FunctionType):
        return _describe_function(obj)
    if isinstance(obj, types.ModuleType):
        return [_module_piece(obj.__name__)], []
    if isinstance(obj, _Intrinsic):
        return [_module_piece(obj._defn.__module__)], []
    return [_module_piece(getattr(obj, "__module__", "") or "")], []


def _describe_function(fn: types.FunctionType) -> tuple[list[Piece], list[Any]]:
    source = _function_source(fn)
    digest = "" if source is None else _digest(source)
    pieces = [Piece(fn.__module__, fn.__qualname__, digest)]
    callees: list[Any] = []
    names = _code_names(fn.__code__)
    referenced = [(n, fn.__globals__[n]) for n in sorted(names) if n in fn.__globals__]
    cells = zip(fn.__code__.co_freevars, fn.__closure__ or (), strict=True)
    referenced += [(n, c.cell_contents) for n, c in cells if _filled(c)]
    seen: set[int] = set()
    for name, value in referenced:
        _classify(fn, name, value, names, pieces, callees, seen)
    return pieces, callees


def _classify(
    fn: types.FunctionType,
    name: str,
    value: Any,
    names: set[str],
    pieces: list[Piece],
    callees: list[Any],
    seen: set[int],
) -> None:
    """Add what ``fn``'s reference ``name`` to ``value`` makes it depend on."""
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, types.ModuleType):
        if _followed(value.__name__):
            attributes = vars(value)
            for attr in sorted(names & attributes.keys()):
                _classify(fn, f"{name}.{attr}", attributes[attr], names, pieces, callees, seen)
        return
    constant = _constant_digest(value)
    if constant is not None:
        pieces.append(Piece(fn.__module__, name, constant))
        return
    if value is getattr(builtins, name, None):
        return
    if isinstance(value, Dispatcher):
        module = value.py_func.__module__
    else:
        module = getattr(value, "__module__", None)
        if not isinstance(module, str):  # an instance: its class
            module = type(value).__module__
            value = type(value)
    if _followed(module):
        callees.append(value)


def _function_source(fn: types.FunctionType) -> bytes | None:
    """The source lines of ``fn``, from its first decorator to the end of its last
    statement (the code's own positions: ``inspect.getsource`` tokenises the file anew
    for every function, 10 ms each); None without a source file."""
    code = fn.__code__
    lines = linecache.getlines(code.co_filename)
    if not lines:
        return None
    return "".join(lines[code.co_firstlineno - 1 : _last_line(code)]).encode()


def _last_line(code: types.CodeType) -> int:
    last = max((end for _, end, _, _ in code.co_positions() if end), default=0)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            last = max(last, _last_line(const))
    return max(last, code.co_firstlineno)


def _code_names(code: types.CodeType) -> set[str]:
    """The global and attribute names ``code`` and the code nested in it read."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


def _filled(cell: Any) -> bool:
    try:
        cell.cell_contents  # noqa: B018 (an empty cell raises)
    except ValueError:
        return False
    return True


def _constant_digest(value: Any) -> str | None:
    """The digest of a value numba would freeze into the code, or None for others."""
    if isinstance(value, np.ndarray):
        return _digest(f"{value.dtype}{value.shape}".encode() + value.tobytes())
    if isinstance(value, bool | int | float | complex | str | bytes | np.generic) or (
        value is None
    ):
        return _digest(repr(value).encode())
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        parts = [_constant_digest(v) for v in value]
        if all(p is not None for p in parts):
            return _digest(" ".join(parts).encode())  # type: ignore[arg-type]
    return None


def _followed(module: str) -> bool:
    return module.partition(".")[0] not in _NOT_FOLLOWED and module != ""


def _module_file(module: str) -> Path | None:
    path = getattr(sys.modules.get(module), "__file__", None)
    return Path(path) if path and str(path).endswith(".py") else None


def _module_piece(module: str) -> Piece:
    if module not in _module_digest:
        path = _module_file(module)
        _module_digest[module] = None if path is None else _digest(path.read_bytes())
    return Piece(module, "*", _module_digest[module] or "")


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:12]


# ---------------------------------------------------------------------------- numba's cache


class _CalleeKeyedCache(FunctionCache):  # type: ignore[misc]
    """numba's disk cache of one function, its index keyed also by what it calls."""

    def __init__(self, py_func: Any, callees: str):
        super().__init__(py_func)
        self._callees = callees

    def _index_key(self, sig: Any, codegen: Any) -> Any:
        return (*super()._index_key(sig, codegen), self._callees)


def _key(dispatcher: Any, reached: _Reached, recompiled: set[int]) -> bool:
    """Re-key ``dispatcher``'s disk cache when it calls code of another module; compile
    again what it compiled before from the old cache, or against a callee compiled again.
    Whether it was compiled again."""
    cache = getattr(dispatcher, "_cache", None)
    if type(cache) is not FunctionCache:  # not cached on disk, or keyed already
        return False
    own = dispatcher.py_func.__module__
    if all(p.module == own for p in reached.pieces):  # numba's own stamp covers it
        return False
    dispatcher._cache = _CalleeKeyedCache(
        dispatcher.py_func, _digest(repr(sorted(reached.pieces)).encode())
    )
    stale = sum(dispatcher._cache_hits.values()) > 0 or any(
        id(c) in recompiled for c in reached.callees
    )
    if not (dispatcher.overloads and stale):
        return False
    signatures = list(dispatcher.overloads)
    dispatcher._make_finalizer()()
    dispatcher._reset_overloads()
    for signature in signatures:
        dispatcher.compile(signature)
    return True
