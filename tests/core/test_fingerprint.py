"""A generated loop and kernel wrapper are tied to the sources of exactly the code they
call: cosim's and the user's, through the jitted functions a kernel calls, and nothing
else (cosim/core/fingerprint.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from cosim.config import load_diagram
from cosim.core import compiled
from cosim.core.fingerprint import fingerprint
from cosim.core.loopgen import loop_source

ROOT = Path(__file__).resolve().parents[2]
COSIM = ROOT / "cosim"


def _loop_files(diagram: str) -> set[str]:
    plan = load_diagram(ROOT / "models" / "diagrams" / diagram).build()
    code = loop_source(plan, compiled=True, jacobi=False, slopes=False, python_blocks=set())
    fp = compiled.loop_fingerprint(code)
    assert fp.complete
    return {str(f.resolve().relative_to(COSIM)) for f in fp.files()}


def test_arm_quintics_loop_is_keyed_by_the_files_it_calls_into_and_no_other() -> None:
    """The arm's kernels call the robot's dynamics, linear algebra and kinematics, the
    planner the piecewise polynomials; nothing calls the IK (26 modules were
    fingerprinted before, ik.py among them, so unrelated edits recompiled the loop)."""
    files = _loop_files("arm_quintic.toml")
    assert {
        "blocks/_arm_kernels.py",
        "blocks/_planner_kernels.py",
        "robot/_dyn_kernels.py",
        "robot/_linalg.py",
        "robot/kinematics.py",
        "robot/trajectory/_pp.py",
        "core/_tick.py",
    } <= files
    assert "robot/ik.py" not in files
    assert not any(f.startswith(("cli/", "config/", "figures/", "verify/")) for f in files)
    assert "blocks/arm.py" not in files  # the block class, not its kernels
    assert "core/master.py" not in files
    # the servo loop reaches no robot code at all
    assert not any(f.startswith("robot/") for f in _loop_files("servo_step.toml"))


def test_a_function_is_keyed_by_its_callees_sources_not_by_its_module() -> None:
    from cosim.robot import _linalg

    pieces = {p.name for p in fingerprint([_linalg.cholesky_solve]).pieces}
    assert {"cholesky_solve", "cholesky_factor"} <= pieces  # it calls the factorisation
    assert not {"lu_factor", "lu_solve", "*"} & pieces  # the rest of its module: not called
    assert {p.name for p in fingerprint([_linalg.cholesky_factor]).pieces} == {"cholesky_factor"}


_HELPER = """
from numba import njit

import deep

OFFSET = {offset!r}


@njit(cache=True)
def gain():
    return deep.base() + OFFSET


@njit(cache=True)
def unrelated():
    return {unrelated!r}
"""

_DEEP = """
from numba import njit


@njit(cache=True)
def base():
    return {base!r}
"""

_BLOCK = """
from numba import njit

from cosim.core.block import KernelBlock
from helper import gain


@njit(cache=True)
def ramp_out(t, P, x, u, y, dy):
    y.y[0] = gain() * t


class Ramp(KernelBlock):
    output_kernel = ramp_out

    def __init__(self, name):
        super().__init__(name)
        self.declare_output("y", 1)
"""

_RUN = """
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from ramp import Ramp

for engine in ("compiled", "interpreted"):
    r = simulate(Diagram().add(Ramp("r")), 1.0, 0.5, engine=engine)
    print(r.metadata["engine"], *r["r.y"][:, 0])
"""


def test_editing_a_users_helper_module_takes_effect_in_both_engines(tmp_path: Path) -> None:
    """A user's kernel calls an @njit helper in another user module, which calls one in a
    third: after an edit of either (a function or a constant it reads), a fresh process
    returns the new value in both engines — numba's own cache of the kernel is keyed by
    its own file only, and would replay the old helper. An edit of a function the kernel
    does not call keeps every cached loop and wrapper."""
    code = tmp_path / "code"
    code.mkdir()
    (code / "ramp.py").write_text(_BLOCK)
    env = {
        **os.environ,
        "COSIM_CACHE_DIR": str(tmp_path / "cache"),
        "PYTHONPATH": os.pathsep.join([str(code), str(ROOT)]),
    }
    env.pop("NUMBA_CACHE_DIR", None)  # numba's cache of the user's code beside it

    def run(base: float, offset: float, unrelated: float) -> set[str]:
        (code / "deep.py").write_text(_DEEP.format(base=base))
        (code / "helper.py").write_text(_HELPER.format(offset=offset, unrelated=unrelated))
        out = subprocess.run(
            [sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, check=False
        )
        assert out.returncode == 0, out.stderr[-3000:]
        g = base + offset  # y = g t at t = 0, 0.5, 1
        expected = [f"{e} 0.0 {0.5 * g} {g}" for e in ("compiled", "interpreted")]
        assert out.stdout.split("\n")[:2] == expected
        return {p.name for p in (tmp_path / "cache" / "loops").glob("*.py")}

    first = run(base=2.0, offset=0.25, unrelated=1.0)
    assert len(first) == 2  # the loop and the kernel's wrapper
    deeper = run(base=3.0, offset=0.25, unrelated=1.0)  # the helper's callee
    assert len(deeper - first) == 2
    constant = run(base=3.0, offset=0.5, unrelated=1.0)  # a constant the helper reads
    assert len(constant - deeper) == 2
    assert run(base=3.0, offset=0.5, unrelated=9.0) == constant  # nothing it calls
    # numba's cache of the user's modules is where numba keeps it, beside them
    assert any(p.name.startswith("ramp.ramp_out") for p in (code / "__pycache__").iterdir())


def test_a_dispatcher_loaded_stale_from_numbas_cache_is_compiled_again(tmp_path: Path) -> None:
    """numba keys a function's disk cache by its own file: after an edit of the helper it
    calls, ``f`` loads its old machine code (numba 0.68; the reason for keying). Keyed
    by its callees, a dispatcher that was already loaded so is compiled again."""
    jit = "from numba import njit\n\n{}\n\n\n@njit(cache=True)\ndef {}():\n    return {}\n"
    (tmp_path / "h.py").write_text(jit.format("", "gain", "2.0"))
    (tmp_path / "k.py").write_text(jit.format("import h", "f", "h.gain() + 1.0"))
    script = (
        "import k\nfrom cosim.core.fingerprint import key_disk_caches\n"
        "before = k.f()\nkey_disk_caches([k.f])\nprint(before, k.f())\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    env.pop("NUMBA_CACHE_DIR", None)

    def run() -> list[str]:
        out = subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=False
        )
        assert out.returncode == 0, out.stderr[-2000:]
        return out.stdout.split()

    assert run() == ["3.0", "3.0"]
    (tmp_path / "h.py").write_text((tmp_path / "h.py").read_text().replace("2.0", "5.0"))
    assert run() == ["3.0", "6.0"]  # stale from numba's own index, then compiled again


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
