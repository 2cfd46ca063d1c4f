"""A subsystem compiled as a segment of its own (cosim.core.loopgen, compiled.py): the
compiled loop calls a subsystem's blocks through a function whose source names no block,
no value and no wiring, cached by numba apart from the loop. Changing the parent keeps
the segment: a fresh process loads it from numba's cache (counted by a hook on numba's
``Dispatcher.compile``, as benchmarks/first_run.py does) while it compiles the new loop.
The segment gives the same results as the blocks inlined, bit for bit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from cosim.blocks.math import Gain, Sum
from cosim.blocks.pid import PID
from cosim.blocks.servo import ServoPlant
from cosim.blocks.sources import Constant, Sine
from cosim.core import compiled
from cosim.core.diagram import Diagram, Settings
from cosim.core.master import Run, simulate

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = Settings(t_end=0.25, dt=2.0**-10)


def axis(kp: float) -> Diagram:
    """servo_step's loop without its reference: a PID, a bench servo and a load."""
    d = Diagram("axis")
    d.add(
        PID("pid", kp=kp, ki=6248.50, kd=57.2196, tf=0.00169165),
        ServoPlant(
            "servo",
            mode="bench",
            gear_ratio=101.0,
            rotor_inertia=1.0e-4,
            motor_viscous=1.0e-4,
            torque_constant=0.11,
        ),
        Constant("load", value=0.0),
    )
    for c in ("servo.theta -> pid.meas", "pid.u -> servo.u", "load.y -> servo.tau_load"):
        d.connect(c)
    return d


def parent(kind: str) -> Diagram:
    """``a``: a sine into the axis, its angle through a gain. ``b``: another parent (a
    sum of two sines, two axes of other gains, a gain on each)."""
    d = Diagram(f"parent-{kind}", settings=SETTINGS)
    if kind == "a":
        d.add(Sine("ref", amplitude=0.1, frequency=2.0), Gain("g", k=2.0))
        d.add_subsystem("x", axis(1691.24), inputs={"ref": "pid.ref"}, outputs={"q": "servo.theta"})
        d.connect("ref.y -> x.ref")
        d.connect("x.q -> g.u")
        return d
    d.add(Sine("s1", amplitude=0.1, frequency=2.0), Sine("s2", amplitude=0.05, frequency=5.0))
    d.add(Sum("ref", signs="++"))
    for name, kp in (("x", 1200.0), ("y", 1800.0)):
        d.add_subsystem(name, axis(kp), inputs={"ref": "pid.ref"}, outputs={"q": "servo.theta"})
        d.add(Gain(f"g{name}", k=3.0))
        d.connect(f"ref.y -> {name}.ref")
        d.connect(f"{name}.q -> g{name}.u")
    d.connect("s1.y -> ref.u1")
    d.connect("s2.y -> ref.u2")
    return d


def inlined_b() -> Diagram:
    """Parent ``b`` with the axes' blocks written inline (no segment)."""
    d = Diagram("parent-b", settings=SETTINGS)
    d.add(Sine("s1", amplitude=0.1, frequency=2.0), Sine("s2", amplitude=0.05, frequency=5.0))
    d.add(Sum("ref", signs="++"))
    for name, kp in (("x", 1200.0), ("y", 1800.0)):
        inner = axis(kp)
        blocks = list(inner.blocks.values())
        for block in blocks:
            block.name = f"{name}__{block.name}"
        d.add(*blocks, Gain(f"g{name}", k=3.0))
        for c in ("servo.theta -> pid.meas", "pid.u -> servo.u", "load.y -> servo.tau_load"):
            src, dst = c.split(" -> ")
            d.connect(f"{name}__{src} -> {name}__{dst}")
        d.connect(f"ref.y -> {name}__pid.ref")
        d.connect(f"{name}__servo.theta -> g{name}.u")
    d.connect("s1.y -> ref.u1")
    d.connect("s2.y -> ref.u2")
    return d


def test_the_segment_source_names_no_block_and_is_shared_by_like_subsystems() -> None:
    run = Run(parent("b"), engine="interpreted")
    code, _, _ = compiled.compiled_code(run.plan, False, False, set())
    outputs = [g for g in code.segments if g.nodes[0] >= 0]
    assert len(outputs) == 2  # the outputs of x and of y
    assert "seg0_x(t, dt, k, st, blocks0_x, SB[0])" in code.source
    texts = {compiled._segment_source(g) for g in outputs}
    assert len(texts) == 1  # one structure, one function (other gains: data)
    (text,) = texts
    body = outputs[0].source  # the function (its kernels are named after their classes)
    assert "out_PID(" in body
    assert "pid" not in body  # no block name...
    assert "load" not in body
    assert "x__" not in text
    assert "1200" not in text  # no value
    a = Run(parent("a"), engine="interpreted")
    code_a, _, _ = compiled.compiled_code(a.plan, False, False, set())
    assert compiled._segment_source(code_a.segments[0]) == text  # another parent: the same


def test_segments_equal_the_blocks_inlined_bit_for_bit() -> None:
    seg = simulate(parent("b"), engine="compiled")
    flat = simulate(inlined_b(), engine="compiled")
    interp = simulate(parent("b"), engine="interpreted")
    assert seg.names == flat.names
    np.testing.assert_array_equal(seg.data, flat.data)
    np.testing.assert_array_equal(seg.data, interp.data)
    qx, qy = seg["x__servo.theta"][:, 0], seg["y__servo.theta"][:, 0]
    assert np.ptp(qx) > 0.05  # the axes follow the reference...
    assert not np.array_equal(qx, qy)  # ...each with its own gains


CHILD = r"""
import json, sys
import numba.core.dispatcher as nd
log = []
original = nd.Dispatcher.compile

def compile(self, sig):
    misses = sum(self._cache_misses.values())
    try:
        return original(self, sig)
    finally:
        module = getattr(self.py_func, "__module__", None) or ""
        log.append([module, sum(self._cache_misses.values()) > misses])

nd.Dispatcher.compile = compile
sys.path.insert(0, sys.argv[2])
from test_segments import parent
from cosim.core.master import simulate
simulate(parent(sys.argv[1]), engine="compiled")
print(json.dumps(log))
"""


def compilations(kind: str, cache: Path) -> list[tuple[str, bool]]:
    """``(module, compiled rather than loaded)`` of every numba compilation of a fresh
    process running parent ``kind`` compiled, with the loop cache ``cache``."""
    env = {**os.environ, "COSIM_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, kind, str(Path(__file__).parent)],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return [tuple(e) for e in json.loads(proc.stdout.strip().splitlines()[-1])]


def test_a_changed_parent_loads_the_unchanged_subsystem_from_the_cache(tmp_path: Path) -> None:
    first = compilations("a", tmp_path)
    assert ("cosim_seg_", True) in {(m[:10], c) for m, c in first}  # compiled at first
    second = compilations("b", tmp_path)
    loops = [c for m, c in second if m.startswith("cosim_loop_")]
    segments = [c for m, c in second if m.startswith("cosim_seg_")]
    assert any(loops)  # the new parent's loop is compiled
    assert segments  # its segments are asked for...
    assert not any(segments)  # ...and loaded from numba's cache, none compiled
