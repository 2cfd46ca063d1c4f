"""The registry: every entry builds and runs; type lookup errors; parameter lists; docs."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

import cosim.blocks
from cosim.blocks import (
    BLOCK_TYPES,
    REQUIRED,
    Gain,
    Sine,
    StateSpace,
    block_type,
    parameters_of_type,
)
from cosim.blocks.registry import HOW_TO_REGISTER
from cosim.core.block import Block
from cosim.core.diagram import Diagram
from cosim.core.master import simulate
from cosim.errors import ConfigError

#: the parameters a type needs beyond its defaults
MINIMAL: dict[str, dict[str, Any]] = {
    "Table": {"time": [0.0, 1.0], "values": [0.0, 1.0]},
    "TransferFunction": {"num": [1.0], "den": [1.0, 1.0]},
    "StateSpace": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]]},
    "QuinticPlanner": {"waypoints": [[0.0], [1.0]], "durations": [1.0]},
    "CartesianLine": {"q_start": [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], "offset": [0, 0, 0.1]},
    # a free-falling arm at this test's 0.125 s step needs sub-steps of ~1 ms
    "ArmDynamics": {"substeps": 128},
    # a shipped FMU (fmus/feedthrough, built on demand): y1 = 2 u2, y2 = ∫u1, y3 = u1 + u2
    "FMU": {"fmu": "feedthrough"},
}
#: parameters in MINIMAL that have defaults (one of a choice of keys must be given, or the
#: default does not suit this test's step)
CHOSEN = {"time", "values", "durations", "offset", "substeps", "fmu"}
#: types whose ports are named by their data (an FMU's model description), not the class
DATA_PORTS = {"FMU"}

#: the width of the sines fed to a type's inputs, where 1 does not fit its defaults
SOURCE_WIDTH = {"Demux": 2, "ArmDynamics": 6, "InverseDynamics": 6, "ForwardKinematics": 6}
#: types fed zero inputs: a sine torque of 1.5 N m spins a wrist of ~1e-4 kg m² at
#: thousands of rad/s within this test's second (the arm falls under gravity alone)
ZERO_INPUTS = {"ArmDynamics"}

#: the standard blocks of docs/design.md and issue 5
STANDARD = {
    "Constant", "Step", "Ramp", "Sine", "Table", "Gain", "Sum", "Product", "Mux", "Demux",
    "Saturation", "DeadZone", "Quantizer", "UnitDelay", "ZeroOrderHold", "Integrator",
    "TransferFunction", "StateSpace", "Recorder",
}  # fmt: skip


def _minimal(name: str) -> Block:
    return BLOCK_TYPES[name]("blk", **MINIMAL.get(name, {}))


def test_registry_holds_the_standard_blocks_under_their_class_names() -> None:
    assert set(BLOCK_TYPES) >= STANDARD
    for name, cls in BLOCK_TYPES.items():
        assert cls.__name__ == name
        assert issubclass(cls, Block)
        assert getattr(cosim.blocks, name) is cls
        assert name in cosim.blocks.__all__


@pytest.mark.parametrize("name", sorted(BLOCK_TYPES))
def test_every_entry_builds_with_minimal_parameters_and_runs(name: str) -> None:
    block = _minimal(name)
    d = Diagram().add(block)
    for j, port in enumerate(block.in_ports.values()):  # a sine into every input
        freq = 0.5 + j + np.arange(SOURCE_WIDTH.get(name, 1))
        level = 0.0 if name in ZERO_INPUTS else 1.0
        d.add(Sine(f"src{j}", frequency=freq, amplitude=level, offset=1.5 * level))
        d.connect(f"src{j}.y -> blk.{port.name}")
    r = simulate(d, 1.0, 0.125, engine="interpreted")
    assert r.complete
    assert len(r) == 9
    for port in block.out_ports.values():
        y = r[f"blk.{port.name}"]
        assert y.shape == (9, port.width)
        assert np.all(np.isfinite(y))
    if block.records_inputs:
        assert r["blk.u"].shape == (9, 1)


@pytest.mark.parametrize(
    ("typo", "message"),
    [
        ("Gian", "unknown block type 'Gian' (did you mean 'Gain'?)"),
        ("gain", "unknown block type 'gain' (did you mean 'Gain'?)"),
        ("StateSpce", "unknown block type 'StateSpce' (did you mean 'StateSpace'?)"),
        ("Transfer", "unknown block type 'Transfer' (did you mean 'TransferFunction'?)"),
        ("Xyzzy", "unknown block type 'Xyzzy'; valid types: " + ", ".join(sorted(BLOCK_TYPES))),
    ],
)
def test_unknown_block_type_suggests_the_closest(typo: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        block_type(typo)
    assert str(info.value) == f"{message}; {HOW_TO_REGISTER}"  # and how to add one (issue 19)


def test_block_type_lookup() -> None:
    assert block_type("Gain") is Gain
    with pytest.raises(ConfigError) as info:
        block_type(3)  # type: ignore[arg-type]
    assert str(info.value) == "a block type must be a string, got 3"


def test_parameters_of_type() -> None:
    assert parameters_of_type(Gain) == {"k": 1.0, "unit": None, "rate": 1}
    assert parameters_of_type(Sine) == {
        "amplitude": 1.0, "frequency": 1.0, "phase": 0.0, "offset": 0.0, "unit": None, "rate": 1,
    }  # fmt: skip
    ss = parameters_of_type(StateSpace)
    assert list(ss)[:4] == ["A", "B", "C", "D"]
    assert ss["A"] is REQUIRED
    assert ss["D"] is None
    assert repr(REQUIRED) == "REQUIRED"


@pytest.mark.parametrize("name", sorted(BLOCK_TYPES))
def test_parameters_of_type_cover_what_blocks_declare(name: str) -> None:
    params = parameters_of_type(BLOCK_TYPES[name])
    assert "name" not in params
    assert params["rate"] == 1
    required = {k for k, v in params.items() if v is REQUIRED}
    assert required == set(MINIMAL.get(name, {})) - CHOSEN
    # every parameter a block shows (cosim check, overrides) is one the loader accepts
    assert set(_minimal(name).parameters) <= set(params)


@pytest.mark.parametrize("name", sorted(BLOCK_TYPES))
def test_docstring_has_the_ports_table_and_the_equation(name: str) -> None:
    cls = BLOCK_TYPES[name]
    doc = cls.__doc__ or ""
    assert re.search(r"^\s*port\s+direction\s+width\s+unit\s*$", doc, re.MULTILINE), name
    assert "Equation" in doc, name
    block = _minimal(name)
    ports = () if name in DATA_PORTS else (*block.in_ports.values(), *block.out_ports.values())
    for port in ports:
        base = re.sub(r"\d+$", "", port.name)
        listed = re.search(rf"^\s*{re.escape(port.name)}\s+{port.direction}\b", doc, re.MULTILINE)
        ranged = re.search(rf"^\s*{base}1\.\.{base}m\s+{port.direction}\b", doc, re.MULTILINE)
        assert listed or ranged, f"{name}: port {port.name} missing from the Ports table"
