"""Sweeps run in this process: every row against its own run computed directly (load the
diagram with the overrides, simulate, numpy), batched against per-run, failures,
fallbacks, key errors and resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim.config import load_diagram
from cosim.core.block import Block
from cosim.core.master import simulate
from cosim.errors import ConfigError
from cosim.sweep import table as tbl
from cosim.sweep.driver import prepare, run_sweep
from cosim.sweep.metrics import TORQUE, TRACKING
from cosim.sweep.spec import SpecError, make_sweep

ROOT = Path(__file__).resolve().parents[2]
SERVO_STEP = ROOT / "models" / "diagrams" / "servo_step.toml"
SERVO_TF = ROOT / "models" / "diagrams" / "servo_tf.toml"
SHORT = {"simulation.t_end": 0.4}


def _numpy_metrics(result, ref: str, act: str, tau: str) -> dict[str, float]:
    """ISE, IAE, ITAE, max error, peak torque, integral of tau^2 of one run, in numpy."""
    h = result.metadata["dt"] * result.metadata["decimation"]
    e = result[ref] - result[act]
    t = result.time - result.time[0]
    u = result[tau]
    return {
        "ise": h * float(np.sum(e[:-1] ** 2)),
        "iae": h * float(np.sum(np.abs(e[:-1]))),
        "itae": h * float(np.sum(t[:-1, None] * np.abs(e[:-1]))),
        "max_error": float(np.max(np.abs(e))),
        "peak_torque": float(np.max(np.abs(u))),
        "tau_sq_integral": h * float(np.sum(u[:-1] ** 2)),
    }


@pytest.mark.parametrize("batch", ["off", "auto"])
def test_every_row_is_its_own_run(batch: str) -> None:
    """Element and factor keys compose into the overrides a user would --set: each row's
    metrics equal numpy's on the run simulated directly with those overrides."""
    sweep = make_sweep(
        ["pid.kp*=[0.5, 1.5]", "pid.kd=[40.0, 70.0]"], ["servo.rotor_inertia=±20%"], 2, seed=3
    )
    p = prepare(SERVO_STEP, sweep, fixed=SHORT, batch=batch)
    assert p.batch == (batch == "auto")
    result = run_sweep(p)
    assert [r.index for r in result.rows] == list(range(8))
    cols = p.signals.columns
    assert cols == TRACKING + TORQUE
    for row in result.rows[::3]:
        factor, kd, inertia = row.values
        assert 0.8e-4 <= inertia < 1.2e-4
        overrides = {
            **SHORT,
            "pid.kp": 1691.24 * factor,
            "pid.kd": kd,
            "servo.rotor_inertia": inertia,
        }
        direct = simulate(load_diagram(SERVO_STEP, overrides), engine="compiled")
        expected = _numpy_metrics(direct, "ref.y", "servo.theta", "servo.tau")
        got = dict(zip(cols, row.metrics, strict=True))
        assert row.status == "ok"
        for name, value in expected.items():
            assert got[name] == pytest.approx(value, rel=1e-12), name


def test_batched_results_equal_per_run_results() -> None:
    """A Monte Carlo over plant and gains: the batched table equals the per-run table to
    1e-12 (in fact bit for bit)."""
    sweep = make_sweep(
        ["pid.kp=800:2400:800"], ["servo.rotor_inertia=±30%", "pid.ki=uniform(0, 9000)"], 5, seed=11
    )
    per_run = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT, batch="off"))
    batched = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT, batch="auto"), chunk=4)
    assert {r.mode for r in per_run.rows} == {"run"}
    assert {r.mode for r in batched.rows} == {"batch"}
    a = np.array([r.metrics for r in per_run.rows])
    b = np.array([r.metrics for r in batched.rows])
    assert a.shape == (15, 9)
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)
    assert np.array_equal(a, b, equal_nan=True)  # bit for bit, in fact
    assert [r.values for r in per_run.rows] == [r.values for r in batched.rows]
    assert np.ptp(a[:, 0]) > 0.1 * a[:, 0].mean()  # the runs differ: not a vacuous test


@pytest.mark.parametrize("batch", ["off", "auto"])
def test_failed_runs_are_rows_and_do_not_stop_the_sweep(batch: str) -> None:
    """A negative gain fails in the block's constructor (naming the key), a gain of 1e300
    overflows to inf in the loop (naming the block and tick); the other runs complete."""
    sweep = make_sweep(["pid.kp=[1000.0, -5.0, 1e300, 2000.0]"], [], None, None)
    result = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT, batch=batch))
    assert [r.status for r in result.rows] == ["ok", "failed", "failed", "ok"]
    assert result.rows[1].error == f"{SERVO_STEP}: blocks.pid.kp: must be >= 0, got -5.0"
    assert result.rows[2].error.startswith("block 'pid' output 'u' is ")
    # u = 1e299 at the step (tick 100); the plant's answer makes it -inf a tick later
    assert result.rows[2].error.endswith("is -inf at tick 101 (t = 0.101 s); 101 samples kept")
    assert all(np.isnan(result.rows[1].metrics))
    assert result.best("ise").index in (0, 3)


def test_same_failures_batched_and_per_run() -> None:
    sweep = make_sweep(["pid.kp=[1000.0, -5.0, 1e300, 2000.0]"], [], None, None)
    a = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT, batch="off"))
    b = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT, batch="auto"))
    assert [(r.status, r.error) for r in a.rows] == [(r.status, r.error) for r in b.rows]


def test_fallback_to_per_run_says_why() -> None:
    # a setting varies: the members of a batch share the settings
    p = prepare(SERVO_TF, make_sweep(["simulation.dt=[0.001, 0.002]"], [], None, None))
    assert not p.batch
    assert (
        p.mode
        == "per-run: simulation.dt is a run setting (the members of a batch share the settings)"
    )
    result = run_sweep(p)
    assert [r.status for r in result.rows] == ["ok", "ok"]
    # the controller's order changes: the batch refuses the variant, naming the block
    p = prepare(SERVO_TF, make_sweep(["ctl.num=[[80.0, 1500.0], [1500.0]]"], [], None, None))
    assert not p.batch
    assert p.mode.startswith("per-run: a batch refuses the variants (block 'ctl': ")
    result = run_sweep(p)
    assert [r.status for r in result.rows] == ["ok", "ok"]
    assert result.rows[0].metrics != result.rows[1].metrics
    p = prepare(SERVO_TF, make_sweep(["ctl.num[1]=[1500.0, 2000.0]"], [], None, None), batch="off")
    assert p.mode == "per-run (--batch off)"


class _Delay(Block):
    """A Python block (no kernels): y_k = u_{k-1}, state in Python."""

    def __init__(self, name: str, *, y0: float = 0.0, rate: int = 1):
        super().__init__(name, rate=rate)
        self.declare_parameter("y0", y0)
        self.y0 = float(y0)
        self.declare_input("u", 1)
        self.declare_output("y", 1, feedthrough=False)

    def initialize(self, t0: float) -> None:
        self.x = self.y0

    def outputs(self, k: int, t: float) -> None:
        self.out_ports["y"].value[0] = self.x

    def advance(self, k: int, t: float, h: float) -> None:
        self.x = float(self.in_ports["u"].value[0])


def test_a_python_block_runs_per_run(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from cosim.blocks import registry

    monkeypatch.setitem(registry.BLOCK_TYPES, "TestDelay", _Delay)
    text = SERVO_TF.read_text().replace('"ctl.y -> joint.u",', '"ctl.y -> d.u", "d.y -> joint.u",')
    text += '\n[blocks.d]\ntype = "TestDelay"\n'
    path = tmp_path / "delayed.toml"
    path.write_text(text)
    p = prepare(path, make_sweep(["ctl.num[1]=[1000.0, 1500.0]"], [], None, None))
    assert p.mode == "per-run: block 'd' (_Delay) has no kernels (a batch runs kernel blocks only)"
    rows = run_sweep(p).rows
    for row, kp in zip(rows, (1000.0, 1500.0), strict=True):
        direct = simulate(load_diagram(path, {"ctl.num": [80.0, kp]}))
        expected = _numpy_metrics(direct, "ref.y", "joint.y", "ctl.y")
        assert dict(zip(p.signals.columns, row.metrics, strict=True))["ise"] == pytest.approx(
            expected["ise"], rel=1e-12
        )


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (
            "pdi.kp=[1]",
            "--grid pdi.kp: unknown block 'pdi' (did you mean 'pid'?); blocks: ref, pid, servo, "
            "load",
        ),
        (
            "pid.kpp=[1]",
            "--grid pid.kpp: PID block 'pid' has no parameter 'kpp' (did you mean 'kp'?)",
        ),
        ("pid.kp[3]=[1]", "--grid pid.kp[3]: index 3 out of range (the value has 1 element)"),
        (
            "pid.u0*=[2]",
            "--grid pid.u0*: the diagram gives no value to edit (set it in the file or with --set)",
        ),
        (
            "simulation.tend=[1]",
            "--grid simulation.tend: unknown setting (did you mean 't_end'?); settings: t_end, "
            "dt, t0, scheme, record, decimation, extrapolation, algebraic_loops, "
            "loop_tolerance, loop_max_iterations, growth_limit, memory_limit",
        ),
        (
            "simulation.unit_timeout=[1, 2]",
            "--grid simulation.unit_timeout: the unit timeout bounds every run of the sweep; "
            "give it once (--unit-timeout, or simulation.unit_timeout in the file)",
        ),
    ],
)
def test_key_errors_word_for_word(grid: str, message: str) -> None:
    with pytest.raises(SpecError) as exc:
        prepare(SERVO_STEP, make_sweep([grid], [], None, None), probe=False)
    assert str(exc.value) == message


def test_a_bad_setting_value_fails_before_running() -> None:
    with pytest.raises(SpecError) as exc:
        prepare(SERVO_STEP, make_sweep(["simulation.dt=[-1.0]"], [], None, None), probe=False)
    assert str(exc.value) == (
        f"run 0 (simulation.dt=-1.0): {SERVO_STEP}: simulation.dt: must be > 0, got -1.0"
    )


def test_resume_runs_only_what_is_missing(tmp_path: Path) -> None:
    """An interrupted table (rows 0-4 of 9, the last line cut short) is resumed: only the
    missing runs execute (the log has one line per run), and the table equals a fresh run."""
    sweep = make_sweep(["pid.kp=800:2400:200"], [], None, None)
    p = prepare(SERVO_STEP, sweep, fixed=SHORT)
    full = run_sweep(p, out=tmp_path / "full")
    out = tmp_path / "cut"
    run_sweep(p, out=out, chunk=3)
    lines = (out / tbl.TABLE).read_text().splitlines(keepends=True)
    (out / tbl.TABLE).write_text("".join(lines[:6]) + lines[6][:10])  # header, rows 0-4, a cut row
    log = (out / tbl.LOG).read_text().splitlines()
    (out / tbl.LOG).write_text("\n".join(log[:6]) + "\n")  # the log of rows 0-4
    resumed = run_sweep(p, out=out, resume=True)
    assert resumed.executed == 4
    assert (out / tbl.TABLE).read_bytes() == (tmp_path / "full" / tbl.TABLE).read_bytes()
    indices = [int(line.split(",")[0]) for line in (out / tbl.LOG).read_text().splitlines()[1:]]
    assert sorted(indices) == list(range(9))  # each run executed once
    assert full.executed == 9
    # a different sweep is refused
    other = prepare(
        SERVO_STEP, make_sweep(["pid.kp=800:2400:400"], [], None, None), fixed=SHORT, probe=False
    )
    with pytest.raises(ConfigError) as exc:
        run_sweep(other, out=out, resume=True)
    assert str(exc.value).startswith(f"--resume: the sweep in {out} is another one (grid: ")


def test_the_table_files(tmp_path: Path) -> None:
    sweep = make_sweep(["pid.kp=[1000, 2000]", "pid.kd*=[0.5, 1.0]"], [], None, None)
    p = prepare(SERVO_STEP, sweep, fixed=SHORT)
    result = run_sweep(p, out=tmp_path)
    t = tbl.read_table(tmp_path / tbl.TABLE)
    assert t.columns == [
        "index",
        "seed",
        "pid.kp",
        "pid.kd*",
        "status",
        *TRACKING,
        *TORQUE,
        "error",
    ]
    assert t.values("pid.kp") == [1000, 1000, 2000, 2000]
    assert t.values("pid.kd*") == [0.5, 1.0, 0.5, 1.0]
    assert t.values("ise") == [r.metrics[0] for r in result.rows]  # exact round trip
    d = json.loads((tmp_path / tbl.DEFINITION).read_text())
    assert d["grid"] == ["pid.kp=[1000, 2000]", "pid.kd*=[0.5, 1.0]"]
    assert d["fixed_overrides"] == SHORT


ARM_QUINTIC = ROOT / "models" / "diagrams" / "arm_quintic.toml"


@pytest.mark.slow
def test_monte_carlo_over_the_payload_of_the_arm() -> None:
    """arm_quintic (UR5e, PID per joint, rigid drives) with the payload mass ±20 %: the
    conventions find planner.q / arm.q / servo.tau and watch the PID's clamped command;
    each row equals numpy's metrics of the run simulated directly with its payload, the
    saturation time included (the drives' limits lowered so that the PID clamps)."""
    lim = [22.0, 22.0, 22.0, 2.0, 2.0, 2.0]
    fixed = {"simulation.t_end": 0.6, "arm.payload_mass": 3.0, "pid.u_max": lim,
             "pid.u_min": [-v for v in lim]}  # fmt: skip
    sweep = make_sweep([], ["arm.payload_mass=±20%"], 3, seed=2)
    p = prepare(ARM_QUINTIC, sweep, fixed=fixed, batch="off")
    s = p.signals
    assert (s.reference, s.actual, s.torque, s.saturation) == (
        "planner.q",
        "arm.q",
        "servo.tau",
        "pid.u",
    )
    result = run_sweep(p)
    masses = [r.values[0] for r in result.rows]
    assert all(2.4 <= m < 3.6 for m in masses)
    for row in result.rows:
        direct = simulate(load_diagram(ARM_QUINTIC, {**fixed, "arm.payload_mass": row.values[0]}),
                          engine="compiled")  # fmt: skip
        expected = _numpy_metrics(direct, "planner.q", "arm.q", "servo.tau")
        u = direct["pid.u"][:-1]
        h = direct.metadata["dt"]
        at = np.any((u >= np.array(lim) * (1 - 1e-9)) | (u <= -np.array(lim) * (1 - 1e-9)), axis=1)
        expected["saturation_time"] = h * np.count_nonzero(at)
        got = dict(zip(s.columns, row.metrics, strict=True))
        for name, value in expected.items():
            assert got[name] == pytest.approx(value, rel=1e-12), name
    sat = result.metric("saturation_time")
    assert np.all(sat > 0.0)  # the lowered limits are reached
    assert np.ptp(result.metric("ise")) > 0  # the payload matters


def test_parquet_holds_the_csv_table(tmp_path: Path) -> None:
    """With pyarrow installed (optional), sweep.parquet has the CSV's rows, typed."""
    pq = pytest.importorskip("pyarrow.parquet")
    sweep = make_sweep(["pid.kp=[1000.0, -5.0, 2000.0]", "pid.kd*=[0.5, 1.0]"], [], None, None)
    result = run_sweep(prepare(SERVO_STEP, sweep, fixed=SHORT), out=tmp_path)
    assert result.parquet == tmp_path / tbl.PARQUET
    t = pq.read_table(result.parquet).to_pydict()
    csv_t = tbl.read_table(tmp_path / tbl.TABLE)
    assert t["index"] == csv_t.values("index")
    assert t["seed"] == csv_t.values("seed")
    assert t["pid.kp"] == csv_t.values("pid.kp")
    assert t["status"] == ["ok", "ok", "failed", "failed", "ok", "ok"]
    ise = [None if np.isnan(v) else v for v in csv_t.values("ise")]
    assert t["ise"] == ise
    assert t["error"][2].endswith("blocks.pid.kp: must be >= 0, got -5.0")
