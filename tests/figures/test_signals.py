"""The recorded-signal figure: axes per kind of signal, lines per channel, labels, PNGs."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.text import Text

from cosim.core.results import Results, UnknownSignalError
from cosim.errors import InputError
from cosim.figures.signals import plot_signals, save_signal_figures

N = 101


def _results(*, complete: bool = True, error: str | None = None, name: str | None = "loop"):
    t = np.arange(N) / 100.0
    columns = {
        "step.y": np.ones((N, 1)),
        "arm.q": np.sin(np.outer(t, np.arange(1, 7))),
        "arm.qd": np.cos(np.outer(t, np.arange(1, 7))),
        "pid.u": np.column_stack([t, 2 * t]),
    }
    signals, offset = {}, 0
    for key, block in columns.items():
        signals[key] = (offset, block.shape[1])
        offset += block.shape[1]
    return Results(
        t,
        np.column_stack(list(columns.values())),
        signals,
        units={"arm.q": "rad", "arm.qd": "rad/s", "pid.u": "N m"},
        metadata={} if name is None else {"name": name},
        complete=complete,
        error=error,
    )


def _texts(fig) -> list[str]:
    return [t.get_text() for t in fig.findobj(Text) if t.get_text()]


def test_one_axes_per_kind_of_signal_and_one_line_per_channel():
    r = _results()
    fig = plot_signals(r)
    axes = fig.axes
    assert len(axes) == 4  # step (no unit: its block), angles, speeds, torques
    assert [len(ax.lines) for ax in axes] == [1, 6, 6, 2]
    assert [ax.get_ylabel() for ax in axes] == ["step", "angle [rad]", "speed [rad/s]",
                                                "torque [N m]"]  # fmt: skip
    labels = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert labels == [f"arm.q[{i}]" for i in range(6)]
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["step.y"]
    assert axes[-1].get_xlabel() == "t [s]"
    assert all(ax.get_xlabel() == "" for ax in axes[:-1])
    assert all(ax.get_shared_x_axes().joined(axes[0], ax) for ax in axes)
    assert fig.get_suptitle() == "loop"
    # the lines carry the recorded data, not a resampling of it
    x, y = axes[2].lines[2].get_data()
    np.testing.assert_array_equal(x, r.time)
    np.testing.assert_array_equal(y, np.cos(3 * r.time))
    assert axes[2].lines[2].get_color() == axes[1].lines[2].get_color()  # same channel
    assert axes[1].xaxis.get_gridlines()[0].get_visible()
    assert not any("INCOMPLETE" in s for s in _texts(fig))


def test_one_channel_signals_of_a_kind_share_an_axes_each_in_its_colour():
    """servo_step's signals: angle (reference and output), speed, torques, current."""
    t = np.arange(N) / 100.0
    names = ["ref.y", "servo.theta", "servo.omega", "servo.tau", "servo.current", "pid.u"]
    units = ["rad", "rad", "rad/s", "N m", "A", "N m"]
    r = Results(t, np.column_stack([t * k for k in range(6)]),
                {n: (k, 1) for k, n in enumerate(names)},
                units=dict(zip(names, units, strict=True)))  # fmt: skip
    fig = plot_signals(r)
    assert [ax.get_ylabel() for ax in fig.axes] == ["angle [rad]", "speed [rad/s]",
                                                    "torque [N m]", "current [A]"]  # fmt: skip
    legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes]
    assert legends == [["ref.y", "servo.theta"], ["servo.omega"], ["servo.tau", "pid.u"],
                       ["servo.current"]]  # fmt: skip
    angle = fig.axes[0].lines
    assert angle[0].get_color() != angle[1].get_color()
    np.testing.assert_array_equal(fig.axes[2].lines[1].get_ydata(), 5 * t)  # pid.u
    other = Results(t, np.zeros((N, 1)), {"x.y": (0, 1)}, units={"x.y": "furlong"})
    assert plot_signals(other).axes[0].get_ylabel() == "[furlong]"  # a unit it does not know


def test_selection_by_block_signal_and_channel():
    r = _results()
    fig = plot_signals(r, ["pid", "arm.qd", "arm.q[4]", "arm.q[1]"])
    assert [ax.get_ylabel() for ax in fig.axes] == ["torque [N m]", "speed [rad/s]",
                                                    "angle [rad]"]  # fmt: skip
    labels = [t.get_text() for t in fig.axes[2].get_legend().get_texts()]
    assert labels == ["arm.q[4]", "arm.q[1]"]
    np.testing.assert_array_equal(fig.axes[2].lines[0].get_ydata(), np.sin(5 * r.time))
    single = plot_signals(r, "step.y")
    assert len(single.axes) == 1
    assert len(single.axes[0].lines) == 1


def test_recorded_channel_selections_keep_their_channel_numbers():
    # channel selections as Results accepts them (hand-built; the master records whole ports)
    rng = np.random.default_rng(3)
    data = rng.standard_normal((N, 2 + 6 + 1))
    r = Results(
        np.arange(N) / 100.0,
        data,
        {"arm.q[3:5]": (0, 2), "arm.qd": (2, 6), "arm.qd[4]": (8, 1)},
        units={"arm.q[3:5]": "rad", "arm.qd": "rad/s", "arm.qd[4]": "rad/s"},
    )
    fig = plot_signals(r)
    ax_q, ax_qd = fig.axes
    labels = [t.get_text() for t in ax_q.get_legend().get_texts()]
    assert labels == ["arm.q[3]", "arm.q[4]"]
    assert [t.get_text() for t in ax_qd.get_legend().get_texts()] == [
        f"arm.qd[{i}]" for i in range(6)]  # qd[4] drawn once  # fmt: skip
    assert (ax_q.get_ylabel(), ax_qd.get_ylabel()) == ("angle [rad]", "speed [rad/s]")
    assert ax_q.lines[1].get_color() == ax_qd.lines[4].get_color()  # channel 4 of q and qd
    np.testing.assert_array_equal(ax_q.lines[1].get_ydata(), data[:, 1])
    sub = plot_signals(r, ["arm.qd[1:3]", "arm.q[4]"])
    assert [t.get_text() for t in sub.axes[0].get_legend().get_texts()] == [
        "arm.qd[1]",
        "arm.qd[2]",
    ]
    np.testing.assert_array_equal(sub.axes[0].lines[1].get_ydata(), data[:, 4])


def test_unknown_selection_raises_the_typed_error():
    with pytest.raises(UnknownSignalError) as info:
        plot_signals(_results(), ["arm.qdd"])
    assert str(info.value) == "unknown signal 'arm.qdd' (did you mean 'arm.qd'?)"
    with pytest.raises(UnknownSignalError, match=r"no channel 6"):
        plot_signals(_results(), ["arm.q[6]"])
    with pytest.raises(InputError, match="results: expected a Results, got dict"):
        plot_signals({})  # type: ignore[arg-type]


def test_incomplete_run_is_marked():
    msg = "block 'pid' port 'u' produced NaN at tick 100 (t = 1 s)"
    fig = plot_signals(_results(complete=False, error=msg))
    assert fig.axes[0].get_title(loc="left") == f"INCOMPLETE: {msg}"
    marks = [t for t in fig.findobj(Text) if t.get_text().startswith("INCOMPLETE")]
    assert len(marks) == 1
    assert marks[0].get_color() == "red"
    assert fig.get_suptitle() == "loop"


def test_title_falls_back_without_a_name():
    assert plot_signals(_results(name=None)).get_suptitle() == "cosim results"
    assert plot_signals(_results(), title="custom").get_suptitle() == "custom"

    def titled(**meta):
        r = Results(np.arange(2.0), np.zeros((2, 1)), {"a.y": (0, 1)}, metadata=meta)
        return plot_signals(r).get_suptitle()

    # the keys the master writes: the diagram's name, and its file
    assert titled(diagram="arm_quintic", file="models/diagrams/arm_quintic.toml") == "arm_quintic"
    assert titled(diagram=None, file="models/diagrams/pid_loop.toml") == "pid_loop"
    assert titled(diagram_file="m/x.toml") == "x"
    assert titled(name="run 3", diagram="arm_quintic") == "run 3"


def test_nothing_recorded_gives_one_axes_with_a_note():
    r = Results(np.arange(3.0), np.empty((3, 0)), {})
    fig = plot_signals(r)
    assert len(fig.axes) == 1
    assert len(fig.axes[0].lines) == 0
    assert "no recorded signals" in _texts(fig)


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_pngs_are_written_one_page_per_six_axes(tmp_path):
    t = np.arange(5) * 0.25
    names = {f"b{k}.y": (k, 1) for k in range(8)}
    r = Results(t, np.ones((5, 8)) * np.arange(8), names)
    paths = save_signal_figures(r, tmp_path / "figs", dpi=50)
    assert [p.name for p in paths] == ["signals_1.png", "signals_2.png"]
    assert all(p.parent == tmp_path / "figs" for p in paths)
    # 10 in wide; 1.4 in + 2.2 in per axes high: pages of 6 and 2 (blocks without units)
    assert _png_size(paths[0]) == (500, round(50 * (1.4 + 2.2 * 6)))
    assert _png_size(paths[1]) == (500, round(50 * (1.4 + 2.2 * 2)))


def test_one_page_is_signals_png(tmp_path):
    paths = save_signal_figures(_results(complete=False, error="stop"), tmp_path, names=["arm"])
    assert paths == [tmp_path / "signals.png"]
    # arm: its angles and its speeds, two axes
    assert _png_size(paths[0]) == (1500, round(150 * (1.4 + 2.2 * 2)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dpi": 0}, "dpi: expected an integer >= 1, got 0"),
        ({"dpi": 72.0}, "dpi: expected an integer >= 1, got 72.0"),
        ({"per_figure": 0}, "per_figure: expected an integer >= 1, got 0"),
    ],
)
def test_save_argument_errors(tmp_path, kwargs, message):
    with pytest.raises(InputError) as info:
        save_signal_figures(_results(), tmp_path, **kwargs)
    assert str(info.value) == message


def test_no_pyplot_and_lazy_matplotlib():
    code = (
        "import sys, numpy as np\n"
        "import cosim.figures.signals as s\n"
        "assert 'matplotlib' not in sys.modules, 'imported eagerly'\n"
        "from cosim.core.results import Results\n"
        "fig = s.plot_signals(Results(np.arange(2.0), np.zeros((2, 1)), {'a.y': (0, 1)}))\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot used'\n"
        "print(type(fig.canvas).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "FigureCanvasAgg"
