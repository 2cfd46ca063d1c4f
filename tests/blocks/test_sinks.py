"""Recorder alone: it records what it receives, under its own name."""

from __future__ import annotations

import numpy as np

from cosim.blocks import Constant, Recorder, Sine
from cosim.core.diagram import Diagram
from cosim.core.master import simulate


def test_recorder_records_its_input_by_name(run) -> None:
    blocks = [Sine("s", frequency=[0.5, 1.0, 2.0], unit="rad"), Recorder("rec")]
    r = run(blocks, ("s.y -> rec.u",), 1.0, 0.1)
    assert "rec.u" in r.names
    assert r["rec.u"].shape == (11, 3)
    assert np.array_equal(r["rec.u"], r["s.y"])
    assert r.units["rec.u"] == "rad"


def test_recorder_of_a_channel_selection(run) -> None:
    blocks = [Sine("s", frequency=[0.5, 1.0, 2.0]), Recorder("rec")]
    r = run(blocks, ("s.y[1:3] -> rec.u",), 1.0, 0.1)
    assert np.array_equal(r["rec.u"], r["s.y"][:, 1:3])


def test_recorder_has_no_outputs_and_is_recorded_even_when_others_are_chosen() -> None:
    rec = Recorder("rec")
    assert rec.out_ports == {}
    assert not rec.feedthrough
    assert not rec.has_state
    d = Diagram().add(Constant("c", value=[1.0, 2.0]), Constant("other", value=5.0), rec)
    d.connect("c.y -> rec.u")
    r = simulate(d, 0.5, 0.25, record=["rec.u"], engine="interpreted")
    assert r.names == ("rec.u",)
    assert np.array_equal(r["rec.u"], np.tile([1.0, 2.0], (3, 1)))
