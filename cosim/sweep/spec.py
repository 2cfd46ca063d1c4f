"""What a sweep varies: keys, value specs, and the list of runs (overrides and seeds).

Keys
----
A key names a value of the diagram file, as ``--set`` does:

=====================  ===================================================================
``pid.kp``             a block's parameter: the value set is the parameter's value
``pid.kp[2]``          element 2 (0-based, as the channels of ``block.port[i]``) of a vector
                       parameter; the other elements keep the file's values (a scalar file
                       value is first expanded to the block's width, that of its first
                       input port)
``pid.kp*``            the file's value (scalar or vector) times a factor: the spec's values
                       are factors, the whole vector is scaled by one factor
``simulation.dt``      a run setting (``simulation.KEY``; changes of the run's structure
                       such as ``dt`` make the sweep run per-run, not batched)
=====================  ===================================================================

Several keys may touch one parameter (``pid.kp[0]`` and ``pid.kp[1]``): they are applied
in the order given.

Grid specs (``--grid KEY=SPEC``)
--------------------------------
==========================  ================================================================
``20:200:10``               ``start:stop:step``: ``start + i*step`` for ``i = 0, 1, ...`` while
                            not past ``stop``; ``stop`` is included when it is on the grid
                            (within 1e-9 of a step; it is then taken exactly). Integers
                            throughout give integers (``rate=1:4:1``).
``linspace(20, 200, 10)``   10 points from 20 to 200, both included (numpy.linspace)
``logspace(1e-3, 1e1, 9)``  9 log-spaced points from 1e-3 to 10, both included; the
                            arguments are the end *values*, not exponents as in
                            numpy.logspace (it is numpy.geomspace)
``[10, 20, 50]``            a list (a TOML array: numbers, strings, arrays for whole vectors)
``80``                      one value (a TOML value)
==========================  ================================================================

Several ``--grid`` keys make the Cartesian product, the last key varying fastest.

Random specs (``--random KEY=DIST``, ``--samples N``, ``--seed S``)
-------------------------------------------------------------------
==========================  ================================================================
``uniform(a, b)``           uniform on [a, b)
``normal(mu, sigma)``       normal
``lognormal(mu, sigma)``    exp of a normal(mu, sigma) draw (numpy's parameters)
``±20%`` (or ``+-20%``)     the file's value times a uniform factor in [0.8, 1.2); each element
                            of a vector gets its own factor (``KEY*=±20%``: one factor for all)
==========================  ================================================================

Runs: every grid point (one point without ``--grid``) times ``--samples`` random draws
(default 100; 1 without ``--random``); run ``i = g * samples + s``. Run ``i`` draws its
random keys, in the order given, from ``numpy.random.default_rng(SeedSequence(S).spawn(n)[i])``
(constructed directly as ``SeedSequence(S, spawn_key=(i,))``, the same child), so a run's
values depend on ``S`` and ``i`` only, never on the engine, the number of workers or the
order in which runs finish. The table's ``seed`` column is that child's first 64-bit word
of state (``generate_state(1, uint64)``), a seed a run could pass on.
"""

from __future__ import annotations

import ast
import itertools
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.errors import ConfigError, did_you_mean

#: random draws per grid point when --samples is not given
DEFAULT_SAMPLES = 100
#: at most this many runs in one sweep (a typo such as 0:1e9:1 is refused, not allocated)
MAX_RUNS = 10_000_000

_KEY = re.compile(
    r"^(?P<block>[A-Za-z_][A-Za-z0-9_]*)\.(?P<param>[A-Za-z_][A-Za-z0-9_]*)"
    r"(?:\[(?P<index>\d+)\])?(?P<scale>\*)?$"
)
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^\s*({_NUMBER})\s*:\s*({_NUMBER})\s*:\s*({_NUMBER})\s*$")
_CALL = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.DOTALL)
_RELATIVE = re.compile(rf"^\s*(?:±|\+-|\+/-)\s*({_NUMBER})\s*%\s*$")


class SpecError(ConfigError):
    """A bad sweep key or spec (one line naming the option and the key)."""


@dataclass(frozen=True)
class Key:
    """A parsed key: ``block.param``, ``block.param[i]``, ``block.param*`` or
    ``simulation.name``."""

    text: str
    block: str  # "simulation" for a setting
    param: str
    index: int | None = None
    scale: bool = False

    @property
    def target(self) -> str:
        """The override it writes: ``"pid.kp"``, ``"simulation.dt"``."""
        return f"{self.block}.{self.param}"

    @property
    def setting(self) -> bool:
        return self.block == "simulation"


def parse_key(text: str, option: str = "--grid") -> Key:
    """``"pid.kp[2]"`` -> ``Key("pid.kp[2]", "pid", "kp", 2, False)``."""
    raw = text.strip()
    m = _KEY.match(raw)
    if m is None:
        raise SpecError(
            f"{option} {text!r}: expected a key 'block.param', 'block.param[i]', "
            "'block.param*' or 'simulation.key'"
        )
    key = Key(raw, m["block"], m["param"], None if m["index"] is None else int(m["index"]),
              m["scale"] is not None)  # fmt: skip
    if key.setting and key.index is not None:
        raise SpecError(f"{option} {raw}: a setting has no elements")
    if key.index is not None and key.scale:
        raise SpecError(f"{option} {raw}: give an element [i] or a factor *, not both")
    return key


# --------------------------------------------------------------------------- value specs


@dataclass(frozen=True)
class Axis:
    """A grid axis: a key and its values."""

    key: Key
    values: tuple[Any, ...]
    spec: str


@dataclass(frozen=True)
class Distribution:
    """A random key: ``kind`` in uniform, normal, lognormal, relative; two numbers."""

    key: Key
    kind: str
    a: float
    b: float
    spec: str

    def draw(self, rng: np.random.Generator, base: Any) -> Any:
        """One draw (``base``: the key's value in the file, for ``relative``)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.kind == "normal":
            return float(rng.normal(self.a, self.b))
        if self.kind == "lognormal":
            return float(rng.lognormal(self.a, self.b))
        # relative: base * U[1 - p, 1 + p), one factor per element (or one for a factor key)
        p = self.a
        if self.key.scale:
            return float(rng.uniform(1.0 - p, 1.0 + p))
        arr = np.asarray(base, dtype=np.float64)
        factors = rng.uniform(1.0 - p, 1.0 + p, size=arr.shape)
        out = arr * factors
        return float(out) if out.ndim == 0 else [float(v) for v in out]


def _toml_value(text: str, where: str) -> Any:
    try:
        return tomllib.loads(f"v = {text.strip()}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        raise SpecError(f"{where}: not a valid value ({text.strip()!r})") from None


def _numbers(args: str, count: int, where: str, name: str) -> list[float]:
    """The ``count`` comma-separated numbers of ``name(args)``."""
    try:
        node = ast.parse(f"({args},)", mode="eval").body
        assert isinstance(node, ast.Tuple)
        values = [ast.literal_eval(e) for e in node.elts]
    except (SyntaxError, ValueError, AssertionError):
        values = None
    if (
        values is None
        or len(values) != count
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        or not all(math.isfinite(v) for v in values)
    ):
        raise SpecError(f"{where}: {name}(...) takes {count} finite numbers, got ({args.strip()})")
    return [float(v) for v in values]


def _range(m: re.Match[str], where: str) -> tuple[Any, ...]:
    texts = m.groups()
    integer = all(re.fullmatch(r"[-+]?\d+", t) for t in texts)
    start, stop, step = (float(t) for t in texts)
    if step == 0.0:
        raise SpecError(f"{where}: the step of start:stop:step must not be 0")
    span = (stop - start) / step
    if span < -1e-9:
        raise SpecError(
            f"{where}: the step {texts[2]} goes away from the stop {texts[1]} (start {texts[0]})"
        )
    count = math.floor(span + 1e-9) + 1
    if count > MAX_RUNS:
        raise SpecError(f"{where}: {count:,} values, more than {MAX_RUNS:,}")
    if integer:
        a, s = int(texts[0]), int(texts[2])
        return tuple(a + i * s for i in range(count))
    values = [start + i * step for i in range(count)]
    if abs(values[-1] - stop) <= 1e-9 * abs(step):
        values[-1] = stop  # the stop is on the grid: exactly
    return tuple(values)


def parse_grid(text: str) -> Axis:
    """``"pid.kp=20:200:10"`` -> an :class:`Axis` (the module docstring's syntax)."""
    key, spec = _split(text, "--grid")
    where = f"--grid {key.text}={spec.strip()}"
    m = _RANGE.match(spec)
    if m is not None:
        values: tuple[Any, ...] = _range(m, where)
    else:
        call = _CALL.match(spec)
        if call is not None and call[1] in ("linspace", "logspace"):
            a, b, n = _numbers(call[2], 3, where, call[1])
            if n != int(n) or n < 1:
                raise SpecError(f"{where}: the number of points must be an integer >= 1")
            if n > MAX_RUNS:
                raise SpecError(f"{where}: {int(n):,} values, more than {MAX_RUNS:,}")
            if call[1] == "linspace":
                values = tuple(float(v) for v in np.linspace(a, b, int(n)))
            else:
                if a <= 0 or b <= 0:
                    raise SpecError(f"{where}: logspace needs end values > 0, got {a:g}, {b:g}")
                values = tuple(float(v) for v in np.geomspace(a, b, int(n)))
        elif call is not None or _RELATIVE.match(spec):
            raise SpecError(
                f"{where}: not a grid (start:stop:step, linspace(a, b, n), logspace(a, b, n), "
                "[v1, v2, ...] or a value); random draws go to --random"
            )
        else:
            value = _toml_value(spec, where)
            values = tuple(value) if isinstance(value, list) else (value,)
            if not values:
                raise SpecError(f"{where}: an empty list")
    if key.scale:
        _check_numbers(values, where, "a factor")
    return Axis(key, values, spec.strip())


def parse_random(text: str) -> Distribution:
    """``"arm.payload_mass=uniform(0, 5)"`` -> a :class:`Distribution`."""
    key, spec = _split(text, "--random")
    where = f"--random {key.text}={spec.strip()}"
    rel = _RELATIVE.match(spec)
    if rel is not None:
        p = float(rel[1]) / 100.0
        if not 0.0 <= p < 1.0:
            raise SpecError(f"{where}: the relative spread must be in [0, 100) %")
        return Distribution(key, "relative", p, 0.0, spec.strip())
    call = _CALL.match(spec)
    kinds = ("uniform", "normal", "lognormal")
    if call is None or call[1] not in kinds:
        got = f" ({call[1]!r}{did_you_mean(call[1], kinds)})" if call is not None else ""
        raise SpecError(
            f"{where}: expected uniform(a, b), normal(mu, sigma), lognormal(mu, sigma) or ±P%{got}"
        )
    a, b = _numbers(call[2], 2, where, call[1])
    if call[1] == "uniform" and not a < b:
        raise SpecError(f"{where}: uniform(a, b) needs a < b")
    if call[1] != "uniform" and b < 0:
        raise SpecError(f"{where}: sigma must be >= 0")
    return Distribution(key, call[1], a, b, spec.strip())


def _split(text: str, option: str) -> tuple[Key, str]:
    if "=" not in text:
        raise SpecError(f"{option} {text!r}: expected KEY=SPEC (e.g. pid.kp=20:200:10)")
    head, _, spec = text.partition("=")
    if not spec.strip():
        raise SpecError(f"{option} {text!r}: empty spec")
    return parse_key(head, option), spec


def _check_numbers(values: Sequence[Any], where: str, what: str) -> None:
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SpecError(f"{where}: {what} must be a finite number, got {v!r}")


# --------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its index, seed and the value of every key (in key order)."""

    index: int
    seed: int
    values: tuple[Any, ...]


def run_seed(seed: int, index: int) -> np.random.SeedSequence:
    """Run ``index``'s seed sequence: ``SeedSequence(seed).spawn(n)[index]``."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


@dataclass(frozen=True)
class Sweep:
    """The runs of a sweep: grid axes times random samples, with the root seed."""

    axes: tuple[Axis, ...]
    draws: tuple[Distribution, ...]
    samples: int
    seed: int

    @property
    def keys(self) -> tuple[Key, ...]:
        return tuple(a.key for a in self.axes) + tuple(d.key for d in self.draws)

    @property
    def grid_points(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    def __len__(self) -> int:
        return self.grid_points * self.samples

    def describe(self) -> str:
        """``"1000 runs: grid 10 x 100, 1 draw each, seed 0"``."""
        parts = []
        if self.axes:
            parts.append("grid " + " x ".join(str(len(a.values)) for a in self.axes))
        if self.draws:
            parts.append(f"{self.samples} random draw{'s' if self.samples != 1 else ''}"
                         + (" per grid point" if self.axes else ""))  # fmt: skip
        n = len(self)
        return f"{n:,} run{'s' if n != 1 else ''} ({', '.join(parts)}), seed {self.seed}"

    def runs(self, bases: Mapping[str, Any]) -> list[RunSpec]:
        """Every run; ``bases[key.text]`` is the file's value of a relative key."""
        n = len(self)
        if n > MAX_RUNS:
            raise SpecError(f"the sweep has {n:,} runs, more than {MAX_RUNS:,}")
        grid = list(itertools.product(*(a.values for a in self.axes))) or [()]
        out = []
        for g, point in enumerate(grid):
            for s in range(self.samples):
                i = g * self.samples + s
                ss = run_seed(self.seed, i)
                word = int(ss.generate_state(1, np.uint64)[0])
                drawn: list[Any] = []
                if self.draws:
                    rng = np.random.default_rng(ss)
                    drawn = [d.draw(rng, bases.get(d.key.text)) for d in self.draws]
                out.append(RunSpec(i, word, tuple(point) + tuple(drawn)))
        return out


def make_sweep(
    grid: Sequence[str], random: Sequence[str], samples: int | None, seed: int | None
) -> Sweep:
    """Parse ``--grid`` / ``--random`` texts into a :class:`Sweep` (no diagram needed)."""
    axes = tuple(parse_grid(g) for g in grid)
    draws = tuple(parse_random(r) for r in random)
    if not axes and not draws:
        raise SpecError("nothing to sweep: give --grid KEY=SPEC and/or --random KEY=DIST")
    if draws and seed is None:
        raise SpecError("--random needs an explicit --seed S (every random draw is seeded)")
    if samples is not None and not draws:
        raise SpecError("--samples needs --random KEY=DIST (the grid has no random draws)")
    if samples is not None and samples < 1:
        raise SpecError(f"--samples must be >= 1, got {samples}")
    if samples is None:
        samples = DEFAULT_SAMPLES
    seen: set[str] = set()
    for k in [a.key for a in axes] + [d.key for d in draws]:
        if k.text in seen:
            raise SpecError(f"{k.text}: swept twice")
        seen.add(k.text)
    return Sweep(axes, draws, samples if draws else 1, 0 if seed is None else int(seed))
