"""The arm animation: frame times (closed form), the arm drawn from its frames at each
frame, the reference TCP path by FK, the bad-input messages, and a gif pillow reads back
with the expected frame count."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from figure_checks import assert_equal_3d, line_xyz
from PIL import Image

from cosim.core.results import Results, UnknownSignalError
from cosim.errors import InputError
from cosim.figures.animation import (
    arm_animation,
    arm_motion,
    frame_indices,
    save_animation,
    writer_for,
)
from cosim.robot.arm import Arm
from cosim.robot.trajectory import quintic

DT = 0.001


def run(duration: float = 2.0, *, reference: bool = True) -> Results:
    """A run's results: arm.q follows a quintic planner.q with a small ripple."""
    t = np.arange(round(duration / DT) + 1) * DT
    traj = quintic([0.0, -1.57, 1.57, -1.57, -1.57, 0.0], [1.0, -1.0, 1.0, -2.0, -1.0, 0.8], 1.5)
    q_ref = traj.sample(t)[0]
    q = q_ref + 0.02 * np.sin(8.0 * t)[:, None]
    if not reference:
        return Results(t, q, {"arm.q": (0, 6)}, metadata={"name": "demo"})
    return Results(t, np.hstack([q, q_ref, q[:, :2]]),
                   {"arm.q": (0, 6), "planner.q": (6, 6), "pid.u": (12, 2)},
                   metadata={"name": "demo"})  # fmt: skip


def test_frame_times_are_multiples_of_one_over_fps() -> None:
    t = np.arange(2001) * DT  # 2 s
    idx, lapse = frame_indices(t, 10.0)
    assert lapse == 1.0
    assert len(idx) == 21  # floor(2 * 10) + 1
    np.testing.assert_allclose(t[idx], np.arange(21) / 10.0, atol=1e-12)
    # a frame time between samples shows the sample at or before it
    idx, _ = frame_indices(np.array([0.0, 0.3, 0.6, 0.9]), 2.0)
    np.testing.assert_array_equal(idx, [0, 1])
    # capped: 2 s at 100 fps is 201 frames; with at most 50, a time-lapse over the run
    idx, lapse = frame_indices(t, 100.0, max_frames=50)
    assert len(idx) == 50
    assert lapse == pytest.approx(201 / 50)
    assert t[idx[-1]] <= 2.0
    assert t[idx[-1]] > 1.9
    with pytest.raises(InputError, match=r"^fps: expected a number > 0, got 0$"):
        frame_indices(t, 0)


def test_each_frame_draws_the_arm_from_its_frames(arm: Arm) -> None:
    results = run()
    anim = arm_animation(arm, results, reference="planner.q", fps=10)
    assert anim.frames == 21
    (ax,) = anim.figure.axes
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    link = lines["arm (arm.q)"]
    trace = lines["TCP path (FK of arm.q)"]
    q = results["arm.q"]
    for f in (0, 7, 20):
        anim.draw(f)
        k = round(f * 0.1 / DT)
        np.testing.assert_allclose(line_xyz(link), arm.frames(q[k])[:, :3, 3])
        # the TCP path so far: FK of every sample up to this frame
        np.testing.assert_allclose(line_xyz(trace), arm.fk(q[: k + 1])[:, :3, 3])
        assert ax.texts[0].get_text() == f"t = {f * 0.1:.2f} s"
    ref = lines["reference TCP path (FK of planner.q)"]
    np.testing.assert_allclose(line_xyz(ref), arm.fk(results["planner.q"])[:, :3, 3])
    assert ref.get_linestyle() == "--"
    assert_equal_3d(ax)
    # the cube holds every frame: the arm never leaves the view
    every = arm.frames(q[anim.motion.frame_index])[:, :, :3, 3].reshape(-1, 3)
    for k, lim in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
        assert lim[0] <= every[:, k].min()
        assert every[:, k].max() <= lim[1]


def test_bad_signals_are_one_line_errors(arm: Arm) -> None:
    results = run()
    with pytest.raises(UnknownSignalError, match=r"^unknown signal 'arm.qd' \(did you mean"):
        arm_motion(arm, results, "arm.qd")
    with pytest.raises(InputError, match=r"^signal 'pid.u': expected 6 channels \(one per "
                       r"joint of UR5e\), got 2$"):  # fmt: skip
        arm_motion(arm, results, "pid.u")
    with pytest.raises(InputError, match=r"^reference 'arm.q\[0:3\]': expected 6 channels"):
        arm_motion(arm, results, "arm.q", "arm.q[0:3]")
    data = np.array(results.data)
    data[5, 2] = np.nan
    broken = Results(results.time, data, results.signals)
    with pytest.raises(
        InputError, match=r"^signal 'arm.q': not finite at sample 5 \(t = 0.005 s\)$"
    ):
        arm_motion(arm, broken, "arm.q")
    empty = Results(np.empty(0), np.empty((0, 6)), {"arm.q": (0, 6)})
    with pytest.raises(InputError, match=r"^results: no samples to animate$"):
        arm_motion(arm, empty)


def test_an_incomplete_run_says_so(arm: Arm) -> None:
    r = run(0.5, reference=False)
    failed = Results(r.time, r.data, r.signals, metadata={"name": "demo"}, complete=False,
                     error="arm: NaN at tick 500")  # fmt: skip
    (ax,) = arm_animation(arm, failed, fps=4).figure.axes
    assert ax.get_title() == "demo: UR5e (incomplete run)"
    (ax,) = arm_animation(arm, r, fps=4).figure.axes
    assert ax.get_title() == "demo: UR5e"


def test_gif_has_the_expected_frame_count(arm: Arm, tmp_path: Path) -> None:
    anim = arm_animation(arm, run(1.0, reference=False), fps=8)
    path = save_animation(anim, tmp_path / "arm.gif", dpi=40)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 9  # floor(1.0 * 8) + 1
        assert im.size == (320, 256)  # 8 x 6.4 in at 40 dpi
        first = np.asarray(im.convert("RGB"))
        im.seek(8)
        last = np.asarray(im.convert("RGB"))
    assert np.any(first != last)  # each frame drew the moving arm onto the still part
    # the artists are back to normal (a later full draw shows them)
    assert not any(a.get_animated() for a in anim.moving)


def test_the_default_is_800_px_wide_and_the_legend_clear_of_the_axes(arm: Arm) -> None:
    anim = arm_animation(arm, run(1.0), reference="planner.q", fps=4)
    fig = anim.figure
    assert fig.get_figwidth() * 100 >= 800  # save_animation's default dpi is 100
    fig.canvas.draw()
    (ax,) = fig.axes
    (legend,) = fig.legends
    assert legend.get_window_extent().y1 <= ax.get_window_extent().y0
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["reference TCP path (FK of planner.q)", "TCP path (FK of arm.q)",
                      "arm (arm.q)"]  # fmt: skip


def test_writers_by_suffix(tmp_path: Path) -> None:
    assert writer_for(tmp_path / "a.gif") == "pillow"
    with pytest.raises(InputError, match=r"expected a \.gif or \.mp4 file$"):
        writer_for(tmp_path / "a.avi")
    if shutil.which("ffmpeg") is None:
        with pytest.raises(InputError, match=r"writing \.mp4 needs ffmpeg, which is not "
                           r"installed \(install it, or write a \.gif\)$"):  # fmt: skip
            writer_for(tmp_path / "a.mp4")
    else:
        assert writer_for(tmp_path / "a.mp4") == "ffmpeg"
