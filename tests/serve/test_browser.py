"""The workbench in a real browser: Playwright driving Debian's Chromium, headless.

Skipped only when /usr/bin/chromium is absent (``.ci/run`` installs it). One server
(127.0.0.1, a free port) and one browser for the module, a fresh context per test. The
references are independent of the page: ``cosim.simulate`` of the diagram loaded with
the value the page shows, python-control's ``stability_margins`` of a plant built here.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="needs /usr/bin/chromium")
pytest.importorskip("starlette")
playwright_sync = pytest.importorskip("playwright.sync_api")

from cosim.config.loader import load_diagram  # noqa: E402
from cosim.core.master import simulate  # noqa: E402
from cosim.figures.response import step_metrics_of  # noqa: E402
from cosim.serve.app import ServeConfig, Server, free_port  # noqa: E402
from cosim.serve.page import step_text  # noqa: E402

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


@pytest.fixture(scope="module")
def server(served: Path) -> Iterator[Server]:
    srv = Server(ServeConfig(port=free_port(), root=served)).start()
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    with playwright_sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def context(browser: object) -> Iterator[object]:
    """One context for the module: its cache keeps plotly.min.js (and its compiled code)
    between the tests' pages."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000})  # type: ignore[attr-defined]
    ctx.set_default_timeout(120_000)
    yield ctx
    ctx.close()


@pytest.fixture
def open_page(server: Server, context: object) -> Iterator[object]:
    pages = []

    def opener(name: str = "servo_step.toml") -> object:
        page = context.new_page()  # type: ignore[attr-defined]
        pages.append(page)
        page.errors = []
        page.on("pageerror", lambda e: page.errors.append(str(e)))
        page.goto(f"http://127.0.0.1:{server.config.port}/?diagram={name}")
        wait(page, "cosim.drawnGen >= 1 && cosim.progress && !cosim.progress.playing")
        return page

    yield opener
    for page in pages:
        page.close()


def wait(page: object, js: str, timeout: float = 120.0) -> object:
    """Poll ``js`` in the page (no eval-based waits: the page's CSP forbids them)."""
    deadline = time.monotonic() + timeout
    while True:
        value = page.evaluate(f"() => {{ try {{ return {js}; }} catch (e) {{ return null; }} }}")  # type: ignore[attr-defined]
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {js}")
        time.sleep(0.03)


def settled(page: object, gen: int | None = None) -> int:
    """Wait until the run of generation ``gen`` (default: the page's current) is drawn
    and stopped; returns the generation."""
    if gen is None:
        gen = page.evaluate("cosim.gen")  # type: ignore[attr-defined]
    wait(page, f"cosim.gen === {gen} && cosim.drawnGen === {gen} && cosim.progress.gen === {gen}"
               " && !cosim.progress.playing && cosim.drawnK === cosim.progress.k")  # fmt: skip
    return gen


def live_trace(page: object, plot: str, name: str) -> np.ndarray:
    y = page.evaluate(  # type: ignore[attr-defined]
        f"Array.from(document.getElementById('{plot}').data.find(t => t.name === '{name}').y)"
    )
    return np.asarray(y, dtype=np.float64)


def show_tab(page: object, group: str) -> None:
    """Show the plot group ``group`` (its tab) and wait until its plot shows the page's
    current generation (a plot off screen is drawn when it comes into view)."""
    page.locator(f"#tab-{group}").click()  # type: ignore[attr-defined]
    wait(page, f"!document.getElementById('plot-{group}').cosimStale && "
               f"document.getElementById('plot-{group}').cosimGen === cosim.gen")  # fmt: skip


def move_slider(page: object, slider_id: str, position: int) -> int:
    """Move a slider; returns the generation whose run it starts."""
    gen = page.evaluate("cosim.gen")  # type: ignore[attr-defined]
    page.locator(f"[id='{slider_id}']").fill(str(position))  # type: ignore[attr-defined]
    wait(page, f"cosim.gen > {gen}")
    return settled(page)


# ----------------------------------------------------------------------------- the page


def test_page_loads_with_the_diagram(open_page) -> None:
    page = open_page()
    blocks = page.eval_on_selector_all("#diagram .block", "els => els.map(e => e.dataset.block)")
    assert sorted(blocks) == ["load", "pid", "ref", "servo"]
    assert page.locator("#diagram path.wire").count() == 4
    assert page.locator("#diagram path.wire.feedback").count() >= 1
    assert page.evaluate("document.getElementById('plot-step').data.length") >= 2
    assert page.errors == []


def test_every_block_opens_its_parameters_with_units(open_page) -> None:
    page = open_page()
    for name, key in (("ref", "time"), ("servo", "gear_ratio"), ("pid", "tf")):
        page.locator(f"#block-{name}").click()
        assert page.locator("#params h3").inner_text().startswith(f"{name}:")
        assert page.locator(f"[data-key='{name}.{key}'] .unit").count() == 1
    assert page.locator("[data-key='pid.tf'] .unit").inner_text() == "[s]"
    assert page.locator("[id='slider-pid.kp']").get_attribute("class") == "log"
    assert page.locator("#tuning").is_visible()
    page.locator("#block-servo").click()
    assert not page.locator("#tuning").is_visible()


def test_vector_parameters_have_a_field_and_slider_per_joint(open_page) -> None:
    page = open_page("arm_quintic.toml")
    page.locator("#block-pid").click()
    for j in range(6):
        assert page.locator(f"[id='field-pid.kp-{j}']").is_visible()
        assert page.locator(f"[id='slider-pid.kp-{j}']").is_visible()
    plots = page.eval_on_selector_all("#plots > .plot", "els => els.map(e => e.id)")
    assert plots == ["plot-tracking", "plot-error", "plot-torques"]
    assert page.locator("#arm-view").is_visible()


def test_moving_a_gain_slider_updates_the_step_plot_and_overshoot(open_page, served) -> None:
    page = open_page()
    before = page.locator("#step-metrics").inner_text()
    gen = move_slider(page, "slider-pid.kp", 380)
    kp = page.locator("[id='field-pid.kp']").input_value()
    ref = simulate(load_diagram(served / "servo_step.toml", {"pid.kp": float(kp)}))
    wait(page, f"cosim.metrics && cosim.metrics.gen === {gen}")
    text = page.locator("#step-metrics").inner_text()
    assert text == step_text(step_metrics_of(ref, "ref.y", "servo.theta")) != before
    theta = live_trace(page, "plot-step", "servo.theta[0]")
    np.testing.assert_allclose(theta, ref["servo.theta"][:, 0].astype(np.float32), rtol=1e-6)


def test_a_bad_value_shows_its_message_and_keeps_the_last_results(open_page, served) -> None:
    from cosim.errors import ConfigError

    page = open_page()
    gen = settled(page)
    kept = live_trace(page, "plot-step", "servo.theta[0]")
    field = page.locator("[id='field-pid.kp']")
    field.fill("-5")
    field.dispatch_event("change")
    wait(page, "document.getElementById('msg-pid.kp').textContent.length > 0")
    with pytest.raises(ConfigError) as loader:
        load_diagram(served / "servo_step.toml", {"pid.kp": -5.0})
    assert page.locator("[id='msg-pid.kp']").inner_text() == loader.value.reason
    assert "bad" in (field.get_attribute("class") or "")
    field.fill("1e")
    field.dispatch_event("change")
    wait(page, "document.getElementById('msg-pid.kp').textContent.includes('not a number')")
    assert page.evaluate("cosim.gen") == gen
    np.testing.assert_array_equal(live_trace(page, "plot-step", "servo.theta[0]"), kept)


def test_the_tuning_panels_margins_equal_stability_margins(open_page) -> None:
    import control

    from cosim.servo import continuous_pid, tune

    page = open_page()
    page.locator("#tune-pm").fill("50")
    wait(page, "cosim.tuning && cosim.tuning.margins && !cosim.tuneInflight && "
               "Math.abs(cosim.tuning.margins.phase_margin - 50) < 1")  # fmt: skip
    J = B = 101.0**2 * 1e-4
    plant = control.tf([1.0], [J, B, 0.0])
    hz = page.evaluate("cosim.tuning && Number(document.getElementById('tune-crossover-text')"
                       ".textContent.split(' ')[0])")  # fmt: skip
    sent = page.evaluate("0.5 * Math.pow(100, Number(document.getElementById('tune-crossover')"
                         ".value) / 1000)")  # fmt: skip
    assert sent == pytest.approx(hz, rel=1e-2)
    form = page.locator("#tune-form").input_value()
    assert form == page.evaluate("cosim.tuning.form") == "pidf"  # cosim tune's default
    gains = tune(plant, 2 * math.pi * float(f"{sent:.6g}"), 50.0, form)
    gm, pm, _, _wpc, wgc, _ = control.stability_margins(continuous_pid(gains) * plant)
    box = page.locator("#tune-margins")
    assert float(box.get_attribute("data-pm")) == pytest.approx(pm, abs=1e-6)
    assert float(box.get_attribute("data-wc")) == pytest.approx(wgc, abs=1e-6)
    assert float(box.get_attribute("data-gm")) == pytest.approx(gm, abs=1e-6)
    assert page.evaluate("document.getElementById('tune-bode').data.length") == 2
    assert page.evaluate("document.getElementById('tune-step').data[1].y.length") > 10


def test_apply_puts_the_tuned_gains_into_the_live_diagram(open_page, served) -> None:
    page = open_page()
    wait(page, "cosim.tuning && !cosim.tuneInflight")
    gains = page.evaluate("cosim.tuning.gains")
    gen = page.evaluate("cosim.gen")
    page.locator("#tune-apply").click()
    wait(page, f"cosim.gen > {gen}")
    gen = settled(page)
    wait(page, f"cosim.metrics && cosim.metrics.gen === {gen}")
    ref = simulate(load_diagram(served / "servo_step.toml",
                                {f"pid.{k}": v for k, v in gains.items()}))  # fmt: skip
    assert page.locator("#step-metrics").inner_text() == step_text(
        step_metrics_of(ref, "ref.y", "servo.theta")
    )


def test_rollback_restores_the_plotted_trajectory_exactly(open_page) -> None:
    page = open_page()
    gen = settled(page)
    page.locator("#btn-reset").click()  # the same values, paused at tick 0
    wait(page, f"cosim.gen > {gen} && cosim.progress.gen === cosim.gen")
    page.locator("#step-ticks").fill("150")
    page.locator("#btn-step").click()
    wait(page, "cosim.drawnK === 150 && !cosim.progress.playing")
    page.locator("#btn-checkpoint").click()
    wait(page, "cosim.checkpoints.length === 1")
    k0 = page.evaluate("cosim.checkpoints[0].k")
    at_checkpoint = live_trace(page, "plot-step", "servo.theta[0]")
    page.locator("#step-ticks").fill("300")
    page.locator("#btn-step").click()
    wait(page, f"cosim.drawnK === {k0 + 300} && !cosim.progress.playing")
    first = live_trace(page, "plot-step", "servo.theta[0]")
    page.locator("#btn-rollback").click()
    wait(page, f"cosim.drawnK === {k0}")
    np.testing.assert_array_equal(live_trace(page, "plot-step", "servo.theta[0]"), at_checkpoint)
    page.locator("#btn-step").click()
    wait(page, f"cosim.drawnK === {k0 + 300} && !cosim.progress.playing")
    np.testing.assert_array_equal(live_trace(page, "plot-step", "servo.theta[0]"), first)


def test_the_previous_run_is_overlaid_faded_and_pins_are_kept(open_page) -> None:
    page = open_page()
    move_slider(page, "slider-pid.kd", 700)
    traces = page.evaluate(
        "document.getElementById('plot-step').data.map(t => [t.name, t.opacity])"
    )
    assert ["previous servo.theta[0]", 0.3] in traces
    page.locator("#btn-pin").click()
    wait(page, "cosim.frames.pins.length === 1")
    move_slider(page, "slider-pid.kd", 300)
    names = page.evaluate("document.getElementById('plot-step').data.map(t => t.name)")
    assert "pin 1 servo.theta[0]" in names
    assert "servo.theta[0]" in names


def test_arm_plots_have_a_panel_per_joint_error_in_mrad_and_torque_limits(
    open_page, served
) -> None:
    from cosim.robot.model import load_arm_model

    page = open_page("arm_quintic.toml")
    ref = simulate(load_diagram(served / "arm_quintic.toml"))
    limits = load_arm_model(served.parent / "arms" / "ur5e_motors.toml").tau_max
    for group in ("tracking", "error", "torques"):
        show_tab(page, group)
        axes = page.evaluate(f"Object.keys(document.getElementById('plot-{group}').layout)"
                             ".filter(k => /^yaxis\\d*$/.test(k)).length")  # fmt: skip
        assert axes == 6, group
    # each joint's traces on its own panel (the axes of joint j: y, y2, ..., y6)
    for j in range(6):
        axis = "y" if j == 0 else f"y{j + 1}"
        names = page.evaluate(
            f"document.getElementById('plot-tracking').data.filter(t => t.yaxis === '{axis}')"
            ".map(t => t.name)"
        )
        assert f"planner.q[{j}]" in names
        assert f"arm.q[{j}]" in names
        assert not any(f"[{i}]" in n for n in names for i in range(6) if i != j)
    # the error in mrad: every plotted value one of the run's (min/max per pixel column),
    # its peaks kept
    err = live_trace(page, "plot-error", "error[2]")
    _plotted_values_are_the_runs(err, (ref["planner.q"][:, 2] - ref["arm.q"][:, 2]) * 1e3)
    shapes = page.evaluate("document.getElementById('plot-torques').layout.shapes"
                           ".filter(s => s.name === 'limit').map(s => [s.yref, s.y0])")  # fmt: skip
    for j in range(6):
        axis = "y" if j == 0 else f"y{j + 1}"
        got = sorted(y for a, y in shapes if a == axis)
        assert got == pytest.approx([-limits[j], limits[j]])


def test_an_arm_run_streams_with_a_progress_bar(open_page) -> None:
    page = open_page("arm_quintic.toml")
    page.locator("#block-pid").click()
    gen = move_slider(page, "slider-pid.kp-1", 450)
    seen = [k for g, k, _ in page.evaluate("cosim.progressLog") if g == gen]
    assert len(seen) >= 2
    assert seen == sorted(seen)
    assert seen[-1] == 8000
    assert page.evaluate("document.getElementById('progress-bar').style.width") == "100%"
    # decimated for the screen: about two points per pixel column of a panel, not more
    n = page.evaluate("cosim.frames.live.length")
    width = page.evaluate("document.getElementById('plot-tracking')._fullLayout.xaxis._length")
    assert 1.8 * width <= n <= 2 * width + 2


def _plotted_values_are_the_runs(plotted: np.ndarray, run: np.ndarray) -> None:
    """Every plotted value is one of the run's (min/max per pixel column), its peaks kept."""
    expected = run.astype(np.float32)
    gap = np.abs(plotted[:, None] - expected[None, :]).min(axis=1)
    assert gap.max() <= 1e-6 * np.abs(expected).max()
    assert plotted.max() == pytest.approx(expected.max(), rel=1e-6)
    assert plotted.min() == pytest.approx(expected.min(), rel=1e-6)


def test_a_hidden_tab_is_drawn_with_the_latest_run_when_shown(open_page, served) -> None:
    page = open_page("arm_quintic.toml")
    page.locator("#block-pid").click()
    assert page.locator("#plot-tracking").is_visible()
    assert not page.locator("#plot-error").is_visible()
    gen = move_slider(page, "slider-pid.kp-1", 430)
    # a slider move draws only the plot on screen; the hidden one waits, marked stale
    assert page.evaluate("document.getElementById('plot-tracking').cosimGen") == gen
    assert page.evaluate("cosim.drawnPlots") == 1
    assert page.evaluate("document.getElementById('plot-error').cosimStale")
    assert page.evaluate("document.getElementById('plot-error').cosimGen") != gen
    kp = [float(page.locator(f"[id='field-pid.kp-{j}']").input_value()) for j in range(6)]
    ref = simulate(load_diagram(served / "arm_quintic.toml", {"pid.kp": kp}))
    show_tab(page, "error")
    assert page.locator("#plot-error").is_visible()
    assert not page.locator("#plot-tracking").is_visible()
    err = live_trace(page, "plot-error", "error[1]")
    _plotted_values_are_the_runs(err, (ref["planner.q"][:, 1] - ref["arm.q"][:, 1]) * 1e3)
    # the previous run, faded, is the one before the move (the diagram's own gains), though
    # this plot was hidden while that run was drawn
    before = simulate(load_diagram(served / "arm_quintic.toml"))
    prev = live_trace(page, "plot-error", "previous error[1]")
    _plotted_values_are_the_runs(prev, (before["planner.q"][:, 1] - before["arm.q"][:, 1]) * 1e3)


def test_a_plot_scrolled_into_view_is_drawn_with_the_latest_run(open_page, served) -> None:
    page = open_page("arm_quintic.toml")
    page.locator("#block-pid").click()
    page.locator("#tab-all").click()  # the groups stacked: the torques below the fold
    page.evaluate("window.scrollTo(0, 0)")
    gen = move_slider(page, "slider-pid.kp-2", 560)
    assert page.evaluate("document.getElementById('plot-tracking').cosimGen") == gen
    assert page.evaluate("document.getElementById('plot-torques').cosimStale")
    kp = [float(page.locator(f"[id='field-pid.kp-{j}']").input_value()) for j in range(6)]
    ref = simulate(load_diagram(served / "arm_quintic.toml", {"pid.kp": kp}))
    page.locator("#plot-torques").scroll_into_view_if_needed()
    wait(page, f"!document.getElementById('plot-torques').cosimStale && "
               f"document.getElementById('plot-torques').cosimGen === {gen}")  # fmt: skip
    tau = page.evaluate("cosim.diagram.plots.find(p => p.id === 'torques').series[2][0]")
    name, channel = tau[:-3], int(tau[-2])
    _plotted_values_are_the_runs(live_trace(page, "plot-torques", tau), ref[name][:, channel])


def test_the_3d_scrubber_moves_the_cursor_on_every_plot(open_page) -> None:
    page = open_page("arm_quintic.toml")
    wait(page, "cosim.armFrame !== null")
    before = page.locator("#arm-links").get_attribute("points")
    page.locator("#scrubber").fill("120")
    t = page.evaluate("cosim.armFrame.t[120]")
    assert page.evaluate("cosim.cursorT") == pytest.approx(t)
    for group in ("tracking", "error", "torques"):  # each drawn with the cursor when shown
        show_tab(page, group)
        x0 = page.evaluate(f"document.getElementById('plot-{group}').layout.shapes"
                           ".find(s => s.name === 'cursor').x0")  # fmt: skip
        assert x0 == pytest.approx(t)
    assert page.locator("#arm-links").get_attribute("points") != before
    assert page.locator("#scrub-time").inner_text() == f"t = {t:.3f} s"


def test_every_request_the_page_makes_goes_to_the_loopback_address(server, browser) -> None:
    ctx = browser.new_context()  # its own: every request, none served from a cache
    ctx.set_default_timeout(120_000)
    page = ctx.new_page()
    urls: list[str] = []
    page.on("request", lambda r: urls.append(r.url))
    page.on("websocket", lambda ws: urls.append(ws.url))
    port = server.config.port
    page.goto(f"http://127.0.0.1:{port}/?diagram=arm_quintic.toml")
    wait(page, "cosim.armFrame !== null")
    page.locator("#block-pid").click()
    page.locator("#tune-pm").fill("55")
    wait(page, "cosim.tuning && !cosim.tuneInflight")
    page.locator("#plots details summary").first.click()
    with page.expect_download() as dl:
        page.locator("#dl-csv").click()
    assert dl.value.suggested_filename == "arm_quintic.csv"
    ctx.close()
    assert len(urls) >= 5
    for url in urls:
        u = urlparse(url)
        assert (u.hostname, u.port) == ("127.0.0.1", port), url
    assert any(url.startswith("ws://") for url in urls)
    assert any(re.search(r"/plotly-[0-9a-f]+\.min\.js$", url) for url in urls)


def test_screenshots_of_each_view(open_page, tmp_path) -> None:
    """A screenshot of each view. They go to a temporary folder, so that running the suite
    leaves the work tree as it was; ``COSIM_SCREENSHOTS=docs/figures`` writes the README's."""
    import os

    folder = Path(os.environ.get("COSIM_SCREENSHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    page = open_page()
    wait(page, "cosim.tuning && !cosim.tuneInflight")
    page.screenshot(path=str(folder / "serve_servo_step.png"))
    page.locator("#tuning").screenshot(path=str(folder / "serve_tuning.png"))
    field = page.locator("[id='field-pid.kp']")
    field.fill("-5")
    field.dispatch_event("change")
    wait(page, "document.getElementById('msg-pid.kp').textContent.length > 0")
    page.locator("#left").screenshot(path=str(folder / "serve_bad_value.png"))
    arm = open_page("arm_quintic.toml")
    wait(arm, "cosim.armFrame !== null")
    arm.locator("#scrubber").fill("60")
    arm.screenshot(path=str(folder / "serve_arm_quintic.png"), full_page=True)
    arm.locator("#arm-view").screenshot(path=str(folder / "serve_arm3d.png"))
    for name in ("servo_step", "tuning", "bad_value", "arm_quintic", "arm3d"):
        data = (folder / f"serve_{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 5000
