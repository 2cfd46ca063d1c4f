"""`cosim sweep` end to end: the printout and files, one-line errors with exit code 2,
and Ctrl-C then --resume redoing nothing that finished."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.sweep import table as tbl

ROOT = Path(__file__).resolve().parents[2]
SERVO_STEP = ROOT / "models" / "diagrams" / "servo_step.toml"
SERVO_TF = ROOT / "models" / "diagrams" / "servo_tf.toml"


def test_a_sweep_prints_writes_and_draws(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["sweep", str(SERVO_STEP), "--grid", "pid.kp=1000:2000:500",
                 "--grid", "pid.kd=[40, 70]", "--set", "simulation.t_end=0.4", "--workers", "1",
                 "--out", str(tmp_path), "--best", "itae"])  # fmt: skip
    out = capsys.readouterr().out.splitlines()
    assert code == 0
    assert out[0] == f"sweep     servo_step ({SERVO_STEP}): 6 runs (grid 3 x 2), seed 0"
    assert out[1] == "signals   reference ref.y, actual servo.theta, torque servo.tau"
    # --workers 1: one supervised worker process, so a crashing run cannot end the sweep
    assert out[2].startswith("engine    local pool of 1 processes (")
    assert out[3] == (
        "mode      batched: every varied key is a parameter of a kernel block (3 runs per task)"
    )
    assert out[4].startswith("done      6 runs in ")
    assert out[4].endswith(": 6 ok, 0 failed")
    assert out[5] == f"table     {tmp_path / 'sweep.csv'}"
    t = tbl.read_table(tmp_path / "sweep.csv")
    itae = t.values("itae")
    best = min(range(6), key=lambda i: itae[i])
    kp, kd = t.values("pid.kp")[best], t.values("pid.kd")[best]
    assert out[6] == f"best      run {best} by itae = {itae[best]:.6g}: pid.kp={kp}, pid.kd={kd}"
    assert out[7] == f"figures   {tmp_path / 'sweep_itae.png'}"
    assert (tmp_path / "sweep_itae.png").stat().st_size > 1000
    # a second sweep into the same directory must say what it does with the table
    code = main(["sweep", str(SERVO_STEP), "--grid", "pid.kp=[1000]", "--out", str(tmp_path)])
    assert code == 2
    assert capsys.readouterr().err == (
        f"cosim: error: {tmp_path / 'sweep.csv'} exists (an earlier sweep): --resume continues "
        "it, --overwrite starts again\n"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--grid", "pid.kpp=1:2:1"],
            "--grid pid.kpp: PID block 'pid' has no parameter 'kpp' (did you mean 'kp'?)",
        ),
        (["--grid", "pid.kp=1:2"], "--grid pid.kp=1:2: not a valid value ('1:2')"),
        (
            ["--random", "pid.kp=uniform(1, 2)"],
            "--random needs an explicit --seed S (every random draw is seeded)",
        ),
        (
            ["--grid", "pid.kp=[1]", "--best", "iso"],
            "--best iso: not a metric (did you mean 'ise'?); metrics: ise, iae, itae, "
            "max_error, overshoot, settling_time, peak_torque, tau_sq_integral, saturation_time",
        ),
        (
            ["--grid", "pid.kp=[1]", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"],
            "cosim sweep: argument --scheduler: not allowed with argument --workers "
            "(see 'cosim sweep --help')",
        ),
        (
            ["--grid", "pid.kp=[1]", "--scheduler", "not an address"],
            "--scheduler 'not an address': not a scheduler address (expected tcp://HOST:PORT)",
        ),
        (
            ["--grid", "pid.kp=[1]", "--reference", "ref.z"],
            f"{SERVO_STEP}: --reference ref.z: no such signal (did you mean 'ref.y'?)",
        ),
        (
            ["--grid", "pid.kp=[1]", "--workers", "0"],
            "cosim sweep: argument --workers: must be an integer >= 1, got 0 "
            "(see 'cosim sweep --help')",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["sweep", str(SERVO_STEP), "--out", str(tmp_path), *args])
    assert code == 2
    assert capsys.readouterr().err == f"cosim: error: {message}\n"


def test_an_unreachable_scheduler_is_one_line_within_seconds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"  # nobody listens there
    start = time.monotonic()
    code = main(["sweep", str(SERVO_STEP), "--grid", "pid.kp=[1000]",
                 "--set", "simulation.t_end=0.1", "--scheduler", address,
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"cosim: error: --scheduler {address}: no Dask scheduler answered within 3 s ("
    )
    assert err.count("\n") == 1
    assert time.monotonic() - start < 30


def test_help_lists_the_syntax(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "start:stop:step (stop included when on the grid)" in text
    assert "cosim sweep models/diagrams/servo_step.toml --grid pid.kp=500:2500:100" in text


@pytest.mark.slow
def test_ctrl_c_then_resume_redoes_nothing_that_finished(tmp_path: Path) -> None:
    """SIGINT to a `cosim sweep` process mid-sweep: exit 130, the table keeps the finished
    runs; `--resume` runs only the others (the log has one line per run) and the table is
    the one of an uninterrupted sweep."""
    out = tmp_path / "cut"
    args = [sys.executable, "-m", "cosim", "sweep", str(SERVO_TF),
            "--grid", "ctl.num[1]=1000:1398:2", "--workers", "1", "--batch", "off",
            "--chunk", "5", "--no-plot"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([*args, "--out", str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    table = out / tbl.TABLE
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if table.exists() and len(table.read_text().splitlines()) > 40:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "sweep interrupted (Ctrl-C) after " in stderr
    assert stderr.rstrip().endswith(
        f"of 200 runs; the table in {table} keeps them; --resume continues it"
    )
    kept = tbl.read_table(table)
    done = len(kept.rows)
    assert 40 <= done < 200
    assert sorted(kept.values("index")) == list(range(done))  # a serial sweep: a prefix
    resumed = subprocess.run([*args, "--out", str(out), "--resume"], env=env, capture_output=True,
                             text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"done      200 runs ({done:,} kept from the table)" in resumed.stdout
    log = (out / tbl.LOG).read_text().splitlines()[1:]
    indices = sorted(int(line.split(",")[0]) for line in log)
    assert indices == list(range(200))  # every run executed exactly once
    fresh = tmp_path / "fresh"
    subprocess.run(
        [*args, "--out", str(fresh)], env=env, check=True, capture_output=True, timeout=300
    )
    assert table.read_bytes() == (fresh / tbl.TABLE).read_bytes()


def test_tune_search_prints_both_designs_and_writes_the_searched_gains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import tomllib

    from cosim.config import load_diagram
    from cosim.core.master import simulate

    diagram = tmp_path / "servo_step.toml"
    diagram.write_text(SERVO_STEP.read_text())
    code = main(["tune", "--plant", "[1] / [1.0201, 1.0201, 0]", "--crossover", "10",
                 "--type", "pid", "--search", str(diagram), "--method", "grid",
                 "--evaluations", "50", "--no-plot", "--write", str(diagram)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert (
        f"search    grid on {diagram}, block 'pid': minimise itae subject to overshoot <= 5 %"
        in out
    )
    table = out[out.index("loop shaping") :].splitlines()
    searched = {row.split()[0]: float(row.split()[2]) for row in table[1:5]}
    assert table[-3].split()[:3] == ["constraints", "not", "met"]  # the loop-shaping design
    assert table[-3].split()[3] == "met"
    written = tomllib.loads(diagram.read_text())["blocks"]["pid"]
    for k in ("kp", "ki", "kd", "tf"):
        assert written[k] == pytest.approx(searched[k], rel=1e-5)
    res = simulate(load_diagram(diagram), engine="compiled")
    y = res["servo.theta"][:, 0]
    assert 100 * (y.max() - 0.1) / 0.1 <= 5.0 + 1e-3  # (gains written to 6 digits)


def test_tune_search_needs_one_loop_and_a_pid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["tune", "--joint", "all", "--search", str(SERVO_STEP), "--no-plot"])
    assert code == 2
    assert (
        capsys.readouterr().err
        == "cosim: error: --search tunes one loop: give --joint J or --plant\n"
    )
    code = main(["tune", "--plant", "1/(s+1)", "--search", str(SERVO_STEP), "--block", "servo"])
    assert code == 2
    assert capsys.readouterr().err == (
        f"cosim: error: --search {SERVO_STEP}: block 'servo' is a ServoPlant, not a PID\n"
    )
