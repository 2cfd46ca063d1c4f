"""The suite's warm-up, run by tests/conftest.py in a process of its own::

    python tests/_warm.py HOME

``HOME`` is the folder holding the ``cosim`` package the test session imports (put first
on ``sys.path``). The interpreted set-up of every shipped diagram is made (the FMUs the
FMU diagrams name are built on demand, as their tests build them; their kernels are
needed by several test files, which the workers would otherwise compile each at once),
its compilations spread over the cores (cosim.core.warm): numba's disk cache of
the blocks' kernels (the tree's ``__pycache__``) and of their wrappers (the session's loop
cache, ``COSIM_CACHE_DIR`` inherited from the session) is then full before the workers
run their first test, and two workers never compile the same kernel, each on one core,
at the same time. Nothing is run and nothing asserted: a diagram that cannot be set up
here is left to its tests.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

DIAGRAMS = Path(__file__).resolve().parents[1] / "models" / "diagrams"


def main() -> None:
    from cosim.config import load_diagram
    from cosim.core.master import Run

    for path in sorted(DIAGRAMS.glob("*.toml")):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                Run(load_diagram(path), engine="interpreted").close()
        except Exception:  # its tests report it
            continue


if __name__ == "__main__":
    sys.path.insert(0, sys.argv[1])
    main()
