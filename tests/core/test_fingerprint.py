"""A generated loop is tied to the sources of exactly the code it calls."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from cosim.blocks import Step, Sum, TransferFunction
from cosim.core import compiled
from cosim.core.diagram import Diagram, Settings


def _loop() -> Diagram:
    d = Diagram(settings=Settings(t_end=0.1, dt=0.01))
    d.add(Step("r"), Sum("e", signs="+-"), TransferFunction("p", num=[1.0], den=[1.0, 1.0]))
    d.connect("r.y -> e.u1").connect("p.y -> e.u2").connect("e.y -> p.u")
    return d


def test_the_fingerprint_covers_the_kernels_modules_and_what_they_import() -> None:
    modules = dict(compiled.fingerprint(["cosim.blocks.continuous"]))
    assert "cosim.blocks.continuous" in modules
    assert "cosim.core.block" in modules  # imported by continuous.py
    assert "cosim.blocks._params" in modules
    assert not any(m.startswith("cosim.robot") for m in modules)  # unrelated
    assert "cosim.cli" not in modules


def test_an_edit_of_an_unrelated_module_keeps_the_cached_loop(monkeypatch) -> None:
    before = compiled._compiled_source(
        compiled.loop_source(
            _loop().build(), compiled=True, jacobi=False, slopes=False, python_blocks=set()
        ),
        3,
    )
    # pretend cosim/robot/ik.py and the CLI changed: the loop's source (its cache key) stays
    monkeypatch.setitem(compiled._module_hash, "cosim.robot.ik", "edited")
    monkeypatch.setitem(compiled._module_hash, "cosim.cli.run", "edited")
    same = compiled._compiled_source(
        compiled.loop_source(
            _loop().build(), compiled=True, jacobi=False, slopes=False, python_blocks=set()
        ),
        3,
    )
    assert same == before
    # ... while an edit of a kernel's module makes a new loop
    monkeypatch.setitem(compiled._module_hash, "cosim.blocks.math", "edited")
    other = compiled._compiled_source(
        compiled.loop_source(
            _loop().build(), compiled=True, jacobi=False, slopes=False, python_blocks=set()
        ),
        3,
    )
    assert other != before


def test_a_loop_calling_kernels_of_a_module_without_a_file_is_not_cached(tmp_path) -> None:
    """Kernels defined in ``python -c`` (a REPL, a notebook: a __main__ without a file)
    cannot be fingerprinted: two such sessions with different kernels under the same
    name must not share a cached loop. It used to raise ValueError (__main__.__spec__ is
    None), and once past that, the second session replayed the first one's kernel."""
    script = textwrap.dedent("""
        import sys
        from numba import njit
        from cosim.core.block import KernelBlock
        from cosim.core.diagram import Diagram
        from cosim.core.master import simulate

        GAIN = float(sys.argv[1])

        @njit
        def ramp_out(t, P, x, u, y, dy):
            y.y[0] = GAIN * t

        class R(KernelBlock):
            output_kernel = ramp_out

            def __init__(self, name):
                super().__init__(name)
                self.declare_output("y", 1)

        r = simulate(Diagram().add(R("r")), 1.0, 0.5, engine=sys.argv[2])
        print(r.metadata["engine"], *r["r.y"][:, 0])
    """)
    env = {**os.environ, "COSIM_CACHE_DIR": str(tmp_path)}
    runs = (("2.0", "compiled"), ("3.0", "compiled"), ("5.0", "auto"), ("7.0", "auto"))
    for gain, engine in runs:
        out = subprocess.run(
            [sys.executable, "-c", script, gain, engine],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        g = float(gain)
        expected = "compiled" if engine == "compiled" else "interpreted"
        assert out.stdout.split() == [expected, "0.0", str(0.5 * g), str(g)]
