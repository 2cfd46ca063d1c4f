"""The figure registry: every registered figure draws and is written, names are unique,
a selection draws only what it names, unknown names are one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.errors import InputError
from cosim.figures.registry import FIGURES, FigureContext, _chains, draw_figures, select
from cosim.robot.arm import Arm


def test_selected_figures_are_written_in_registry_order(arm: Arm, tmp_path: Path) -> None:
    # (the whole set is drawn by tests/cli/test_figures_cli.py)
    seen = []
    names = ["optimal_ik", "arm_poses"]
    drawn = draw_figures(FigureContext(arm, quick=True), tmp_path / "new", "png", names,
                         dpi=40, progress=seen.append)  # fmt: skip
    assert [d.name for d in drawn] == ["arm_poses", "optimal_ik"] == [d.name for d in seen]
    for d in drawn:
        assert d.path == tmp_path / "new" / f"{d.name}.png"
        assert d.path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert d.seconds > 0
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == [
        "arm_poses.png", "optimal_ik.png"
    ]  # fmt: skip


def test_two_processes_write_the_files_one_writes(arm: Arm, tmp_path: Path) -> None:
    # two chains (the kinematics', the servo's): one worker process each
    names = ["joint_trajectories", "servo_bode", "arm_poses"]
    assert len(_chains(names)) == 2
    ctx = FigureContext(arm, quick=True)
    one = draw_figures(ctx, tmp_path / "one", "png", names, dpi=40)
    seen: list = []
    two = draw_figures(ctx, tmp_path / "two", "png", names, dpi=40, jobs=2,
                       progress=seen.append)  # fmt: skip
    assert [d.name for d in two] == [d.name for d in one] == [
        "arm_poses", "joint_trajectories", "servo_bode"]  # fmt: skip
    assert sorted(d.name for d in seen) == sorted(names)  # each reported as it is written
    for a, b in zip(one, two, strict=True):
        assert b.path == tmp_path / "two" / f"{b.name}.png"
        assert a.path.read_bytes() == b.path.read_bytes()
    with pytest.raises(InputError, match=r"^jobs: expected an integer >= 1, got 0$"):
        draw_figures(ctx, tmp_path, "png", names, jobs=0)


def test_registry_entries() -> None:
    numbers = [m.number for m in FIGURES.values()]
    assert numbers == sorted(numbers)  # in thesis order; a number may hold several figures
    assert all(name == m.name for name, m in FIGURES.items())
    assert {1, 2, 3, 4, 5, 6, 7, 9} <= set(numbers)


def test_select_keeps_registry_order_and_rejects_unknown_names() -> None:
    assert [m.name for m in select(["optimal_ik", "arm_poses", "arm_poses"])] == [
        "arm_poses", "optimal_ik"
    ]  # fmt: skip
    assert select(None) == list(FIGURES.values())
    with pytest.raises(InputError, match=r"^unknown figure 'arm_pose' \(did you mean "
                       r"'arm_poses'\?\); figures: arm_poses, "):  # fmt: skip
        select(["arm_pose"])


def test_other_formats_and_bad_format(arm: Arm, tmp_path: Path) -> None:
    (d,) = draw_figures(FigureContext(arm, quick=True), tmp_path, "svg", ["joint_trajectories"])
    assert d.path.suffix == ".svg"
    assert d.path.read_text().lstrip().startswith("<?xml")
    with pytest.raises(InputError, match=r"^format 'gif': expected one of png, pdf, svg$"):
        draw_figures(FigureContext(arm), tmp_path, "gif")


def test_quick_context_takes_a_tenth() -> None:
    ctx = FigureContext(Arm.load("ur5e"), quick=True)
    assert ctx.samples(2000) == 200
    assert ctx.samples(50) == 20
    assert FigureContext(Arm.load("ur5e")).samples(2000) == 2000


def test_every_figure_is_in_one_chain_and_a_selection_keeps_the_chains() -> None:
    """The worker processes draw a chain each (figures that compile the same kernels):
    every figure of the set is in exactly one."""
    flat = [n for c in _chains(list(FIGURES)) for n in c]
    assert sorted(flat) == sorted(FIGURES)
    assert len(flat) == len(set(flat))
    # a selection: the chains restricted to it, empty ones dropped, in chain order
    assert _chains(["arm_torques", "gain_sweep", "arm_tracking", "workspace"]) == [
        ("workspace",), ("gain_sweep",), ("arm_tracking", "arm_torques")
    ]  # fmt: skip
