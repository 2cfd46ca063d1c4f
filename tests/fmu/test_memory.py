"""Instantiate / run / free cycles: no crash, and the process's resident memory grows by
less than a stated bound.

Through fmpy's FMU2Slave (1,000 cycles, each loading and unloading the library) the
growth measured here is 0.7-0.75 MB — fmpy's own per-object cost: the same cycles
through cosim.fmu.capi on the same binary grow by 0 bytes over 5,000 cycles. So the
FMU2Slave bound, 4 MB, leaves room for fmpy and the allocator, and the capi bound,
256 kB over 5,000 cycles (~50 bytes a cycle), catches a leak of one instance (~300 bytes
of model and instance data and its name) or of one saved FMU state per cycle.
"""

from __future__ import annotations

import gc
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from cosim.fmu.capi import Fmi2Library

# the test extra declares psutil; without it (a bare pytest) this file is skipped
psutil = pytest.importorskip("psutil")

FMPY_BOUND = 4 * 2**20
CAPI_BOUND = 256 * 2**10


def _growth(cycle, warmup: int, cycles: int) -> tuple[int, list[float]]:  # type: ignore[no-untyped-def]
    process = psutil.Process()
    for i in range(warmup):  # fmpy's caches, the allocator's pools
        cycle(i)
    gc.collect()
    before = process.memory_info().rss
    results = [cycle(i) for i in range(cycles)]
    gc.collect()
    return process.memory_info().rss - before, results


@pytest.mark.slow
def test_a_thousand_cycles_through_fmu2slave(fmus: dict[str, Path], tmp_path: Path) -> None:
    md = fmpy.read_model_description(str(fmus["servo"]))
    unzipped = fmpy.extract(str(fmus["servo"]), tmp_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def cycle(i: int) -> float:
        fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier="servo", instanceName=f"servo{i}"
        )
        fmu.instantiate()
        fmu.setInteger([vr["mode"]], [i % 3])
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal([vr["u"]], [5.0])
        for k in range(20):
            fmu.doStep(k * 1e-3, 1e-3)
        state = fmu.getFMUstate()
        fmu.serializeFMUstate(state)
        fmu.freeFMUstate(state)
        (tau,) = fmu.getReal([vr["tau"]])
        fmu.terminate()
        fmu.freeInstance()  # also unloads the library (fmpy's dlclose)
        return tau

    grown, taus = _growth(cycle, 100, 1000)
    assert all(t > 0 for t in taus)  # every cycle ran its 20 steps
    assert grown < FMPY_BOUND, f"RSS grew by {grown / 2**20:.2f} MB over 1,000 cycles"


def test_five_thousand_cycles_through_capi(fmus: dict[str, Path], tmp_path: Path) -> None:
    lib = Fmi2Library.from_fmu(fmus["servo"], tmp_path)
    vr, u, out = np.array([1], np.uint32), np.array([5.0]), np.empty(1)
    tau_vr = np.array([5], np.uint32)

    def cycle(i: int) -> float:
        inst = lib.instantiate(f"servo{i}")
        lib.setup(inst)
        lib.set_real(inst, vr, u)
        for k in range(20):
            lib.do_step(inst, k * 1e-3, 1e-3)
        state = lib.get_state(inst)
        lib.free_state(inst, lib.deserialize(inst, lib.serialize(inst, state)))
        lib.free_state(inst, state)
        lib.get_real(inst, tau_vr, out)
        lib.terminate(inst)
        lib.free(inst)
        return float(out[0])

    grown, taus = _growth(cycle, 200, 5000)
    assert all(t > 0 for t in taus)
    assert grown < CAPI_BOUND, f"RSS grew by {grown / 2**10:.0f} kB over 5,000 cycles"
