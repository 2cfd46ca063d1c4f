"""Build benchmark: how the time to build a diagram grows with its number of blocks.

Run from the repository root (a few seconds; never run by the tests)::

    python benchmarks/build.py              # --sizes 1000 5000 20000

The diagram is a chain ``Constant -> Gain -> Gain -> ... -> Gain`` whose widths all come
from the constant (every Gain inherits its width), listed in reverse so that each
connection can only be resolved after the one after it in the list: the worst order for
a resolution that sweeps the connections in list order. Each row is the wall time of
``Diagram.build()`` (port widths and units, the schedule, the buffer layout) and its
ratio to the smallest size's time per block: a linear build prints ratios near 1 (target:
20,000 blocks in <= 5 s).
"""

from __future__ import annotations

import argparse
import itertools
import time

from _common import table

from cosim.blocks import Constant, Gain
from cosim.core.diagram import Diagram


def chain(n: int) -> Diagram:
    """``c -> g1 -> ... -> gn`` with its connections in reverse order."""
    d = Diagram(name=f"chain{n}").add(Constant("c", value=[1.0, 2.0, 3.0]))
    d.add(*(Gain(f"g{i}", k=2.0) for i in range(1, n + 1)))
    names = ["c", *(f"g{i}" for i in range(1, n + 1))]
    for a, b in reversed(list(itertools.pairwise(names))):
        d.connect(f"{a}.y", f"{b}.u")
    return d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 5000, 20000])
    args = parser.parse_args()
    rows, per_block = [], None
    for n in args.sizes:
        d = chain(n)
        start = time.perf_counter()
        plan = d.build()
        took = time.perf_counter() - start
        assert plan.width == 3 * (n + 1)
        per_block = per_block or took / n
        rows.append((f"{n} blocks", f"{took:.3f} s", f"{took / n / per_block:.2f}"))
    print(table(("chain of Gains", "build", "time per block vs first"), rows))


if __name__ == "__main__":
    main()
