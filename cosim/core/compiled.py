"""The two engines' loop functions, made from one generated source (:mod:`cosim.core.loopgen`).

**Compiled**: the source is written to ``$COSIM_CACHE_DIR/loops`` (default
``~/.cache/cosim/loops``; :mod:`cosim.core.cache` keeps it within its size cap) under a
name that hashes it, imported, and compiled by numba with ``cache=True``, so a diagram
structure compiles once per machine. The source carries the fingerprint of exactly the
code it calls (:mod:`cosim.core.fingerprint`): the source text of its kernels, of the
jitted functions they call in any module, cosim's or the user's, transitively, of the
master's helpers, and the constants they read. Editing a function no kernel calls keeps
every cached loop; editing one that a kernel calls makes a new loop, and numba's own
cache of every dispatcher calling it is keyed by it too (numba's index checks only the
dispatcher's own file). A loop calling code without a source file (defined in ``python
-c``, a REPL, a notebook) cannot be fingerprinted and is compiled without the disk
cache. The generated body calls only cached numba functions and scalar code (no numpy
slicing, which numba compiles anew for every loop), so compiling a loop costs type
inference and linking, not seconds of array-expression compilation.

**Interpreted**: the same source executed by CPython, each kernel called through its
compiled entry point for the very arrays of the run (a wrapper per kernel, generated and
cached like the loops, keyed by the same fingerprint of its kernel).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import importlib.util
import os
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core import _tick, cache, ports, warm
from cosim.core.argpack import KernelArgs
from cosim.core.block import entry_point
from cosim.core.diagram import Plan
from cosim.core.fingerprint import Fingerprint, fingerprint, key_disk_caches
from cosim.core.loopgen import CONSTANTS, FIELDS, LoopCode, Run, Segment, loop_source

_loaded: dict[str, Any] = {}  # loops (a _Loop: its dispatcher is .fn)
_HELPERS = ("check_record", "copy_into", "fill_slopes", "loop_start", "loop_next")


def cache_dir() -> Path:
    """Where generated loops (and numba's cache of them) are kept
    (:func:`cosim.core.cache.loops_dir`)."""
    return cache.writable_loops_dir()


# ---------------------------------------------------------------------------- fingerprints


def loop_fingerprint(code: LoopCode) -> Fingerprint:
    """What the compiled loop of ``code`` calls: its kernels, the master's helpers and the
    port tuples' module, transitively (:mod:`cosim.core.fingerprint`)."""
    return fingerprint(_loop_roots(code))


def _loop_roots(code: LoopCode) -> list[Any]:
    kernels = [k.kernel for k in code.kernel_names.values()]
    kernels += [k.kernel for g in code.segments for k in g.kernels.values()]
    return [*kernels, *(getattr(_tick, name) for name in _HELPERS), ports, KernelArgs]


# ---------------------------------------------------------------------------- compiled


def _import_generated(path: Path, text: str, name: str) -> Any:
    """Write ``text`` to ``path`` unless it already holds it (atomically: concurrent runs
    never import half a file), stamp its cache entry used and import it as module
    ``name``. Writing a new entry evicts the least recently used ones beyond the cache's
    size cap (:mod:`cosim.core.cache`)."""
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
        cache.mark_used(path)
        cache.evict(path.parent, keep=[*_stems, path.stem])
    else:
        cache.mark_used(path)
    _stems.add(path.stem)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


#: the cache entries this process loaded (never evicted by it)
_stems: set[str] = set()


def cacheable(code: LoopCode) -> bool:
    """Whether all the code the loop calls has source files to fingerprint: a loop calling
    a kernel defined without one (``python -c``, a REPL, a notebook) is compiled without
    numba's disk cache, which would replay another session's kernel of the same name."""
    return loop_fingerprint(code).complete


def _segment_roots(segment: Segment) -> list[Any]:
    return [*(k.kernel for k in segment.kernels.values()), ports, KernelArgs]


def _segment_source(segment: Segment) -> str:
    """The module of a subsystem's segment function: its kernels, the fingerprint of what
    they call, and the function; nothing of the blocks' names or values."""
    print_ = fingerprint(_segment_roots(segment))
    imports = []
    for name, k in segment.kernels.items():
        module, qualname = k.ref.split(":")
        imports.append(f"from {module} import {qualname} as {name}")
    return (
        '"""Generated by cosim.core.compiled: the segment of a subsystem; do not edit."""\n'
        "# the code it calls, by source:\n"
        f"{print_.stamps()}\n"
        "from numba import njit\n"
        + "\n".join(imports)
        + f"\n\nS_NODE = {CONSTANTS['S_NODE']}\n\n\n"
        + f"@njit(cache={print_.complete})\n"
        + segment.source
    )


def _segment_module(segment: Segment) -> tuple[str, str, Path]:
    """``(module name, text, path)`` of ``segment``'s module, named by the hash of its text
    (so one per structure, whatever the diagram)."""
    text = _segment_source(segment)
    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    return f"cosim_seg_{digest}", text, cache_dir() / f"seg_{digest}.py"


def _compiled_source(code: LoopCode, n_blocks: int) -> str:
    used = [h for h in _HELPERS if f"{h}(" in code.source]
    imports = [f"from cosim.core._tick import {', '.join(used)}"] if used else []
    for name, k in code.kernel_names.items():
        module, qualname = k.ref.split(":")
        imports.append(f"from {module} import {qualname} as {name}")
    if code.segments:  # imported (by compiled_loop) before this module
        imports.append("import sys as _sys")
    for segment in code.segments:
        imports.append(f"{segment.name} = _sys.modules[{_segment_module(segment)[0]!r}].segment")
    print_ = loop_fingerprint(code)
    # nogil: a batch computes its members with this loop in threads, side by side (a loop
    # that yields to Python blocks is a generator, and never in a batch)
    options = f"cache={print_.complete}" + ("" if code.yields else ", nogil=True")
    body = code.source.replace("def run(", f"@njit({options})\ndef run(", 1)
    return (
        '"""Generated by cosim.core.compiled; do not edit."""\n'
        "# the code this loop calls, by source (numba would not notice a changed callee):\n"
        f"{print_.stamps()}\n"
        "from numba import njit\nfrom numpy import int64\n"
        + "\n".join(imports)
        + "\n\n"
        + "".join(f"{name} = {value}\n" for name, value in CONSTANTS.items())
        + "\n\n"
        + body
    )


def _key(jacobi: bool, slopes: bool, python_blocks: set[int], plan: Plan) -> str:
    names = sorted(b.name for b in plan.order if id(b) in python_blocks)
    return f"{jacobi}/{slopes}/{','.join(names)}"


def _signatures(plan: Plan, python_blocks: set[int]) -> tuple[tuple[int, Any], ...]:
    """``(block id, the numba types of its run arguments)`` of every kernel block (the
    blocks of a run share them; a block not yet bound has its placeholders' types)."""
    import numba

    from cosim.core.block import KernelBlock

    out = []
    for block in plan.order:
        if isinstance(block, KernelBlock) and id(block) not in python_blocks:
            try:
                types_ = tuple(numba.typeof(a) for a in block.kernel_arguments())
            except (TypeError, ValueError):  # not a numba type: never in a run
                continue
            out.append((id(block), types_))
    return tuple(out)


def compiled_code(
    plan: Plan, jacobi: bool, slopes: bool, python_blocks: set[int]
) -> tuple[LoopCode, str, Path]:
    """The generated loop for ``plan``: its code, full module source and cache path
    (generated once per plan and engine configuration)."""
    signatures = _signatures(plan, python_blocks)
    key = "compiled/" + _key(jacobi, slopes, python_blocks, plan) + f"/{hash(signatures)}"
    if key not in plan.memo:
        code = loop_source(
            plan,
            compiled=True,
            jacobi=jacobi,
            slopes=slopes,
            python_blocks=python_blocks,
            signatures=dict(signatures),
        )
        text = _compiled_source(code, len(plan.order))
        digest = hashlib.sha256(text.encode()).hexdigest()[:20]
        plan.memo[key] = (code, text, cache_dir() / f"loop_{digest}.py")
    return plan.memo[key]  # type: ignore[no-any-return]


def _marker(path: Path) -> Path:
    # written after a successful compilation; numba's own cache may live elsewhere
    # (NUMBA_CACHE_DIR), so its files are not looked for
    return path.with_suffix(".compiled")


def is_cached(plan: Plan, jacobi: bool, slopes: bool, python_blocks: set[int]) -> bool:
    """Whether this loop was compiled before (on this machine)."""
    _, _, path = compiled_code(plan, jacobi, slopes, python_blocks)
    return path.stem in _loaded or _marker(path).exists()


def compiled_loop(
    plan: Plan, jacobi: bool, slopes: bool, python_blocks: set[int]
) -> tuple[Callable[..., Any], LoopCode]:
    """The compiled loop (generated, written and imported on first use) and its code."""
    code, text, path = compiled_code(plan, jacobi, slopes, python_blocks)
    loaded = _loaded.get(path.stem)
    if loaded is None:
        for segment in code.segments:
            name, seg_text, seg_path = _segment_module(segment)
            if name not in sys.modules:
                key_disk_caches(_segment_roots(segment))
                _import_generated(seg_path, seg_text, name)
        key_disk_caches(_loop_roots(code))
        module = _import_generated(path, text, f"cosim_loop_{path.stem}")
        loaded = _Loop(module.run, path, code, cacheable(code))
        _loaded[path.stem] = loaded
    # a run's own caller (its packs), the loop's dispatcher shared
    return _Loop(loaded.fn, path, code, cacheable(code)), code


#: the loop's arguments before the blocks' (the master's own)
_MASTER_ARGS = 16


class _Loop:
    """Calls the compiled loop with the master's arguments: the master passes every kernel
    block's ``(P, x, u, du, y, dy)``; the loop takes those its kernels use and, for each
    run and segment, its members' argument packs in typed lists (:func:`_run_packs`; made
    again only when the master passes other arrays: a new run, a restored context), and
    where each call is (``RB``, ``SB``, ``NB``). After the first call (the compilation)
    it leaves the marker file of :func:`is_cached`."""

    def __init__(self, fn: Callable[..., Any], path: Path, code: LoopCode, cached: bool = True):
        # a loop numba does not cache leaves no marker: it is compiled again next time
        self.fn, self.path, self.code = fn, path, code
        self.marked = not cached or _marker(path).exists()
        #: seconds the calls so far spent compiling (or loading from numba's cache) the
        #: loop, before running it: the master reports them apart from the run
        self.compile_seconds = 0.0
        #: per run, where each member's call is (``st[S_NODE]``)
        self.bases = tuple(_run_nodes(r) for r in code.runs)
        #: per segment, per part, where each of its calls is
        self.segment_nodes = tuple(tuple(map(_run_nodes, g.parts)) for g in code.segments)
        #: where the loop's calls alone are (a loop with runs or segments)
        self.places = np.array(code.places or (), dtype=np.int64)
        self._flat: tuple[Any, ...] = ()
        self._runs: dict[str, Any] = {}

    def arguments(self, flat: tuple[Any, ...]) -> tuple[Any, ...]:
        """The loop's block arguments from the master's flat ``(P, x, u, du, y, dy)``s."""
        code, n = self.code, len(FIELDS)
        if (code.runs or code.segments or code.packs) and (
            len(flat) != len(self._flat)
            or any(a is not b for a, b in zip(flat, self._flat, strict=True))
        ):
            self._runs = {r.name: _run_packs(r, flat) for r in code.runs}
            self._runs.update({g.arg: _segment_packs(g, flat) for g in code.segments})
            for b, (kernel, kind) in _pack_makers(code).items():
                make = _wrapper_module(kernel, kind).make
                self._runs[f"A_{code.kernel_blocks[b].name}"] = make(*flat[b * n : b * n + n])
            self._flat = flat
        out = [
            flat[a[0] * n + a[1]] if isinstance(a, tuple) else self._runs[a] for a in code.arguments
        ]
        if code.runs:
            out.append(self.bases)
        if code.segments:
            out.append(self.segment_nodes)
        if code.places is not None:
            out.append(self.places)
        return tuple(out)

    def through(self, entry: Any) -> _Loop:
        """This loop called through ``entry`` (numba's entry point of its dispatcher for
        the run's types: no type dispatch per call) instead of the dispatcher."""
        other = copy.copy(self)
        other.fn, other.marked = entry, True
        return other

    def loop_arguments(self, call: tuple[Any, ...]) -> tuple[Any, ...]:
        """What the loop itself is called with, for the master's arguments ``call``."""
        return (*call[:_MASTER_ARGS], *self.arguments(call[_MASTER_ARGS:]))

    def copy(self) -> _Loop:
        """Another caller of the same loop, with argument packs of its own (a batch's
        member: the packs are remade only when the arrays passed change)."""
        other = copy.copy(self)
        other._flat, other._runs = (), {}
        return other

    @property
    def compiled(self) -> bool:
        """Whether the loop's dispatcher has compiled (or loaded) a version."""
        return bool(getattr(self.fn, "signatures", True))

    def compile(self, args: tuple[Any, ...]) -> None:
        """Compile the loop (or load it from numba's cache) for the types of the master's
        arguments ``args``, timed in :attr:`compile_seconds`. A loop compiled for the
        first time on this machine first has its kernels compiled on every core
        (:func:`cosim.core.warm.compile_all`: the loop's own compilation then links
        them). A failure is left to the call, which reports it (or repairs a broken
        cache entry)."""
        inner = self.loop_arguments(args)
        start = time.perf_counter()
        with contextlib.suppress(Exception):
            if not self.marked:
                warm.compile_all(kernel_jobs(self.code))
            self.fn.compile(tuple(self.fn.typeof_pyval(a) for a in inner))
        self.compile_seconds += time.perf_counter() - start

    def __call__(self, *args: Any) -> Any:
        if not self.compiled:  # first call in this process: compile
            self.compile(args)
        inner = self.loop_arguments(args)

        def call() -> Any:
            return self.fn(*inner)

        if self.marked:  # compiled before: the first call loads it, which may need a repair
            out = cache.repairing(call, f"the compiled loop {self.path.stem}")
        else:
            out = call()
        if not self.marked:
            _marker(self.path).touch()
            self.marked = True
        return out


def _pack_makers(code: LoopCode) -> dict[int, tuple[Any, str]]:
    """``{kernel block: (kernel, kind)}`` for each pack a yielding loop takes
    (:attr:`LoopCode.packs`): the pack is made by the constructor beside the wrapper of
    the block's first kernel, as the interpreted engine makes it."""
    makers: dict[int, tuple[Any, str]] = {}
    for k in code.kernel_names.values():
        if k.block in code.packs:
            makers.setdefault(k.block, (k.kernel, k.kind))
    return makers


def _run_packs(run: Run, flat: tuple[Any, ...]) -> Any:
    """The argument packs of ``run``'s members as its loop reads them (:class:`Run`): a
    call alone its pack, a run a typed list of packs, a pattern a tuple of one typed list
    per group; each pack made by the compiled, cached constructor beside its group's
    kernel's wrapper, each list by the cached helpers of :func:`_lists_module`."""
    n = len(FIELDS)
    args = [flat[b * n : b * n + n] for b in run.members]
    if run.period == 0:
        kernel, kind = run.makers[0]
        return _wrapper_module(kernel, kind).make(*args[0])
    lists = []
    for (kernel, kind), group in zip(run.makers, run.groups(args), strict=True):
        make = _wrapper_module(kernel, kind).make
        lists.append(_typed_list(kernel, [make(*a) for a in group]))
    return lists[0] if run.period == 1 else tuple(lists)


def _typed_list(kernel: Any, packs: list[Any]) -> Any:
    """A ``numba.typed.List`` of ``packs`` (one type), made by the helpers cached beside
    ``kernel``'s wrapper: a list's type does not carry its length, so one compilation of
    a loop serves runs of any length."""
    helpers = _lists_module(kernel)
    out = helpers.listed(packs[0])
    for pack in packs[1:]:
        helpers.extend(out, pack)
    return out


def _segment_packs(segment: Segment, flat: tuple[Any, ...]) -> tuple[Any, ...]:
    """The tuple of ``segment``'s parts' packs (:func:`_run_packs`)."""
    return tuple(_run_packs(part, flat) for part in segment.parts)


def _run_nodes(run: Run) -> Any:
    """Where each of ``run``'s calls is (``st[S_NODE]``), as its loop reads it: a call
    alone an int64, a run an int64 array, a pattern per group an int64 array
    (repetition, call)."""
    nodes = np.array(run.nodes, dtype=np.int64)
    if run.period == 0:
        return nodes[0]
    if run.period == 1:
        return nodes
    per = nodes.reshape(-1, sum(run.counts))
    firsts = np.cumsum((0, *run.counts))
    return tuple(np.ascontiguousarray(per[:, firsts[i] : firsts[i + 1]]) for i in range(run.period))


# ---------------------------------------------------------------------------- interpreted


def interpreted_code(plan: Plan, jacobi: bool, slopes: bool, python_blocks: set[int]) -> Any:
    """``(code object, LoopCode)`` of the interpreted loop (compiled by CPython once per plan)."""
    key = "interpreted/" + _key(jacobi, slopes, python_blocks, plan)
    if key not in plan.memo:
        code = loop_source(
            plan, compiled=False, jacobi=jacobi, slopes=slopes, python_blocks=python_blocks
        )
        module = compile(code.source, f"<cosim loop of {len(plan.order)} blocks>", "exec")
        fn_code = next(c for c in module.co_consts if isinstance(c, types.CodeType))
        plan.memo[key] = (fn_code, code)
    return plan.memo[key]


_WRAPPER_CALLS = {
    "out": ("t, A", "t, A.P, A.x, A.u, A.y, A.dy"),
    "state_out": ("t, A", "t, A.P, A.x, A.u, A.y, A.dy"),
    "adv": ("t, h, A", "t, h, A.P, A.x, A.u, A.du"),
    "grp": ("t, A, g", "t, A.P, A.x, A.u, A.y, A.dy, g"),
}


def kernel_wrapper(kernel: Any, kind: str) -> Callable[..., Any]:
    """The compiled ``call(t, A)`` (``call(t, h, A)`` for an advance kernel, ``call(t, A,
    g)`` for a group kernel) that calls ``kernel`` with the fields of the argument pack
    ``A`` (:class:`~cosim.core.argpack.KernelArgs`): generated once per kernel into
    ``$COSIM_CACHE_DIR/loops`` and cached by numba like the loops (keyed by the sources
    the kernel's module imports; not cached when that module has no source file)."""
    return _wrapper_module(kernel, kind).call  # type: ignore[no-any-return]


def kernel_pack(kernel: Any, kind: str, arguments: tuple[Any, ...]) -> Any:
    """The argument pack of a block's ``arguments`` ``(P, x, u, du, y, dy)``, made by the
    constructor compiled beside ``kernel``'s wrapper. (numba's own StructRef constructor
    is compiled anew in every process for every combination of field types, 0.3-0.8 s
    each; beside the wrapper it is cached with the kernel's module closure, so a type
    that only a test module or a notebook defines never enters a cache index another
    process reads.)"""
    return _wrapper_module(kernel, kind).make(*arguments)


_modules: dict[str, Any] = {}


def _lists_module(kernel: Any) -> Any:
    """The module of ``listed(A)`` (a new typed list holding pack ``A``) and ``extend(L,
    A)`` for the packs of ``kernel``'s blocks (the compiled loop's runs): generated once
    per kernel beside its wrappers (a ``wrap_*`` entry of the cache) and cached by numba
    under the same fingerprint, so that only the kernel's own types enter its index."""

    def text(module: str, qualname: str, stamps: str, cached: bool) -> str:
        return (
            f'"""Generated by cosim.core.compiled: typed lists of the argument packs of '
            f'{module}.{qualname}\'s blocks (the compiled loop\'s runs)."""\n'
            f"# the code it calls, by source:\n{stamps}\n"
            "from numba import njit\n"
            "from numba.typed.listobject import new_list\n\n\n"
            f"@njit(cache={cached})\ndef listed(A):\n"
            "    out = new_list(A)  # a list of A's type\n"
            "    out.append(A)\n"
            "    return out\n\n\n"
            f"@njit(cache={cached})\ndef extend(out, A):\n"
            "    out.append(A)\n"
        )

    return _kernel_module(kernel, "lists", text)


def _wrapper_module(kernel: Any, kind: str) -> Any:
    params, call = _WRAPPER_CALLS[kind]

    def text(module: str, qualname: str, stamps: str, cached: bool) -> str:
        return (
            f'"""Generated by cosim.core.compiled: {kind} wrapper of {module}.{qualname}."""\n'
            f"# the code it calls, by source:\n{stamps}\n"
            "from numba import njit\n"
            "from cosim.core.argpack import KernelArgs\n"
            f"from {module} import {qualname} as kernel\n\n\n"
            f"@njit(cache={cached})\ndef call({params}):\n    kernel({call})\n\n\n"
            f"@njit(cache={cached})\ndef make(P, x, u, du, y, dy):\n"
            "    return KernelArgs(P, x, u, du, y, dy)\n"
        )

    return _kernel_module(kernel, kind, text)


def _kernel_module(kernel: Any, what: str, text: Callable[[str, str, str, bool], str]) -> Any:
    """The generated module ``what`` of ``kernel`` (once per process): ``text(module,
    qualname, stamps, cached)`` its source, keyed by the fingerprint of the kernel and the
    packs (cached by numba unless that is incomplete), a ``wrap_*`` entry of the cache."""
    py = getattr(kernel, "py_func", None)
    if py is None:
        raise TypeError(f"kernel {kernel!r} is not a numba @njit function")
    module, qualname = py.__module__, py.__qualname__
    key = f"{module}:{qualname}:{what}"
    mod = _modules.get(key)
    if mod is not None:
        return mod
    roots = [kernel, KernelArgs]
    print_ = fingerprint(roots)
    key_disk_caches(roots)
    source = text(module, qualname, print_.stamps(), print_.complete)
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    mod = _import_generated(cache_dir() / f"wrap_{digest}.py", source, f"cosim_wrap_{digest}")
    _modules[key] = mod
    return mod


def kernel_calls(code: LoopCode) -> list[tuple[str, Any, str, Any, tuple[Any, ...]]]:
    """``(local name, block, phase, kernel, arguments)`` of every kernel ``code`` calls
    (its segments' too), with the run's bound arguments (``t`` and ``h`` as 0.0, a group
    index as int64 0)."""
    calls = []
    named = [*code.kernel_names.items(), *(n for g in code.segments for n in g.kernels.items())]
    for name, k in named:
        block, kernel, prefix = code.kernel_blocks[k.block], k.kernel, k.kind
        P, x, u, du, y, dy = block.kernel_arguments()
        if prefix == "adv":
            args: tuple[Any, ...] = (0.0, 0.0, P, x, u, du)
        elif prefix == "grp":
            args = (0.0, P, x, u, y, dy, np.int64(0))
        else:
            args = (0.0, P, x, u, y, dy)
        calls.append((name, block, "advance" if prefix == "adv" else "outputs", kernel, args))
    return calls


def compile_kernel(kernel: Any, args: tuple[Any, ...]) -> None:
    """Compile ``kernel`` for the types of ``args`` (raises what numba raises; nothing to
    do for a plain function, as under NUMBA_DISABLE_JIT)."""
    if hasattr(kernel, "compile"):
        import numba

        kernel.compile(tuple(numba.typeof(a) for a in args))


def kernel_jobs(code: LoopCode) -> list[warm.Job]:
    """The compilations of the kernels ``code`` calls, for the types of their blocks'
    bound arguments, as jobs :func:`cosim.core.warm.compile_all` may spread over
    processes (the compiled loop then links what they compiled)."""
    import numba

    def job(what: str, fn: Any, sig: tuple[Any, ...]) -> warm.Job:
        return warm.Job(what, lambda: fn.compile(sig), (fn,), ((fn, sig),))

    jobs, seen = [], set()
    for _, block, phase, kernel, args in kernel_calls(code):
        if not hasattr(kernel, "compile"):
            continue
        sig = tuple(numba.typeof(a) for a in args)
        if (kernel, sig) in seen:
            continue
        seen.add((kernel, sig))
        jobs.append(job(f"{phase} of {block.name}", kernel, sig))
    for b, (kernel, kind) in _pack_makers(code).items():  # a yielding loop's packs
        block = code.kernel_blocks[b]
        sig = tuple(numba.typeof(a) for a in block.kernel_arguments())
        jobs.append(
            job(f"the argument pack of {block.name}", _wrapper_module(kernel, kind).make, sig)
        )
    return jobs


def interpreted_loop(
    plan: Plan,
    jacobi: bool,
    slopes: bool,
    python_blocks: set[int],
    helper_args: dict[str, tuple[Any, ...]],
    sites: list[Callable[..., None]],
    master: Any,
) -> tuple[Callable[..., Any], LoopCode]:
    """:func:`_interpreted_loop`, repairing a kernel wrapper's broken cache entry on the
    way (:func:`cosim.core.cache.repairing`)."""
    return cache.repairing(
        lambda: _interpreted_loop(plan, jacobi, slopes, python_blocks, helper_args, sites, master),
        "the interpreted engine's kernel wrappers",
    )


def _interpreted_loop(
    plan: Plan,
    jacobi: bool,
    slopes: bool,
    python_blocks: set[int],
    helper_args: dict[str, tuple[Any, ...]],
    sites: list[Callable[..., None]],
    master: Any,
) -> tuple[Callable[..., Any], LoopCode]:
    """The interpreted loop bound to this run's callables: every kernel by its wrapper's
    compiled entry point for the block's argument pack (``A_i``), the record by
    ``check_record_packed`` with ``master`` (a MasterArgs), the other helpers by their
    entry points for ``helper_args`` (example arguments of the run's types), every site by
    its callable."""
    fn_code, code = interpreted_code(plan, jacobi, slopes, python_blocks)
    key_disk_caches([getattr(_tick, name) for name in _HELPERS])
    warm.compile_all(_interpreted_jobs(code, helper_args, master))
    g: dict[str, Any] = {"__builtins__": __builtins__, "int64": np.int64}
    for name in _HELPERS:
        fn = getattr(_tick, name)
        g[name] = entry_point(fn, helper_args[name]) if name in helper_args else fn
    g["MA"] = master
    g["check_record_packed"] = entry_point(_tick.check_record_packed, (master, 0, True, 0))
    g.update(CONSTANTS)
    packs: dict[int, Any] = {}
    for name, k in code.kernel_names.items():
        i, kernel, prefix = k.block, k.kernel, k.kind
        block = code.kernel_blocks[i]
        if i not in packs:  # one pack per block, made beside its first kernel's wrapper
            packs[i] = kernel_pack(kernel, prefix, block.kernel_arguments())
            g[f"A_{block.name}"] = packs[i]
            if block.reports_failures:
                g[f"status_{block.name}"] = block.kernel_arguments()[0].status
        A = packs[i]
        if prefix == "adv":
            args: tuple[Any, ...] = (0.0, 0.0, A)
        elif prefix == "grp":
            args = (0.0, A, np.int64(0))
        else:
            args = (0.0, A)
        g[name] = entry_point(kernel_wrapper(kernel, prefix), args)
    for i, fn in enumerate(sites):
        g[f"site_{i}"] = fn
    return types.FunctionType(fn_code, g, "run"), code


def _interpreted_jobs(
    code: LoopCode, helper_args: dict[str, tuple[Any, ...]], master: Any
) -> list[warm.Job]:
    """The compilations :func:`_interpreted_loop` makes, as jobs that
    :func:`cosim.core.warm.compile_all` may spread over processes: every kernel block's
    pack constructor and every kernel's wrapper, for the types of the block's arguments
    (a pack's type is known without making it), and the master's helpers."""
    import numba

    from cosim.core.argpack import KernelArgsType

    def job(name: str, fn: Any, args: tuple[Any, ...]) -> warm.Job:
        sig = tuple(a if isinstance(a, numba.types.Type) else numba.typeof(a) for a in args)
        return warm.Job(name, lambda: fn.compile(sig), (fn,), ((fn, sig),))

    jobs = [job(name, getattr(_tick, name), args) for name, args in helper_args.items()]
    jobs.append(job("check_record_packed", _tick.check_record_packed, (master, 0, True, 0)))
    packs: dict[int, Any] = {}
    for k in code.kernel_names.values():
        block = code.kernel_blocks[k.block]
        arguments = block.kernel_arguments()
        if k.block not in packs:  # made beside the block's first kernel's wrapper
            make = _wrapper_module(k.kernel, k.kind).make
            jobs.append(job(f"the argument pack of {block.name}", make, arguments))
            fields = zip(FIELDS, map(numba.typeof, arguments), strict=True)
            packs[k.block] = KernelArgsType(list(fields))
        A, call = packs[k.block], kernel_wrapper(k.kernel, k.kind)
        args = {"adv": (0.0, 0.0, A), "grp": (0.0, A, np.int64(0))}.get(k.kind, (0.0, A))
        jobs.append(job(f"{k.kind} of {block.name}", call, args))
    return jobs


# ---------------------------------------------------------------------------- batches


def _leaves(value: Any) -> list[Any]:
    """The array/number leaves of a (nested) parameter tuple, depth first (a batch's
    stacked ``P``: its checkpoints copy the arrays among them)."""
    if isinstance(value, tuple):
        out: list[Any] = []
        for v in value:
            out.extend(_leaves(v))
        return out
    return [value]
