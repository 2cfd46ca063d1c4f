"""The arm following a run (``cosim animate``): one 3D frame per ``1/fps`` of simulated time.

* The joint signal (default ``arm.q``, one channel per joint) is read from the run's
  :class:`~cosim.core.results.Results`; the arm is drawn from ``Arm.frames`` at each frame.
* The reference TCP path, when a reference joint signal is given (``cosim animate``
  takes ``planner.q`` when it was recorded), is FK of the reference, drawn whole (black
  dashed); the flange's own path is traced up to the current frame.
* Frames sit at ``t0 + k / fps`` (the recorded sample at or just before each time), so a
  run of duration ``D`` gives ``floor(D * fps) + 1`` frames; when that exceeds
  ``max_frames`` the frames are spread evenly over the run instead (a time-lapse) and
  the player says so in its title.
* The axes keep one equal-scaled cube over every frame (the arm does not jump in and out
  of view).

matplotlib is imported inside the functions; the animation is built on a Figure with an
Agg canvas (no pyplot state) and written by pillow (``.gif``) or ffmpeg (``.mp4``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from cosim.errors import InputError
from cosim.figures import style
from cosim.figures._arm3d import chain_points, set_equal_3d
from cosim.figures.style import styled

if TYPE_CHECKING:
    from collections.abc import Callable

    from matplotlib.artist import Artist
    from matplotlib.figure import Figure

    from cosim.core.results import Results
    from cosim.robot.arm import Arm

Array = NDArray[np.float64]

#: The most frames an animation holds (longer runs become a time-lapse).
MAX_FRAMES = 600
#: File suffixes and the matplotlib writer of each.
WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: Figure size [in]: 800 x 640 px at :func:`save_animation`'s default 100 dpi.
WIDTH, HEIGHT = 8.0, 6.4
#: The 3D axes' place in the figure; the legend sits in the band below it.
AXES_RECT = (0.0, 0.1, 1.0, 0.86)


@dataclass(frozen=True)
class ArmMotion:
    """What an animation shows: the sampled joint angles and the paths.

    Attributes
    ----------
    t : (F,) s
        Time of every frame.
    q : (F, n) rad
        Joint angles of every frame.
    tcp : (N, 3) m
        The flange position at every recorded sample (FK of the joint signal).
    frame_index : (F,)
        Recorded sample shown at every frame.
    reference : (N, 3) m or None
        FK of the reference joint signal at every recorded sample.
    time_lapse : float
        Simulated seconds per second of playback (1 unless the frames were capped).
    """

    t: Array
    q: Array
    tcp: Array
    frame_index: NDArray[np.intp]
    reference: Array | None
    time_lapse: float


@dataclass(frozen=True)
class ArmAnimation:
    """A figure and the function that draws frame ``f`` into it (:func:`arm_animation`).

    ``draw(f)`` updates the arm, the traced TCP path and the clock to frame ``f`` (of
    ``len(motion.t)``); :func:`save_animation` calls it for every frame.
    """

    figure: Figure
    motion: ArmMotion
    draw: Callable[[int], None]
    fps: float
    #: the artists ``draw`` changes (the rest is the same in every frame: drawn once)
    moving: tuple[Artist, ...] = ()

    @property
    def frames(self) -> int:
        """Number of frames."""
        return len(self.motion.t)


def frame_indices(time: Array, fps: float, max_frames: int = MAX_FRAMES) -> tuple[
    NDArray[np.intp], float
]:  # fmt: skip
    """Recorded samples shown at ``t0 + k / fps`` and the time-lapse factor (module
    docstring): the last sample at or before each frame time."""
    if not (isinstance(fps, int | float) and not isinstance(fps, bool) and math.isfinite(fps)
            and fps > 0):  # fmt: skip
        raise InputError(f"fps: expected a number > 0, got {fps!r}")
    t0, t1 = float(time[0]), float(time[-1])
    frames = math.floor((t1 - t0) * fps + 1e-9) + 1
    lapse = 1.0
    if frames > max_frames:
        lapse = frames / max_frames
        frames = max_frames
    step = lapse / fps
    want = t0 + step * np.arange(frames)
    idx = np.searchsorted(time, want + 1e-12 * max(1.0, abs(t1)), side="right") - 1
    return np.clip(idx, 0, len(time) - 1).astype(np.intp), lapse


def arm_motion(
    arm: Arm,
    results: Results,
    signal: str = "arm.q",
    reference: str | None = None,
    *,
    fps: float = 20.0,
    max_frames: int = MAX_FRAMES,
) -> ArmMotion:
    """Select and check what :func:`arm_animation` draws.

    Raises
    ------
    cosim.core.results.UnknownSignalError
        ``signal`` or ``reference`` was not recorded.
    InputError
        A signal whose width is not the arm's number of joints, no samples, a non-finite
        joint angle, or a bad ``fps``.
    """
    if len(results) == 0:
        raise InputError("results: no samples to animate")
    q_all = _joint_signal(arm, results, signal, "signal")
    idx, lapse = frame_indices(results.time, fps, max_frames)
    # the flange is the last of Arm.frames: the one kernel the arm's drawing needs too
    # (Arm.fk would compile a second one on a new user's first animation)
    tcp = _flange_path(arm, q_all)
    ref = None
    if reference is not None:
        ref = _flange_path(arm, _joint_signal(arm, results, reference, "reference"))
    return ArmMotion(results.time[idx], q_all[idx], tcp, idx, ref, lapse)


def _flange_path(arm: Arm, q: Array) -> Array:
    """(N, 3) flange positions at ``q`` (N, n): the origin of the last link frame."""
    return np.ascontiguousarray(chain_points(arm, q)[:, -1])


def _joint_signal(arm: Arm, results: Results, name: str, what: str) -> Array:
    q = np.asarray(results[name], dtype=np.float64)  # UnknownSignalError names it
    q = q.reshape(len(results), -1)
    if q.shape[1] != arm.n:
        raise InputError(f"{what} '{name}': expected {arm.n} channels (one per joint of "
                         f"{arm.model.name}), got {q.shape[1]}")  # fmt: skip
    if not np.all(np.isfinite(q)):
        k = int(np.argmax(~np.all(np.isfinite(q), axis=1)))
        raise InputError(f"{what} '{name}': not finite at sample {k} "
                         f"(t = {float(results.time[k]):g} s)")  # fmt: skip
    return q


@styled
def arm_animation(
    arm: Arm,
    results: Results,
    signal: str = "arm.q",
    reference: str | None = None,
    *,
    fps: float = 20.0,
    max_frames: int = MAX_FRAMES,
    title: str | None = None,
) -> ArmAnimation:
    """The arm following a run, frame by frame (module docstring).

    Parameters
    ----------
    arm
        The arm the joint signal drives.
    results
        The run.
    signal
        Joint angles to animate, ``arm.n`` channels [rad].
    reference
        Reference joint angles whose TCP path is drawn, or None.
    fps
        Frames per second of simulated time (and of playback).
    max_frames
        Cap on the frame count (a longer run becomes a time-lapse).
    title
        Title (default: the run's name).

    Returns
    -------
    ArmAnimation
        The figure at frame 0, the :class:`ArmMotion` drawn and the frame function.
    """
    import matplotlib as mpl

    motion = arm_motion(arm, results, signal, reference, fps=fps, max_frames=max_frames)
    frames = chain_points(arm, motion.q)  # (F, n + 1, 3)
    # no layout engine: it would run again on every frame (printing draws twice then).
    # 8 in wide: 800 px at the default 100 dpi; the legend in the band below the axes
    fig = style.figure(WIDTH, HEIGHT, layout=None)
    # tick labels as mathtext cost ~1 ms each on every frame; plain text looks the same
    with mpl.rc_context({"axes.formatter.use_mathtext": False}):
        ax = fig.add_axes(AXES_RECT, projection="3d")
    pts = [frames.reshape(-1, 3), motion.tcp]
    if motion.reference is not None:
        pts.append(motion.reference)
        ax.plot(*motion.reference.T, color=style.REFERENCE_COLOR, linestyle=style.REFERENCE_STYLE,
                linewidth=1.2, label=f"reference TCP path (FK of {reference})")  # fmt: skip
    set_equal_3d(ax, np.vstack(pts), ticks=4)
    (trace,) = ax.plot([], [], [], color=style.series_color(1), linewidth=1.4,
                       label=f"TCP path (FK of {signal})")  # fmt: skip
    (link,) = ax.plot([], [], [], "-o", color=style.series_color(0), linewidth=2.6,
                      markersize=4, label=f"arm ({signal})")  # fmt: skip
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=8)
    name = title or results.metadata.get("name") or results.metadata.get("diagram") or "run"
    lapse = f", time-lapse x{motion.time_lapse:.2g}" if motion.time_lapse > 1 else ""
    incomplete = "" if results.complete else " (incomplete run)"
    ax.set_title(f"{name}: {arm.model.name}{lapse}{incomplete}")
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncols=3, fontsize=8,
               bbox_to_anchor=(0.5, 0.005))  # fmt: skip
    ax.view_init(elev=22, azim=-60)

    def draw(f: int) -> None:
        p = frames[f]
        link.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
        upto = motion.tcp[: motion.frame_index[f] + 1]
        trace.set_data_3d(upto[:, 0], upto[:, 1], upto[:, 2])
        clock.set_text(f"t = {motion.t[f]:.2f} s")

    draw(0)
    return ArmAnimation(fig, motion, draw, float(fps), (link, trace, clock))


def writer_for(path: str | os.PathLike[str]) -> str:
    """The writer of ``path``'s suffix (``pillow`` for .gif, ``ffmpeg`` for .mp4).

    Raises
    ------
    InputError
        Another suffix, or ``.mp4`` without ffmpeg on the PATH.
    """
    from matplotlib import animation

    suffix = Path(path).suffix.lower()
    writer = WRITERS.get(suffix)
    if writer is None:
        raise InputError(f"'{path}': expected a .gif or .mp4 file")
    if not animation.writers.is_available(writer):
        raise InputError(f"'{path}': writing {suffix} needs {writer}, which is not installed "
                         f"(install it, or write a .gif)")  # fmt: skip
    return writer


def save_animation(anim: ArmAnimation, path: str | os.PathLike[str], dpi: int = 100) -> Path:
    """Write every frame of ``anim`` to ``path`` (.gif by pillow, .mp4 by ffmpeg) at its
    fps; returns the path.

    A .gif is blitted: the still part (axes, panes, ticks, the reference path, the
    legend) is drawn once, and each frame only redraws the moving artists onto a copy
    of it, so a frame costs a few milliseconds instead of a whole 3D figure.
    """
    import matplotlib as mpl
    from matplotlib import animation

    writer_name = writer_for(path)
    if writer_name == "pillow" and anim.moving:
        with mpl.rc_context(style.rc()):
            _write_gif(anim, Path(path), dpi)
        return Path(path)
    writer = animation.writers[writer_name](fps=anim.fps)
    # no tight bounding box: it would draw every frame twice and could vary its size
    with (
        mpl.rc_context({**style.rc(), "savefig.bbox": None}),
        writer.saving(anim.figure, str(path), dpi),
    ):
        for f in range(anim.frames):
            anim.draw(f)
            writer.grab_frame()
    return Path(path)


def _write_gif(anim: ArmAnimation, path: Path, dpi: int) -> None:
    from PIL import Image

    fig, canvas = anim.figure, anim.figure.canvas
    old_dpi = fig.dpi
    fig.set_dpi(dpi)
    for a in anim.moving:
        a.set_animated(True)  # left out of the full draw
    images = []
    try:
        canvas.draw()
        still = canvas.copy_from_bbox(fig.bbox)
        for f in range(anim.frames):
            canvas.restore_region(still)
            anim.draw(f)
            for a in anim.moving:
                fig.draw_artist(a)
            # RGB straight from the canvas's RGBA bytes (the alpha dropped, as convert("RGB")
            # does): one copy instead of a copy, an RGBA image and its conversion
            images.append(Image.frombytes("RGB", canvas.get_width_height(),
                                          canvas.buffer_rgba(), "raw", "RGBX"))  # fmt: skip
    finally:
        for a in anim.moving:
            a.set_animated(False)
        fig.set_dpi(old_dpi)
    # one palette for every frame, from the last (the whole TCP path and the arm drawn):
    # an adaptive palette per frame cost ~0.15 s a frame, and would make colours flicker
    palette = images[-1].quantize(256)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:],
                   duration=round(1000 / anim.fps), loop=0)  # fmt: skip


__all__ = [
    "MAX_FRAMES",
    "ArmAnimation",
    "ArmMotion",
    "arm_animation",
    "arm_motion",
    "frame_indices",
    "save_animation",
    "writer_for",
]
