"""Runs whose compiled loop does not depend on their length (cosim.core.loopgen,
compiled.py): a run's packs are a typed list, whose numba type does not carry its length,
so a chain of 37 gains after a chain of 10 calls the loop compiled for the 10 — in the
process (numba's dispatcher holds one signature) and from numba's disk cache in a fresh
one (its cache counters: a hit, no miss) — and equals the product of the gains. Like
blocks inside a subsystem are runs of its segment too: the segment's source does not
depend on how many there are, and a subsystem of many like blocks equals the same blocks
inlined, bit for bit, in both engines."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest
from numba import njit

from cosim.blocks.continuous import Integrator
from cosim.blocks.math import Gain, Sum
from cosim.blocks.sources import Constant, Sine
from cosim.core import compiled
from cosim.core.block import Block, KernelBlock
from cosim.core.diagram import Diagram, Settings
from cosim.core.loopgen import RUN_MIN
from cosim.core.master import Run, simulate
from cosim.errors import SimulationError

ROOT = Path(__file__).resolve().parents[2]
DT = 2.0**-8
TICKS = 32
SETTINGS = Settings(t_end=TICKS * DT, dt=DT)
C = 0.375  # what every Sum subtracts


def gain(j: int) -> float:
    """Gain j of a chain: not 1, so the product grows with the chain."""
    return 1.0 + j / 64


def chain(n: int, end: Block | None = None) -> Diagram:
    """``Constant(1.5) -> Gain(k0) -> ... -> Gain(k{n-1}) -> end``, ``end`` (default: a
    Sum subtracting the constant) a block called alone after the run."""
    d = Diagram(f"chain-{n}", settings=SETTINGS)
    d.add(Constant("c", value=1.5), *(Gain(f"g{j}", k=gain(j)) for j in range(n)))
    d.add(end or Sum("end", signs="+-"))
    d.connect("c.y -> g0.u")
    for j in range(1, n):
        d.connect(f"g{j - 1}.y -> g{j}.u")
    d.connect(f"g{n - 1}.y -> end.u1")
    d.connect("c.y -> end.u2")
    return d


def pairs(n: int) -> Diagram:
    """``sine -> Gain -> Sum(-C) -> Gain -> Sum(-C) ...``: n (Gain, Sum) pairs, a pattern."""
    d = Diagram(f"pairs-{n}", settings=SETTINGS)
    d.add(Sine("s", amplitude=1.0, frequency=3.0), Constant("c", value=C))
    for j in range(n):
        d.add(Gain(f"g{j}", k=gain(j)), Sum(f"s{j}", signs="+-"))
        d.connect(f"g{j}.y -> s{j}.u1")
        d.connect(f"c.y -> s{j}.u2")
        d.connect(f"{'s.y' if j == 0 else f's{j - 1}.y'} -> g{j}.u")
    return d


def the_loop(d: Diagram) -> compiled._Loop:
    """The compiled loop a run of ``d`` calls."""
    run = Run(d, engine="compiled")
    loop = run.loop_fn
    run.close()
    assert isinstance(loop, compiled._Loop)
    return loop


def test_runs_of_any_length_have_one_source() -> None:
    sources = set()
    for n in (RUN_MIN, 10, 37):
        with Run(chain(n), engine="interpreted") as run:
            code, _, path = compiled.compiled_code(run.plan, False, False, set())
        sources.add((code.source, path.name))
        (r,) = code.runs
        assert len(r.members) == n
    assert len(sources) == 1  # one source, one file of the disk cache
    with Run(chain(RUN_MIN - 1), engine="interpreted") as short:  # too short for a run
        assert not compiled.compiled_code(short.plan, False, False, set())[0].runs


@pytest.mark.parametrize("make", [chain, pairs], ids=["run", "pattern"])
def test_another_length_calls_the_loop_compiled_for_the_first(make) -> None:  # type: ignore[no-untyped-def]
    first = simulate(make(10), engine="compiled")
    loop = the_loop(make(37))
    assert loop.fn.signatures  # compiled by the first run...
    second = simulate(make(37), engine="compiled")
    assert len(loop.fn.signatures) == 1  # ...and not again for the second
    assert second.metadata["compile_time_s"] == 0.0
    # each equals the interpreted engine (every block called alone) bit for bit
    for n, r in ((10, first), (37, second)):
        np.testing.assert_array_equal(r.data, simulate(make(n), engine="interpreted").data)


def test_a_chain_equals_the_product_of_its_gains() -> None:
    r = simulate(chain(37), engine="compiled")
    v = 1.5
    for j in range(37):
        v = gain(j) * v  # the Gain kernel's y = k u, in the chain's order
        np.testing.assert_array_equal(r[f"g{j}.y"][:, 0], np.full(TICKS + 1, v))
    assert v > 1.5 * 2**10  # the product of 37 gains of 1 + j/64
    np.testing.assert_array_equal(r["end.y"][:, 0], (0.0 + 1.0 * v) + -1.0 * 1.5)


class LimitP(NamedTuple):
    limit: float


@njit(cache=True)
def _limit_out(t, P, x, u, y, dy):  # type: ignore[no-untyped-def]
    if abs(u.u1[0]) > P.limit:
        raise ValueError("input beyond the limit")
    y.y[0] = u.u1[0]


class Limited(KernelBlock):
    """``y = u1`` (``u2`` unread); its kernel raises once ``|u1|`` passes ``limit``."""

    output_kernel = _limit_out

    def __init__(self, name: str, *, limit: float):
        super().__init__(name)
        self.limit = limit
        self.declare_input("u1", 1)
        self.declare_input("u2", 1)
        self.declare_output("y", 1, feedthrough=True)

    def kernel_params(self, h: float) -> Any:
        return LimitP(self.limit)


@pytest.mark.parametrize("n", [10, 37])
def test_a_block_failing_after_a_run_is_named_whatever_the_runs_length(n: int) -> None:
    """Where a call alone is comes from the loop's data (its source has no literal that
    the run's length would move): the failing block is named in both engines."""
    messages = []
    for engine in ("interpreted", "compiled"):
        with pytest.raises(SimulationError) as info:
            simulate(chain(n, Limited("end", limit=1.0)), engine=engine)
        messages.append(str(info.value))
    assert "block 'end' raised ValueError in outputs" in messages[0]
    assert messages[0] == messages[1]


CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import test_run_lengths as t
from cosim.core.master import simulate
counts = []
for kind, n in json.loads(sys.argv[2]):
    make = {"chain": t.chain, "pairs": t.pairs, "subsystem": t.with_subsystem}[kind]
    simulate(make(n), engine="compiled")
    fn = t.the_loop(make(n)).fn
    counts.append([sum(fn.stats.cache_hits.values()), sum(fn.stats.cache_misses.values())])
print(json.dumps(counts))
"""


def loop_cache_counts(loops: list[tuple[str, int]], cache: Path) -> list[tuple[int, int]]:
    """numba's cache hits and misses of the compiled loop of each ``(kind, n)`` (kind
    :func:`chain`, :func:`pairs` or :func:`with_subsystem`), run one after the other in
    one fresh process with the loop cache ``cache`` (each is a loop of its own)."""
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(Path(__file__).parent), json.dumps(loops)],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return [tuple(c) for c in json.loads(proc.stdout.strip().splitlines()[-1])]


def test_a_fresh_process_loads_the_loop_of_another_length_from_the_disk_cache(
    tmp_path: Path,
) -> None:
    # a chain, a pattern of pairs, and the parent of a subsystem of like blocks (its
    # segments and loop too): compiled in a fresh process (a miss each) ...
    first = loop_cache_counts([("chain", 10), ("pairs", 5), ("subsystem", 6)], tmp_path)
    assert first == [(0, 1), (0, 1), (0, 1)]
    # ... and in another, each of another length (or count of like blocks): a hit each
    second = loop_cache_counts([("chain", 37), ("pairs", 12), ("subsystem", 9)], tmp_path)
    assert second == [(1, 0), (1, 0), (1, 0)]


# ---------------------------------------------------------------------------- subsystems


def inner(n: int) -> Diagram:
    """n gains, then n (Gain, Sum) pairs, then RUN_MIN integrators, chained: a run, a
    pattern and a run of advances inside the subsystem."""
    d = Diagram(f"inner-{n}")
    d.add(Constant("c", value=C))
    d.add(*(Gain(f"g{j}", k=gain(j)) for j in range(n)))
    for j in range(n):
        d.add(Gain(f"pg{j}", k=gain(n - j)), Sum(f"ps{j}", signs="+-"))
    d.add(*(Integrator(f"i{j}") for j in range(RUN_MIN)))
    for j in range(1, n):
        d.connect(f"g{j - 1}.y -> g{j}.u")
    for j in range(n):
        d.connect(f"{'g' if j == 0 else 'ps'}{n - 1 if j == 0 else j - 1}.y -> pg{j}.u")
        d.connect(f"pg{j}.y -> ps{j}.u1")
        d.connect(f"c.y -> ps{j}.u2")
    d.connect(f"ps{n - 1}.y -> i0.u")
    for j in range(1, RUN_MIN):
        d.connect(f"i{j - 1}.y -> i{j}.u")
    return d


def with_subsystem(n: int) -> Diagram:
    """A sine into the subsystem ``sub`` (:func:`inner`), its output through a gain."""
    d = Diagram(f"sub-{n}", settings=SETTINGS)
    d.add(Sine("s", amplitude=1.0, frequency=3.0), Gain("out", k=0.5))
    last = f"i{RUN_MIN - 1}.y"
    d.add_subsystem("sub", inner(n), inputs={"u": "g0.u"}, outputs={"y": last})
    d.connect("s.y -> sub.u")
    d.connect("sub.y -> out.u")
    return d


def inlined(n: int) -> Diagram:
    """:func:`with_subsystem` with the subsystem's blocks written inline."""
    d = Diagram(f"sub-{n}", settings=SETTINGS)
    d.add(Sine("s", amplitude=1.0, frequency=3.0), Gain("out", k=0.5))
    sub = inner(n)
    blocks = list(sub.blocks.values())
    for block in blocks:
        block.name = f"sub__{block.name}"
    d.add(*blocks)
    for c in sub.connections:
        d.connect(f"{c.src.block.name}.{c.src.name} -> {c.dst.block.name}.{c.dst.name}")
    d.connect("s.y -> sub__g0.u")
    d.connect(f"sub__i{RUN_MIN - 1}.y -> out.u")
    return d


def segments(d: Diagram) -> list[compiled.Segment]:
    with Run(d, engine="interpreted") as run:
        return compiled.compiled_code(run.plan, False, False, set())[0].segments


def test_like_blocks_in_a_subsystem_are_runs_of_its_segment() -> None:
    few, many = segments(with_subsystem(6)), segments(with_subsystem(50))
    assert len(many) == 2  # its outputs, its advances
    texts = [compiled._segment_source(g) for g in many]
    assert texts == [compiled._segment_source(g) for g in few]  # one source, any count
    outputs = many[0].source
    calls = [line for line in outputs.splitlines() if line.strip().startswith("out_")]
    assert len(calls) <= 6  # a few calls per block type, for 3 * 50 + 1 + 4 blocks
    assert "enumerate(A[" in outputs  # a run over a typed list of packs
    assert "sub__" not in texts[0]  # no block named
    assert len(many[0].members) == 3 * 50 + 1 + RUN_MIN


def test_a_subsystem_of_many_like_blocks_equals_them_inlined_bit_for_bit() -> None:
    n = 40
    ref = simulate(with_subsystem(n), engine="compiled")
    for make, engine in ((inlined, "compiled"), (with_subsystem, "interpreted"),
                         (inlined, "interpreted")):  # fmt: skip
        r = simulate(make(n), engine=engine)
        assert r.names == ref.names
        np.testing.assert_array_equal(r.data, ref.data, err_msg=f"{make.__name__}, {engine}")
    # the gains' product, computed here, of the sine
    v = ref["s.y"][:, 0]
    for j in range(n):
        v = gain(j) * v
        np.testing.assert_array_equal(ref[f"sub__g{j}.y"][:, 0], v)
    assert np.ptp(ref["out.y"]) > 0.0


def test_live_runs_of_a_chain_interleaved_and_restored_equal_their_runs_alone() -> None:
    """Each run's typed lists hold its own context's packs: two live runs with their own
    gain stepped in turn, one restored on the way, equal the runs made alone."""
    d = chain(37)
    ks = (0.5, 2.0)
    runs = [Run(d, engine="compiled", replace=[Gain("g5", k=k)]) for k in ks]
    for _ in range(3):
        for run in runs:
            run.step(5)
    snap = runs[0].save_state()
    runs[0].step(7)
    runs[1].step(3)
    runs[0].restore(snap)
    for run in runs:
        run.step()
    for run, k in zip(runs, ks, strict=True):
        with Run(chain(37), engine="compiled", replace=[Gain("g5", k=k)]) as alone:
            expected = alone.step().results().data
        with run:
            np.testing.assert_array_equal(run.results().data, expected)
        v = 1.5
        for j in range(37):
            v = (k if j == 5 else gain(j)) * v
        np.testing.assert_array_equal(run.results()["g36.y"][:, 0], np.full(TICKS + 1, v))


@pytest.mark.parametrize(
    ("make", "prefix", "output"),
    [(chain, "", "end.y"), (pairs, "", "s{last}.y"), (with_subsystem, "sub__", "out.y")],
    ids=["run", "pattern", "subsystem"],
)
def test_a_batch_of_a_loop_with_runs_equals_its_single_runs(make, prefix, output) -> None:  # type: ignore[no-untyped-def]
    """The batch function generates its loop without runs or segments (every call alone,
    its member's rows), the single compiled run's loop has a run (a pattern, a segment
    with runs) of five gains: the two code paths give the same numbers, bit for bit, for
    every member's gains; a member taken out half way continues in the loop with runs to
    the same numbers."""
    from cosim.core.batch import Batch

    n = RUN_MIN + 1  # the fewest like calls that make a run, and a gain more: each
    # block the batch loop calls alone costs compile time
    code = the_loop(make(n)).code
    assert code.runs or any(len(part.members) > 1 for g in code.segments for part in g.parts)
    g = [f"{prefix}g{j}" for j in (3, 0, n - 1)]
    members = [{}, {g[0]: -0.5}, {g[1]: 2.0, g[2]: 0.25}]  # gains other than gain(j)
    variants = [{name: Gain(name, k=k) for name, k in m.items()} for m in members]
    with Batch(make(n), variants, parallel=False) as batch:
        batch.step(TICKS // 2)
        taken = batch.member(2, engine="compiled")  # continued alone, in a loop with runs
        res = batch.step().results()
    with taken:
        out = taken.step().results().data
    assert res.complete == [True] * len(members)
    for b, m in enumerate(members):
        d = make(n)
        for name, k in m.items():
            d.replace(Gain(name, k=k))
        alone = simulate(d, engine="compiled")
        assert np.array_equal(res[b].data, alone.data), f"member {b}"
    np.testing.assert_array_equal(out, alone.data)  # member 2 (the last) taken out
    # the gains took effect: the output differs between the members
    y = res.signal(output.format(last=n - 1))
    assert not np.array_equal(y[0], y[1])
    assert not np.array_equal(y[0], y[2])
