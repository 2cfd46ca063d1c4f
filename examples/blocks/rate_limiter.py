"""A plain Python block: a rate limiter, with state, checkpoints and a lifecycle.

Run it (it limits a step, in both engines: the compiled engine calls this block from its
fused loop, so the rest of the diagram stays compiled)::

    python examples/blocks/rate_limiter.py

====  =========  =====  ==========
port  direction  width  unit
====  =========  =====  ==========
u     in         n      any
y     out        n      that of u
====  =========  =====  ==========

Equation: ``y_k = y_{k-1} + clip(u_k - y_{k-1}, -r h, r h)`` with ``h = rate * dt`` and
``y_{-1} = y0`` — the output follows its input at most ``rising`` per second. ``y`` has
feedthrough (it depends on ``u_k``); the state is ``y_{k-1}``.

From a diagram file, without editing cosim: ``BLOCK_TYPES`` below registers the type for
``--plugin`` (``rate_limited_step.toml`` next to this file names it)::

    cd examples/blocks
    python -m cosim run rate_limited_step.toml --plugin rate_limiter.py
    python -m cosim blocks RateLimiter --plugin rate_limiter.py
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.core.block import Block


class RateLimiter(Block):
    """Limit how fast a signal changes (ports and equation: the module docstring)."""

    def __init__(self, name: str, *, rising: float = 1.0, y0: float = 0.0, rate: int = 1):
        super().__init__(name, rate=rate)
        self.rising = self.declare_parameter("rising", float(rising))
        self.y0 = self.declare_parameter("y0", float(y0))
        self.u = self.declare_input("u")
        self.y = self.declare_output("y", feedthrough=True)
        self.h = 0.0
        self.last = np.zeros(0)
        self.opened = self.closed = 0  # the lifecycle, for the test that runs this file

    def open(self) -> None:  # once per diagram (an FMU would instantiate here)
        self.opened += 1

    def check_run(self, dt: float) -> list[str]:  # before every run: learn the step
        self.h = self.rate * dt
        return []

    def close(self) -> None:  # once, when the diagram is closed
        self.closed += 1

    def initialize(self, t0: float) -> None:
        assert self.u.width is not None
        self.last = np.full(self.u.width, self.y0)

    def outputs(self, k: int, t: float) -> None:
        step = self.rising * self.h
        self.y.value[:] = self.last + np.clip(self.u.value - self.last, -step, step)

    def advance(self, k: int, t: float, h: float) -> None:
        self.last[:] = self.y.value

    def get_state(self) -> Any:
        return self.last.copy()

    def set_state(self, state: Any) -> None:
        self.last[:] = state


#: the types this module gives ``--plugin`` (cosim.blocks.registry.load_plugin)
BLOCK_TYPES = {"RateLimiter": RateLimiter}


def main() -> None:
    from cosim.blocks import Gain, Step
    from cosim.core.diagram import Diagram, Settings
    from cosim.core.master import simulate

    with Diagram("limiter", settings=Settings(t_end=1.0, dt=0.01)) as d:
        d.add(Step("step", time=0.1), RateLimiter("limit", rising=2.0), Gain("gain", k=3.0))
        d.connect("step.y -> limit.u").connect("limit.y -> gain.u")
        a = simulate(d, engine="interpreted")
        b = simulate(d, engine="compiled")
    limiter = d["limit"]
    assert isinstance(limiter, RateLimiter)
    print(
        f"final y = {a['limit.y'][-1, 0]:.3f}; engines bit-identical: "
        f"{np.array_equal(a.data, b.data)}; opened {limiter.opened}, closed {limiter.closed}"
    )


if __name__ == "__main__":
    main()
