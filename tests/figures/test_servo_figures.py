"""Servo design figures: the lines are the design's responses, the labels carry units, and
every mark sits at, and states, the metric or margin the analysis computed."""

from __future__ import annotations

import subprocess
import sys

import control
import numpy as np
import pytest

from cosim.errors import InputError
from cosim.figures.servo import (
    NEGATIVE_GM,
    format_duration,
    metrics_text,
    plot_bode,
    plot_step,
    save_design_figures,
)
from cosim.servo import evaluate, tune

SERVO = control.tf([1], [1.5, 5.0, 0.0])


@pytest.fixture(scope="module")
def design():
    return evaluate(SERVO, tune(SERVO, 62.8, 60, "pidf"), 0.002, units=("N m", "rad"))


def _by_gid(ax, gid):
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert len(found) == 1, (gid, found)
    return found[0]


def test_format_duration() -> None:
    assert format_duration(0.01876) == "18.8 ms"
    assert format_duration(1.5) == "1.5 s"
    assert format_duration(float("nan")) == "-"


def test_step_figure_lines_labels_and_marks(design) -> None:
    fig = plot_step(design)
    (ax,) = fig.axes
    assert ax.get_xlabel() == "t [s]"
    assert ax.get_ylabel() == "y [rad]"
    for lp in (design.continuous, design.sampled):
        kind = lp.kind
        line = _by_gid(ax, f"step:{kind}")
        np.testing.assert_array_equal(line.get_xdata(), lp.t)
        np.testing.assert_array_equal(line.get_ydata(), lp.y)
        m = lp.step
        # rise: the 10 % and 90 % crossings at their levels
        rise = _by_gid(ax, f"rise:{kind}")
        np.testing.assert_allclose(rise.get_xdata(), [m.rise_start, m.rise_end])
        np.testing.assert_allclose(rise.get_ydata(), [0.1, 0.9])
        assert np.interp(m.rise_start, lp.t, lp.y) == pytest.approx(0.1, abs=1e-9)
        # settling: a vertical line at the settling time
        settle = _by_gid(ax, f"settling:{kind}")
        np.testing.assert_allclose(settle.get_xdata(), [m.settling_time] * 2)
        # peak: the marker is on the curve's maximum
        peak = _by_gid(ax, f"peak:{kind}")
        assert (peak.get_xdata()[0], peak.get_ydata()[0]) == (m.peak_time, m.peak)
        assert m.peak == pytest.approx(np.max(lp.y), rel=1e-12)
        # the box states these values
        text = _by_gid(ax, f"metrics:{kind}").get_text()
        assert text == metrics_text(lp)
        assert f"rise {format_duration(m.rise_time)}" in text.splitlines()
        assert f"overshoot {m.overshoot:.3g} %" in text.splitlines()
        assert f"settling {format_duration(m.settling_time)}" in text.splitlines()
    band = _by_gid(ax, "band")  # a Rectangle in (axes x, data y)
    assert (band.get_y(), band.get_y() + band.get_height()) == pytest.approx(
        (0.98, 1.02), rel=1e-12
    )
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "continuous",
        "±2 % band",
        "sampled (dt = 2 ms)",
    ]


def test_bode_figure_marks_the_margins(design) -> None:
    fig = plot_bode(design)
    ax_m, ax_p = fig.axes
    assert ax_m.get_ylabel() == "|L| [dB]"
    assert ax_p.get_ylabel() == "arg L [deg]"
    assert ax_p.get_xlabel() == "ω [rad/s]"
    assert ax_m.get_xscale() == "log"
    for lp in (design.continuous, design.sampled):
        kind, mg = lp.kind, lp.margins
        mag = _by_gid(ax_m, f"magnitude:{kind}")
        w = mag.get_xdata()
        # the magnitude line is |C(jw) P(jw)| (control evaluating each factor), 0 dB at the
        # crossover
        x = np.exp(1j * w * lp.dt) if lp.dt else 1j * w
        C, P = lp.factors
        resp = np.asarray(C(x)).reshape(-1) * np.asarray(P(x)).reshape(-1)
        np.testing.assert_allclose(mag.get_ydata(), 20 * np.log10(np.abs(resp)), rtol=1e-9)
        assert np.interp(np.log(mg.crossover), np.log(w), mag.get_ydata()) == pytest.approx(
            0.0, abs=0.05
        )
        # the phase line reads -180 + PM at the crossover, where the PM segment stands
        ph = _by_gid(ax_p, f"phase:{kind}")
        at = np.interp(np.log(mg.crossover), np.log(w), ph.get_ydata())
        assert at == pytest.approx(-180 + mg.phase_margin, abs=0.2)
        seg = _by_gid(ax_p, f"pm:{kind}")
        np.testing.assert_allclose(seg.get_xdata(), [mg.crossover] * 2)
        np.testing.assert_allclose(seg.get_ydata(), [-180, -180 + mg.phase_margin])
        assert _by_gid(ax_p, f"pm-text:{kind}").get_text() == (
            f"PM {mg.phase_margin:.1f}° at {mg.crossover:.3g} rad/s"
        )
        # the gain margins of this conditionally stable loop: a segment from |L| to 0 dB
        for which, wp, gm in (
            ("increase", mg.gain_increase_frequency, mg.gain_increase_margin),
            ("decrease", mg.gain_decrease_frequency, mg.gain_decrease_margin),
        ):
            if not np.isfinite(wp):  # e.g. the continuous loop's phase never falls to -180
                assert gm in (np.inf, 0.0)
                assert not [a for a in ax_m.get_children() if a.get_gid() == f"gm-{which}:{kind}"]
                continue
            gm_db = 20 * np.log10(gm)
            gseg = _by_gid(ax_m, f"gm-{which}:{kind}")
            np.testing.assert_allclose(gseg.get_xdata(), [wp] * 2)
            np.testing.assert_allclose(gseg.get_ydata(), [-gm_db, 0.0])
            resp_wp = np.asarray(C(np.exp(1j * wp * lp.dt) if lp.dt else 1j * wp)).reshape(-1)
            resp_wp = resp_wp * np.asarray(P(np.exp(1j * wp * lp.dt) if lp.dt else 1j * wp))
            assert -gm_db == pytest.approx(20 * np.log10(np.abs(resp_wp).item()), abs=1e-6)
            assert np.angle(resp_wp).item() == pytest.approx(np.pi, abs=1e-6) or np.angle(
                resp_wp
            ).item() == pytest.approx(-np.pi, abs=1e-6)
            assert _by_gid(ax_m, f"gm-{which}-text:{kind}").get_text() == (
                f"GM {gm_db:+.1f} dB at {wp:.3g} rad/s"
            )
        # the values are listed right of the axes, clear of every curve
        fig.canvas.draw()
        for ax in (ax_m, ax_p):
            right = ax.get_window_extent().x1
            texts = [a for a in ax.texts if (a.get_gid() or "").endswith(f":{kind}")]
            assert texts
            for t in texts:
                assert t.get_window_extent().x0 > right, t.get_text()
        if lp.dt:  # the sampled loop stops at its Nyquist frequency
            assert w[-1] < np.pi / lp.dt
            assert w[-1] > 0.99 * np.pi / lp.dt


def test_a_negative_gain_margin_is_explained(design) -> None:
    mg = design.continuous.margins
    assert np.isfinite(mg.gain_decrease_frequency)  # this design is conditionally stable
    ax_m = plot_bode(design).axes[0]
    (note,) = [t for t in ax_m.texts if t.get_gid() == "gm-negative-note"]
    assert note.get_text() == NEGATIVE_GM
    assert "gain decrease margin" in NEGATIVE_GM
    assert "unstable if its gain\nfalls by that much" in NEGATIVE_GM


def test_an_unstable_sampled_loop_is_labelled(design) -> None:
    bad = evaluate(SERVO, design.gains, 0.03)
    (ax,) = plot_step(bad).axes
    assert _by_gid(ax, "metrics:sampled").get_text() == "sampled (dt = 30 ms): UNSTABLE"
    assert _by_gid(ax, "metrics:sampled").get_color() == "red"


def test_save_writes_two_pngs(tmp_path, design) -> None:
    paths = save_design_figures(design, tmp_path / "figs", "joint2")
    assert [p.name for p in paths] == ["joint2_step.png", "joint2_bode.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError) as info:
        plot_step("not a design")  # type: ignore[arg-type]
    assert str(info.value) == "design: expected a ServoDesign, got str"


def test_no_pyplot_state_and_lazy_matplotlib() -> None:
    code = (
        "import sys\n"
        "import cosim.figures.servo as f\n"
        "assert 'matplotlib' not in sys.modules, 'imported eagerly'\n"
        "import control\n"  # python-control itself imports pyplot
        "import matplotlib.pyplot as plt\n"
        "from cosim.servo import evaluate, PIDGains\n"
        "d = evaluate(control.tf([1], [1, 1, 0]), PIDGains(kp=2.0), 0.01)\n"
        "figs = [f.plot_bode(d), f.plot_step(d)]\n"
        "assert plt.get_fignums() == [], 'pyplot state used'\n"
        "print(type(figs[0].canvas).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "FigureCanvasAgg"
