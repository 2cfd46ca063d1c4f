"""The workbench's server through Starlette's TestClient: open, edit, re-run, tune,
checkpoint/rollback/fork, save, downloads, and every security refusal.

References are independent of the server: ``cosim.simulate`` of the diagram loaded with
the same override, python-control's ``stability_margins`` of a plant built here by hand,
``tomllib`` of the file written.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import shutil
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from cosim.serve.traces import decimate, decode_frame

pytest.importorskip("starlette")

with warnings.catch_warnings():  # starlette's own notice about httpx
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient

from cosim.config.loader import load_diagram
from cosim.core.master import Run, simulate
from cosim.errors import ConfigError, SimulationError
from cosim.figures.response import step_metrics_of
from cosim.serve.app import ServeConfig, ServeError, create_app
from cosim.serve.page import step_text

HOST = "127.0.0.1:8765"
ORIGIN = f"http://{HOST}"


@pytest.fixture
def root(served: Path, tmp_path: Path) -> Path:
    """A fresh copy per test (save writes into it)."""
    dst = tmp_path / "diagrams"
    shutil.copytree(served, dst)
    shutil.copytree(served.parent / "arms", tmp_path / "arms")
    return dst


def client_of(root: Path, **kw: object) -> TestClient:
    config = ServeConfig(port=8765, root=root, **kw)  # type: ignore[arg-type]
    return TestClient(create_app(config), base_url=f"http://{HOST}")


class Page:
    """One websocket page: typed receive helpers."""

    def __init__(self, ws: object):
        self.ws = ws
        self.hello = self.json("hello")

    def recv(self) -> dict | bytes:
        msg = self.ws.receive()  # type: ignore[attr-defined]
        if msg.get("bytes") is not None:
            return msg["bytes"]
        return json.loads(msg["text"])

    def json(self, kind: str) -> dict:
        while True:
            m = self.recv()
            if isinstance(m, dict) and m["type"] == kind:
                return m
            if isinstance(m, dict) and m["type"] == "invalid" and kind != "invalid":
                raise AssertionError(f"refused: {m}")

    def send(self, **msg: object) -> None:
        self.ws.send_text(json.dumps(msg))  # type: ignore[attr-defined]

    def settle(self, gen: int, k: int | None = None) -> tuple[dict, dict | None, dict | None]:
        """The (progress, frame header+values, metrics) once generation ``gen`` stops (at
        tick ``k`` when given)."""
        frame = None
        while True:
            m = self.recv()
            if isinstance(m, bytes):
                head, values = decode_frame(m)
                if head.get("slot") == "live" and head["gen"] == gen:
                    frame = {"head": head, "values": values}
                continue
            if m["type"] == "invalid":
                raise AssertionError(f"refused: {m}")
            stopped = m["type"] == "progress" and m["gen"] == gen and not m["playing"]
            if stopped and (k is None or m["k"] == k):
                progress = m
                break
        if progress["k"] > 0:
            head, values = decode_frame(self.ws.receive_bytes())  # type: ignore[attr-defined]
            frame = {"head": head, "values": values}
        metrics = None
        if progress["k"] == progress["n"] and "pid" in self.hello["diagram"]["blocks"]:
            plots = [p["id"] for p in self.hello["diagram"]["plots"]]
            if "step" in plots:
                metrics = self.json("metrics")
        return progress, frame, metrics


def open_page(client: TestClient, name: str = "servo_step.toml") -> object:
    return client.websocket_connect(f"/ws?diagram={name}", headers={"host": HOST, "origin": ORIGIN})


def series(frame: dict, name: str) -> np.ndarray:
    return frame["values"][1 + frame["head"]["names"].index(name)]


# ----------------------------------------------------------------------------- open, edit


def test_open_sends_the_layout_and_the_first_run_equals_simulate(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        d = page.hello["diagram"]
        assert {b["name"] for b in d["layout"]["blocks"]} == {"ref", "pid", "servo", "load"}
        assert len(d["layout"]["connections"]) == 4
        assert any(c["feedback"] for c in d["layout"]["connections"])  # servo.theta -> pid
        kp = next(p for p in d["blocks"]["pid"]["params"] if p["key"] == "kp")
        assert kp["slider"]["log"]
        assert kp["value"] == pytest.approx(1691.24)
        gen = page.json("accepted")["gen"]
        progress, frame, metrics = page.settle(gen)
        assert progress["k"] == progress["n"] == 1000
        ref = simulate(load_diagram(root / "servo_step.toml"))
        np.testing.assert_array_equal(frame["values"][0], ref.time.astype(np.float32))
        np.testing.assert_allclose(
            series(frame, "servo.theta[0]"), ref["servo.theta"][:, 0].astype(np.float32), rtol=1e-6
        )
        m = step_metrics_of(ref, "ref.y", "servo.theta")
        assert metrics["overshoot"] == pytest.approx(m.overshoot, rel=1e-9)
        assert metrics["text"] == step_text(m)


def test_edit_reruns_with_the_value_and_stale_runs_are_dropped(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        for v in ("900", "1200"):  # the first is superseded at once
            page.send(op="edit", changes={"pid.kp": v})
        g1 = page.json("accepted")["gen"]
        g2 = page.json("accepted")["gen"]
        assert g2 == g1 + 1
        _, frame, metrics = page.settle(g2)
        assert frame["head"]["gen"] == g2
        ref = simulate(load_diagram(root / "servo_step.toml", {"pid.kp": 1200.0}))
        m = step_metrics_of(ref, "ref.y", "servo.theta")
        assert metrics["text"] == step_text(m)
        assert metrics["overshoot"] == pytest.approx(m.overshoot, rel=1e-9)


def test_a_bad_value_is_refused_at_its_field_with_the_loaders_message(root: Path) -> None:
    with pytest.raises(ConfigError) as loader:
        load_diagram(root / "servo_step.toml", {"pid.kp": -5.0})
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        page.send(op="edit", changes={"pid.kp": "-5"})
        bad = page.json("invalid")
        assert bad["key"] == "pid.kp"
        assert bad["message"] == loader.value.reason
        page.send(op="edit", changes={"pid.kp": "__import__('os')"})
        bad = page.json("invalid")
        assert bad["key"] == "pid.kp"
        assert "not a number" in bad["message"]
        page.send(op="edit", changes={"servo.mode": "warp"})
        bad = page.json("invalid")
        assert bad["key"] == "servo.mode"
        assert "warp" in bad["message"]
        page.send(op="edit", changes={"nosuch.kp": "1"})
        assert "no block" in page.json("invalid")["message"]
        # the last good run is still the page's: a later edit starts generation 2
        page.send(op="edit", changes={"pid.kp": "1500"})
        assert page.json("accepted")["gen"] == 2


def test_path_parameters_cannot_be_edited_from_the_page(root: Path) -> None:
    with client_of(root) as client, open_page(client, "arm_quintic.toml") as ws:
        page = Page(ws)
        page.send(op="edit", changes={"arm.model": "/etc/passwd"})
        bad = page.json("invalid")
        assert bad["key"] == "arm.model"
        assert "file" in bad["message"]


def test_a_failing_run_reports_one_line_and_the_server_keeps_serving(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        page.send(op="edit", changes={"pid.kp": "1e300"})
        gen = page.json("accepted")["gen"]
        err = page.json("run_error")
        assert err["gen"] == gen
        assert "\n" not in err["message"]
        with pytest.raises(SimulationError) as direct:
            simulate(load_diagram(root / "servo_step.toml", {"pid.kp": 1e300}))
        assert err["message"] == str(direct.value)
        page.send(op="edit", changes={"pid.kp": "1691.24"})
        _, _frame, metrics = page.settle(page.json("accepted")["gen"])
        assert metrics is not None
        assert math.isfinite(metrics["overshoot"])
        assert client.get("/api/diagrams").status_code == 200


def test_an_edit_that_would_change_the_signals_is_refused_and_the_run_kept(root: Path) -> None:
    # a vector of another length cannot take the edit's fast path (only the edited block
    # built): it goes through the whole diagram's check, which refuses it
    with client_of(root) as client, open_page(client, "arm_quintic.toml") as ws:
        page = Page(ws)
        gen = page.json("accepted")["gen"]
        page.settle(gen)
        page.send(op="edit", changes={"pid.kp": ["100", "200", "300"]})
        bad = page.json("invalid")
        assert bad["key"].startswith("pid")
        with pytest.raises(ConfigError):
            load_diagram(root / "arm_quintic.toml", {"pid.kp": [100.0, 200.0, 300.0]})
        sid = page.hello["session"]
        assert client.get(f"/api/s/{sid}/download?format=npz").status_code == 200


def test_frames_carry_the_shown_plots_series_and_an_opened_group(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        _, frame, _ = page.settle(page.json("accepted")["gen"])
        plots = page.hello["diagram"]["plots"]
        shown = {s[0] for p in plots if not p.get("lazy") for s in p["series"]}
        assert set(frame["head"]["names"]) == shown
        assert frame["head"]["complete"] is True
        page.send(op="view", open=["signals:pid"])
        _, opened, _ = page.settle(frame["head"]["gen"])
        assert "pid.u[0]" in opened["head"]["names"]
        ref = simulate(load_diagram(root / "servo_step.toml"))
        expected = ref["pid.u"][:, 0].astype(np.float32)
        np.testing.assert_allclose(series(opened, "pid.u[0]"), expected, rtol=1e-6)
        page.send(op="view", open=["nosuch"])
        assert page.json("invalid")["key"] == "view"


def test_the_arm_frames_are_sent_when_the_page_asks(root: Path) -> None:
    from cosim.robot.arm import Arm
    from cosim.robot.model import load_arm_model

    with client_of(root) as client, open_page(client, "arm_quintic.toml") as ws:
        page = Page(ws)
        gen = page.json("accepted")["gen"]
        page.settle(gen)
        page.send(op="arm")
        while True:
            m = page.recv()
            if isinstance(m, bytes) and decode_frame(m)[0]["kind"] == "arm":
                break
            assert not (isinstance(m, bytes) and decode_frame(m)[0]["kind"] == "traces")
        head, values = decode_frame(m)
        assert head["gen"] == gen
        ref = simulate(load_diagram(root / "arm_quintic.toml"))
        i = int(np.argmin(np.abs(ref.time - values[0][-1])))
        model = load_arm_model(root.parent / "arms" / "ur5e_motors.toml")
        tcp = Arm(model).frames(ref["arm.q"][i : i + 1])[0, -1, :3, 3]
        n = head["joints"] - 1
        got = [values[1 + head["names"].index(f"{c}{n}")][-1] for c in "xyz"]
        np.testing.assert_allclose(got, tcp, atol=1e-5)


def test_an_arm_request_while_the_last_is_computed_gets_the_newer_runs_frames(
    root: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The page asks for the arm's frames once per run and drops another run's: a request
    that arrives while the previous run's frames are computed is answered after them,
    with the frames of the run the page shows."""
    import threading
    import time

    from cosim.serve.page import PageSession

    real, release, asked = PageSession.arm_frames, threading.Event(), threading.Event()

    def held(self: PageSession, frames: int = 200) -> bytes | None:
        frame = real(self, frames)
        if not asked.is_set():  # the first run's frames are held until the test releases them
            asked.set()
            assert release.wait(60)
        return frame

    monkeypatch.setattr(PageSession, "arm_frames", held)
    with client_of(root) as client, open_page(client, "arm_quintic.toml") as ws:
        page = Page(ws)
        first = page.json("accepted")["gen"]
        page.settle(first)
        page.send(op="arm")
        assert asked.wait(60)
        page.send(op="edit", changes={"pid.kp": ["1000", "2000", "1000", "100", "100", "100"]})
        second = page.json("accepted")["gen"]
        page.settle(second)
        page.send(op="arm")  # while the first run's frames are still computed
        page.send(op="pause")
        page.json("paused")  # the server has read the request
        release.set()
        gens: list[int] = []
        for _ in range(600):  # a round trip each, until the newer run's frames came
            time.sleep(0.05)
            page.send(op="pause")
            while (m := page.recv()) and not (isinstance(m, dict) and m["type"] == "paused"):
                if isinstance(m, bytes) and decode_frame(m)[0]["kind"] == "arm":
                    gens.append(decode_frame(m)[0]["gen"])
            if second in gens:
                break
    assert gens == [first, second]


def test_plotly_is_served_gzipped_under_its_contents_name(root: Path) -> None:
    import gzip
    import time

    from cosim.serve.app import plotly_js

    with client_of(root) as client:
        html = client.get("/").text
        url = re.search(r'href="(/plotly-[0-9a-f]+\.min\.js)"', html).group(1)
        plain = plotly_js().read_bytes()
        for _ in range(200):  # gzipped in the background at start-up
            r = client.get(url, headers={"accept-encoding": "gzip"})
            if r.headers.get("content-encoding") == "gzip":
                break
            time.sleep(0.05)
        assert r.headers["content-encoding"] == "gzip"
        assert "immutable" in r.headers["cache-control"]
        assert r.content == plain  # httpx decodes it
        assert len(gzip.compress(plain)) < len(plain) / 2
        r = client.get(url, headers={"accept-encoding": "identity"})
        assert "content-encoding" not in r.headers
        assert r.content == plain


# ----------------------------------------------------------------------------- tuning


def test_tune_gives_the_tuners_gains_and_python_controls_margins(root: Path) -> None:
    import control

    from cosim.servo import continuous_pid, tune

    J = B = 101.0**2 * 1e-4  # N² Jm, N² Bm of servo_step.toml's bench servo
    plant = control.tf([1.0], [J, B, 0.0])
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.send(op="tune", block="pid", joint=0, crossover=5.0, phase_margin=55.0, form="pid")
        out = page.json("tuned")
    gains = tune(plant, 2 * math.pi * 5.0, 55.0, "pid")
    for k in ("kp", "ki", "kd", "tf"):
        assert out["gains"][k] == pytest.approx(getattr(gains, k), rel=1e-12)
    gm, pm, _, _wpc, wgc, _ = control.stability_margins(continuous_pid(gains) * plant)
    assert out["margins"]["phase_margin"] == pytest.approx(pm, abs=1e-6)
    assert out["margins"]["crossover"] == pytest.approx(wgc, abs=1e-6)
    assert out["margins"]["gain_margin"] == pytest.approx(gm, abs=1e-6)
    assert out["step"]["ys"]
    assert out["step"]["y"]


def test_apply_then_save_writes_the_gains_with_the_comments_kept(root: Path) -> None:
    path = root / "servo_step.toml"
    before = path.read_text()
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.send(op="tune", block="pid", joint=0, crossover=5.0, phase_margin=55.0, form="pid")
        out = page.json("tuned")
        page.send(op="apply", block="pid")
        _, _, metrics = page.settle(page.json("accepted")["gen"])
        ref = simulate(load_diagram(path, {f"pid.{k}": v for k, v in out["gains"].items()}))
        assert metrics["text"] == step_text(step_metrics_of(ref, "ref.y", "servo.theta"))
        page.send(op="save", block="pid")
        assert "wrote kp, ki, kd, tf" in page.json("saved")["message"]
    after = path.read_text()
    pid = tomllib.loads(after)["blocks"]["pid"]
    for k in ("kp", "ki", "kd", "tf"):
        assert pid[k] == pytest.approx(out["gains"][k], rel=1e-5)
    comments = [line for line in before.splitlines() if line.startswith("#")]
    assert comments
    assert comments == [line for line in after.splitlines() if line.startswith("#")]


# ----------------------------------------------------------------------------- run controls


def test_checkpoint_and_rollback_replay_the_trajectory_exactly(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        page.send(op="edit", changes={"pid.kp": "1500"})
        page.settle(page.json("accepted")["gen"])
        page.send(op="reset")  # the same values, paused at tick 0
        gen = page.json("accepted")["gen"]
        page.send(op="step", ticks=150)
        page.settle(gen, 150)
        page.send(op="checkpoint")
        cp = page.json("checkpoint")
        assert cp["k"] == 150
        page.send(op="step", ticks=200)
        _, first, _ = page.settle(gen, 350)
        page.send(op="rollback", id=cp["id"])
        _, back, _ = page.settle(gen, 150)
        assert back["head"]["k"] == cp["k"]
        page.send(op="step", ticks=200)
        _, again, _ = page.settle(gen, 350)
    assert again["head"]["k"] == first["head"]["k"] == 350
    np.testing.assert_array_equal(again["values"], first["values"])
    np.testing.assert_array_equal(back["values"], first["values"][:, :150])
    ref = simulate(load_diagram(root / "servo_step.toml", {"pid.kp": 1500.0}))
    np.testing.assert_allclose(
        series(first, "servo.theta[0]"), ref["servo.theta"][:350, 0].astype(np.float32), rtol=1e-6
    )


def test_fork_continues_from_the_checkpoint_with_other_gains(root: Path) -> None:
    path = root / "servo_step.toml"
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        page.send(op="reset")
        gen = page.json("accepted")["gen"]
        page.send(op="step", ticks=120)  # in the transient after the step at t = 0.1 s
        page.settle(gen, 120)
        page.send(op="checkpoint")
        cp = page.json("checkpoint")
        page.send(op="fork", id=cp["id"], changes={"pid.kp": "800"})
        _, frame, _ = page.settle(page.json("accepted")["gen"])
    k = cp["k"]
    base = simulate(load_diagram(path))
    theta = series(frame, "servo.theta[0]")
    assert len(theta) == 1001
    assert k == 120
    # before the checkpoint: the parent's run; after it: kp = 800 from the parent's state
    np.testing.assert_allclose(theta[:k], base["servo.theta"][:k, 0].astype(np.float32), rtol=1e-6)
    assert not np.allclose(theta[k + 50 :], base["servo.theta"][k + 50 :, 0], rtol=1e-4)
    assert np.all(np.isfinite(theta))
    # after it: what the core's own fork at tick 120 of a fresh run gives for kp = 800
    other = load_diagram(path, {"pid.kp": 800.0})
    run = Run(load_diagram(path)).step(k)
    ref = run.fork(replace={"pid": other.blocks["pid"]}).step().results()
    np.testing.assert_allclose(theta, ref["servo.theta"][:, 0].astype(np.float32), rtol=1e-6)


def test_a_fork_rolls_back_to_its_checkpoint_and_keeps_its_gains(root: Path) -> None:
    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        page.send(op="reset")
        gen = page.json("accepted")["gen"]
        page.send(op="step", ticks=300)
        page.settle(gen, 300)
        page.send(op="checkpoint")
        cp = page.json("checkpoint")
        page.send(op="fork", id=cp["id"], changes={"pid.kp": "800"})
        gen = page.json("accepted")["gen"]
        _, first, _ = page.settle(gen)
        page.send(op="rollback", id=cp["id"])  # the fork's checkpoint: the same point
        page.settle(gen, 300)
        page.send(op="run")
        _, again, _ = page.settle(gen)
    a, b = series(first, "servo.theta[0]"), series(again, "servo.theta[0]")
    assert len(a) == len(b) == 1001
    np.testing.assert_array_equal(a, b)  # the replay of the fork, bit for bit


def test_downloads_are_the_results_writers_files(root: Path) -> None:
    from cosim.core.results import Results

    with client_of(root) as client, open_page(client) as ws:
        page = Page(ws)
        page.settle(page.json("accepted")["gen"])
        sid = page.hello["session"]
        for fmt in ("npz", "csv", "mat"):
            r = client.get(f"/api/s/{sid}/download?format={fmt}")
            assert r.status_code == 200
            tmp = root / f"dl.{fmt}"
            tmp.write_bytes(r.content)
            got = Results.load(tmp)
            ref = simulate(load_diagram(root / "servo_step.toml"))
            np.testing.assert_allclose(got["servo.theta"], ref["servo.theta"], rtol=1e-12)
        png = client.get(f"/api/s/{sid}/figure?name=step_response&format=png")
        assert png.status_code == 200
        assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
        svg = client.get(f"/api/s/{sid}/figure?name=diagram&format=svg")
        assert svg.status_code == 200
        assert b"<svg" in svg.content
        assert client.get(f"/api/s/{sid}/download?format=pickle").status_code == 400


# ----------------------------------------------------------------------------- security


def test_a_wrong_host_header_is_refused(root: Path) -> None:
    with client_of(root) as client:
        assert client.get("/").status_code == 200
        r = client.get("/", headers={"host": "evil.example:8765"})
        assert r.status_code == 403
        assert "Host" in r.text
        r = client.get("/api/diagrams", headers={"host": "127.0.0.1:9999"})
        assert r.status_code == 403


def test_a_wrong_websocket_origin_is_refused(root: Path) -> None:
    from starlette.websockets import WebSocketDisconnect

    with client_of(root) as client:
        for headers in ({"host": HOST, "origin": "http://evil.example"}, {"host": HOST}):
            url = "/ws?diagram=servo_step.toml"
            with (
                pytest.raises(WebSocketDisconnect) as exc,
                client.websocket_connect(url, headers=headers),
            ):
                pass
            assert exc.value.code == 1008
        r = client.get("/api/diagrams", headers={"origin": "http://evil.example"})
        assert r.status_code == 403


@pytest.mark.parametrize(
    "name", ["../arms/ur5e.toml", "/etc/passwd", "..%2Farms%2Fur5e.toml", "sub/../../x.toml"]
)
def test_diagrams_outside_the_root_are_refused(root: Path, name: str) -> None:
    with client_of(root) as client, open_page(client, name) as ws:
        m = json.loads(ws.receive_text())
        assert m["type"] == "fatal"
        assert (
            "not one of" in m["message"]
            or "leaves the root" in m["message"]
            or ("not a diagram" in m["message"])
        )


def test_a_symlink_out_of_the_root_is_refused(root: Path, tmp_path: Path) -> None:
    outside = tmp_path / "outside.toml"
    shutil.copy(root / "servo_step.toml", outside)
    os.symlink(outside, root / "link.toml")
    with client_of(root) as client:
        assert "link.toml" not in client.get("/api/diagrams").json()["diagrams"]
        with open_page(client, "link.toml") as ws:
            m = json.loads(ws.receive_text())
    assert m["type"] == "fatal"
    assert "leaves the root" in m["message"]


def test_another_host_needs_a_token_and_the_cli_exits_2(root: Path, capsys) -> None:
    from cosim.cli import main

    with pytest.raises(ServeError, match="--token"):
        ServeConfig(host="0.0.0.0", port=8765, root=root)
    assert main(["serve", "--host", "0.0.0.0", "--root", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--token" in err


def test_with_a_token_every_request_must_carry_it(root: Path) -> None:
    with client_of(root, token="s3cret") as client:
        assert client.get("/").status_code == 403
        assert client.get("/?token=wrong").status_code == 403
        assert client.get("/?token=s3cret").status_code == 200
        assert client.get("/api/diagrams", headers={"x-cosim-token": "s3cret"}).status_code == 200
        assert client.get("/static/app.js").status_code == 200  # no data in the page's code
        with client.websocket_connect(
            "/ws?diagram=servo_step.toml&token=s3cret", headers={"host": HOST, "origin": ORIGIN}
        ) as ws:
            assert json.loads(ws.receive_text())["type"] == "hello"


def test_requests_and_messages_are_bounded(root: Path) -> None:
    with client_of(root) as client:
        r = client.post("/api/diagrams", content=b"x" * (65 * 1024))
        assert r.status_code == 413
        with open_page(client) as ws:
            page = Page(ws)
            page.send(op="edit", changes={"pid.kp": "1" * 70_000})
            assert page.json("invalid")["message"] == "message refused"
            page.send(op="edit", changes={"pid.kp": ["1"] * 65})
            assert "at most 64" in page.json("invalid")["message"]
            page.send(op="step", ticks=-3)
            assert page.json("invalid")["key"] == "ticks"


def test_decimation_keeps_every_columns_peaks() -> None:
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 8001)
    y = rng.normal(size=(8001, 3))
    y[4321, 1] = 50.0
    td, yd = decimate(t, y, 400)
    assert len(td) <= 800
    assert yd.shape[1] == 3
    assert yd.max(axis=0) == pytest.approx(y.max(axis=0))
    assert yd.min(axis=0) == pytest.approx(y.min(axis=0))
    assert np.all(np.diff(td) >= 0)


def test_importing_cosim_serve_loads_no_web_package() -> None:
    import subprocess
    import sys

    code = (
        "import sys, cosim.serve, cosim.serve.page, cosim.cli; "
        "print([m for m in ('starlette', 'uvicorn', 'plotly') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


del io
