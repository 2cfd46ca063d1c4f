"""``cosim tune``: design joint PID gains with python-control, check them sampled, write them.

Two kinds of plant:

* ``--arm ARM --joint J`` (default ``ur5e_motors``, every joint): the rigid linearisation
  of joint J at ``--q`` (:func:`cosim.servo.joint_plant`: ``1 / ((N²Jm + M_jj(q)) s² +
  N²Bm s)`` times the drive's torque-loop lag unless ``--no-torque-loop``);
* ``--plant "NUM / DEN"``: any proper transfer function in ``s`` (``"1 / (s+1)^3"``,
  ``"[1] / [1, 3, 3, 1]"``), parsed without ``eval``.

For each plant: :func:`cosim.servo.tune` at ``--crossover`` [Hz] and ``--phase-margin``,
then :func:`cosim.servo.evaluate` of the continuous loop and of the sampled loop at
``--dt`` (the discrete PID of docs/servo.md and the zero-order-hold plant); both are
printed, and the step response and Bode plot are drawn into ``--out``.

``--write DIAGRAM`` puts kp, ki, kd and tf (tf only for the forms with a derivative) into
the diagram's PID block (``[blocks.pid]``, or ``--block NAME``) by editing the file's text:
the values of existing keys are replaced, missing keys are added at the end of the table,
and every other byte stays as it was (comments, layout). ``--joint all`` writes one value
per joint (element by element into an existing array of that length, so a multi-line
array keeps its lines and comments); a single joint replaces its element of an existing
array (a scalar is first expanded to one value per joint; a missing ki/kd/tf counts as 0
for the other joints); ``--plant`` writes scalars. The edit is verified by parsing the new
text with ``tomllib`` (only those keys may differ) before the file is replaced, atomically.
Without ``--dt`` the sample period is the diagram's ``simulation.dt`` times the block's
``rate``, and the block's ``integrator`` and ``derivative`` methods are used unless given.
Nothing is written when a designed loop (continuous, or sampled) is unstable.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from cosim.cli._args import positive_int
from cosim.cli._paths import output_dir
from cosim.errors import CosimError, did_you_mean

_EPILOG = """examples:
  cosim tune --arm ur5e_motors --joint 2
  cosim tune --joint all --crossover 8 --write models/diagrams/arm_quintic.toml
  cosim tune --joint 5 --q 0,-1.2,1.4,-1.6,-1.57,0 --type pid --phase-margin 50 --dt 0.002
  cosim tune --plant "1 / (s+1)^3" --crossover 0.0828 --type pi --dt 0.1
  cosim tune --plant "[1] / [1.5, 5, 0]" --crossover 10 --no-plot

--crossover is in Hz (rad/s = 2 pi Hz); joints are numbered 1..n from the base, as in
the tables, or named as the arm file names them (--joint elbow is --joint 3 on the UR5e;
in Python, joint_plant(arm, 2, ...), joint_plant(arm, "joint 3", ...) and
joint_plant(arm, "elbow", ...) are that joint: docs/design.md). The design's target
is the crossover with at least the phase margin (as MATLAB's pidtune); when a form cannot
reach it the printout says so and shows what the design achieves.

exit codes: 0 designed (a target that could not be met is reported), 1 a designed loop is
unstable (continuous, or sampled at --dt; nothing is written), 2 bad file, key or argument.
"""

NOMINAL_Q = (0.0, -1.2, 1.4, -1.6, -1.57, 0.0)
DEFAULT_ARM = "ur5e_motors"
_GAIN_KEYS = ("kp", "ki", "kd", "tf")


class TuneError(CosimError):
    """A bad argument or diagram file of ``cosim tune`` (one line, exit 2)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "tune",
        help="design PID gains with control (joint of an arm, or any plant)",
        description="Design PID gains for a joint of an arm (its rigid linearisation at a "
        "configuration) or for a transfer function, at a target crossover and phase "
        "margin; print the gains with the continuous and the sampled loop's margins and "
        "step metrics, draw the step response and Bode plot, optionally write the gains "
        "into a diagram's PID block.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    what = p.add_argument_group("plant (an arm's joint, or --plant)")
    what.add_argument("--arm", help=f"arm file or shipped arm name (default: {DEFAULT_ARM})")
    what.add_argument(
        "--joint",
        help="joint number 1..n (counted from the base), the arm file's joint name (e.g. "
        "elbow), or 'all' (default: all)",
    )
    what.add_argument(
        "--q",
        type=_floats,
        metavar="Q",
        help="configuration [rad], n comma-separated angles "
        f"(default: {','.join(f'{x:g}' for x in NOMINAL_Q)})",
    )
    what.add_argument(
        "--no-torque-loop",
        action="store_true",
        help="leave the drive's torque-loop lag out of the joint plant",
    )
    what.add_argument(
        "--plant",
        metavar='"NUM / DEN"',
        help='a transfer function in s, e.g. "1 / (s+1)^3" or "[1] / [1, 3, 3, 1]"',
    )
    design = p.add_argument_group("design")
    design.add_argument(
        "--crossover",
        type=_number("> 0"),
        default=10.0,
        metavar="HZ",
        help="target gain crossover [Hz] (default: %(default)s)",
    )
    design.add_argument(
        "--phase-margin",
        type=_number("in (0, 180)"),
        default=60.0,
        metavar="DEG",
        help="minimum phase margin [deg] (default: %(default)s)",
    )
    design.add_argument(
        "--type",
        choices=("p", "pi", "pd", "pid", "pidf"),
        default="pidf",
        help="controller form (default: %(default)s; pid fixes the filter "
        "tf = Td/N, pidf chooses it)",
    )
    design.add_argument(
        "--ti-td",
        type=_number("> 0"),
        default=4.0,
        metavar="R",
        help="Ti/Td of the pid forms (default: %(default)s)",
    )
    design.add_argument(
        "--filter-ratio",
        type=_number("> 0"),
        default=10.0,
        metavar="N",
        help="N = Td/tf of the pd and pid forms (default: %(default)s)",
    )
    sampled = p.add_argument_group("sampled loop")
    sampled.add_argument(
        "--dt",
        type=_number("> 0"),
        metavar="DT",
        help="PID sample period [s] (default: the --write diagram's dt x "
        "the block's rate, else 0.001)",
    )
    sampled.add_argument(
        "--integrator",
        choices=("forward", "backward", "trapezoidal"),
        help="discrete integrator (default: the block's, else forward)",
    )
    sampled.add_argument(
        "--derivative",
        choices=("forward", "backward", "trapezoidal"),
        help="discrete derivative (default: the block's, else backward)",
    )
    out = p.add_argument_group("output")
    out.add_argument(
        "--robust",
        type=positive_int,
        default=0,
        metavar="N",
        help="also print the margins over N seeded random configurations",
    )
    out.add_argument("--seed", type=int, default=0,
                     help="seed of --robust and of --method differential-evolution "
                     "(default: 0)")  # fmt: skip
    out.add_argument(
        "--out",
        type=Path,
        default=Path("out/tune"),
        help="directory for the figures (default: %(default)s)",
    )
    out.add_argument("--no-plot", action="store_true", help="do not draw figures")
    out.add_argument(
        "--write",
        type=Path,
        metavar="DIAGRAM",
        help="write kp, ki, kd, tf into this diagram file's PID block",
    )
    out.add_argument(
        "--block", default="pid", help="the PID block's name in --write (default: %(default)s)"
    )
    _search_arguments(p)
    p.set_defaults(func=main)


def _search_arguments(p: argparse.ArgumentParser) -> None:
    """``--search DIAGRAM`` (cosim.sweep.search): gain search by simulation."""
    g = p.add_argument_group("gain search by simulation (cosim.sweep.search)")
    g.add_argument("--search", type=Path, metavar="DIAGRAM",
                   help="search the gains by simulating DIAGRAM (its PID --block), from the "
                   "design; print both designs with their simulated metrics; with --write, "
                   "write the searched gains")  # fmt: skip
    g.add_argument("--method", choices=("nelder-mead", "differential-evolution", "grid"),
                   default="nelder-mead", help="search method (default: %(default)s)")  # fmt: skip
    g.add_argument("--metric", default="itae",
                   help="the metric to minimise (default: %(default)s; the metrics of "
                   "cosim sweep)")  # fmt: skip
    g.add_argument("--max-overshoot", type=_number(">= 0"), default=5.0, metavar="PCT",
                   help="constraint: overshoot [%%] (default: %(default)s)")  # fmt: skip
    g.add_argument("--max-torque", type=_number("> 0"), metavar="NM",
                   help="constraint: peak torque of the diagram's torque signal")  # fmt: skip
    g.add_argument("--evaluations", type=positive_int, default=200, metavar="N",
                   help="at most about N simulations (default: %(default)s)")  # fmt: skip


# --------------------------------------------------------------------------- argument types


def _number(rule: str) -> Any:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if rule == "in (0, 180)":
            ok = math.isfinite(value) and 0.0 < value < 180.0
        else:
            ok = math.isfinite(value) and (value >= 0 if rule == ">= 0" else value > 0)
        if not ok:
            raise argparse.ArgumentTypeError(f"must be finite and {rule}, got {text}")
        return value

    return parse


def _floats(text: str) -> list[float]:
    body = text.strip()
    if body.startswith("[") and body.endswith("]"):
        body = body[1:-1]
    try:
        values = [float(x) for x in body.replace(" ", ",").split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated angles [rad], got {text!r}"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected finite comma-separated angles, got {text!r}")
    return values


# --------------------------------------------------------------------------- the command


@dataclass
class _Case:
    """One plant to design for."""

    label: str  # "joint 2", "plant"
    stem: str  # figure file stem
    plant: Any
    header: list[str]
    units: tuple[str, str] | None
    joint: int | None = None  # 0-based
    load: float = math.nan
    design: Any = None
    robust: Any = None


def main(args: argparse.Namespace) -> int:
    import numpy as np

    target = _read_target(args.write, args.block) if args.write is not None else None
    search = None
    if args.search is not None:
        from cosim.sweep.search import read_search_target

        search = read_search_target(args.search, args.block)
    given = target or search
    dt = args.dt if args.dt is not None else ((given.dt if given else None) or 0.001)
    integrator = args.integrator or (given.integrator if given else None) or "forward"
    derivative = args.derivative or (given.derivative if given else None) or "backward"
    if not args.no_plot:
        output_dir(args.out)
    cases, n_joints, arm = _cases(args)
    if search is not None and len(cases) != 1:
        raise TuneError("--search tunes one loop: give --joint J or --plant")
    if target is not None:
        check_write_width(target, cases, n_joints)

    from cosim.servo import evaluate, tune

    wc = 2.0 * math.pi * args.crossover
    for case in cases:
        gains = tune(
            case.plant,
            wc,
            args.phase_margin,
            args.type,
            ti_td_ratio=args.ti_td,
            filter_ratio=args.filter_ratio,
        )
        case.design = evaluate(
            case.plant, gains, dt, integrator=integrator, derivative=derivative, units=case.units
        )
        if args.robust and case.joint is not None:
            from cosim.servo import inertia_samples, load_robustness

            loads = inertia_samples(arm, case.joint, args.robust, seed=args.seed)
            case.robust = load_robustness(
                gains,
                arm,
                case.joint,
                np.sort(loads),
                torque_loop=not args.no_torque_loop,
                dt=dt,
                integrator=integrator,
                derivative=derivative,
            )
        print("\n".join(case.header))
        print(case.design.table())
        if case.robust is not None:
            print(f"robustness over {args.robust} random configurations (seed {args.seed}):")
            print(case.robust.table())
        print()
    searched = None
    if search is not None:
        from cosim.sweep.search import run_tune_search

        searched = run_tune_search(args, cases[0], search)
    if len(cases) > 1:
        print(_summary(cases))
    figures: list[Path] = []
    if not args.no_plot:
        from cosim.figures.servo import save_design_figures

        for case in cases:
            figures += save_design_figures(case.design, args.out, case.stem)
        print(f"figures   {', '.join(str(f) for f in figures)}")
    unstable = [
        c
        for c in cases
        if not c.design.continuous.stable
        or (c.design.sampled is not None and not c.design.sampled.stable)
    ]
    if unstable:
        which = "; ".join(_unstable_text(c) for c in unstable)
        note = " (nothing written)" if target else ""
        print(f"cosim: error: unstable closed loop: {which}{note}", file=sys.stderr)
        return 1
    if target is not None:
        if searched is not None:
            if not searched.best.feasible:
                print("cosim: error: the search found no design that meets the constraints "
                      "(nothing written)", file=sys.stderr)  # fmt: skip
                return 1
            _use_searched(cases[0], searched.best.gains)
        print(_write(target, cases, n_joints))
    return 0


def _unstable_text(case: _Case) -> str:
    """``joint 1 (1 / (...)), kp = ..., ...: sampled (dt = 50 ms) poles |z| > 1: ...``: the
    plant, the gains and the unstable poles of each loop that is unstable."""
    import numpy as np

    from cosim.servo import format_tf

    d = case.design
    g = d.gains
    gains = f"kp = {g.kp:.4g}, ki = {g.ki:.4g}, kd = {g.kd:.4g}, tf = {g.tf:.4g}"
    parts = []
    for loop in (d.continuous, d.sampled):
        if loop is None or loop.stable:
            continue
        poles = np.asarray(loop.poles)
        if loop.dt:
            bad = poles[np.abs(poles) >= 1.0 - 1e-12]
            where = f"sampled (dt = {loop.dt * 1e3:.4g} ms) poles |z| >= 1"
        else:
            bad = poles[poles.real >= 0.0]
            where = "continuous poles Re >= 0"
        shown = ", ".join(_complex(p) for p in sorted(bad, key=lambda p: (-abs(p), p.imag))[:4])
        more = f" (+{bad.size - 4} more)" if bad.size > 4 else ""
        parts.append(f"{where}: {shown}{more}")
    return f"{case.label} ({format_tf(case.plant)}) with {gains}: {'; '.join(parts)}"


def _complex(p: complex) -> str:
    if abs(p.imag) < 1e-12 * max(1.0, abs(p)):
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{'+' if p.imag >= 0 else '-'}{abs(p.imag):.4g}j"


def _use_searched(case: _Case, gains: dict[str, float]) -> None:
    """Put the searched gains in the case's design (what --write writes)."""
    g = replace(case.design.gains, **{k: v for k, v in gains.items() if k in _GAIN_KEYS},
                method="search")  # fmt: skip
    case.design = replace(case.design, gains=g)


def _cases(args: argparse.Namespace) -> tuple[list[_Case], int | None, Any]:
    if args.plant is not None:
        given = [
            o
            for o, v in (
                ("--arm", args.arm),
                ("--joint", args.joint),
                ("--q", args.q),
                ("--robust", args.robust or None),
            )
            if v is not None
        ]
        if given:
            raise TuneError(f"--plant cannot be combined with {', '.join(given)}")
        return [_plant_case(args.plant)], None, None
    from cosim.robot.model import load_arm_model
    from cosim.servo import format_tf, from_arm, joint_plant, link_inertia

    arm = load_arm_model(args.arm or DEFAULT_ARM)
    n = arm.n
    q = list(NOMINAL_Q) if args.q is None else args.q
    if len(q) != n:
        raise TuneError(f"--q: expected {n} angles [rad] for {arm.name}, got {len(q)}")
    joints = _joints(args.joint, arm)
    params = from_arm(arm)
    torque = not args.no_torque_loop
    qtext = "[" + ", ".join(f"{x:g}" for x in q) + "]"
    cases = []
    for j in joints:
        p = params.joint(j)
        M = link_inertia(arm, j, q)
        J, B = float(p.J), float(p.B)
        plant = joint_plant(arm, j, params=params, load_inertia=M, torque_loop=torque)
        lag = (
            f" x torque loop ({p.torque_bandwidth:g} Hz, zeta {p.torque_damping:g})"
            if torque
            else ""
        )
        header = [
            f"{arm.joint_label(j)} of {arm.name} ({arm.source}) at q = {qtext} rad",
            f"plant     1 / (J s^2 + B s){lag}: J = N^2 Jm + M_jj = {J:.4g} + {M:.4g} = "
            f"{J + M:.4g} kg m^2, B = N^2 Bm = {B:.4g} N m s/rad",
            f"          = {format_tf(plant)}",
        ]
        if not arm.has_motors:
            header.append(
                f"note      {arm.name} has no motor model: the plant is the bare "
                f"link inertia (use --arm {DEFAULT_ARM} for the reflected rotor)"
            )
        cases.append(
            _Case(
                arm.joint_label(j), f"joint{j + 1}", plant, header, ("N m", "rad"), joint=j, load=M
            )
        )
    return cases, n, arm


def _joints(text: str | None, arm: Any) -> list[int]:
    """The 0-based joints ``--joint`` names: a number 1..n, a joint name, or 'all'."""
    n = arm.n
    if text is None or text.strip().lower() == "all":
        return list(range(n))
    names = f", a joint name ({', '.join(arm.joint_names)})" if arm.joint_names else ""
    if text.strip() in arm.joint_names:
        return [arm.joint_names.index(text.strip())]
    try:
        j = int(text)
    except ValueError:
        raise TuneError(
            f"--joint: expected a joint number 1..{n}{names} or 'all', got {text!r}"
        ) from None
    if not 1 <= j <= n:
        raise TuneError(f"--joint {j}: the arm has {n} joints (1..{n}{names} or 'all')")
    return [j - 1]


def _plant_case(text: str) -> _Case:
    import control

    from cosim.errors import InputError
    from cosim.servo import format_tf
    from cosim.servo.expr import parse_tf

    try:
        num, den = parse_tf(text)
    except InputError as exc:
        raise TuneError(f"--plant {text!r}: {exc}") from None
    plant = control.tf(num, den)
    return _Case("plant", "plant", plant, [f"plant     {format_tf(plant)}"], None)


def _summary(cases: list[_Case]) -> str:
    from cosim.servo.analysis import aligned

    rows = [
        (
            "",
            "M_jj [kg m^2]",
            "kp",
            "ki",
            "kd",
            "tf [s]",
            "PM [deg]",
            "PM sampled",
            "overshoot sampled [%]",
            "target",
        )
    ]
    for c in cases:
        d = c.design
        g = d.gains
        s = d.sampled or d.continuous
        rows.append(
            (
                c.label,
                f"{c.load:.4g}",
                f"{g.kp:.4g}",
                f"{g.ki:.4g}",
                f"{g.kd:.4g}",
                f"{g.tf:.3g}",
                f"{d.continuous.margins.phase_margin:.3g}",
                f"{s.margins.phase_margin:.3g}" if s.stable else "UNSTABLE",
                f"{s.step.overshoot:.3g}" if s.stable else "-",
                "met" if g.met else "NOT met",
            )
        )
    return aligned(rows)


# --------------------------------------------------------------------------- --write


@dataclass
class _Target:
    path: Path
    block: str
    text: str
    dt: float | None
    integrator: str | None
    derivative: str | None
    width: int | None = None  # the PID's channels (None: the diagram does not say)


_WIDTH_KEYS = ("kp", "ki", "kd", "tf", "N", "b", "c", "u_min", "u_max", "kb", "u0")


def _pid_width(path: Path, block: str, spec: dict[str, Any]) -> int | None:
    """The number of channels of the PID block ``spec``: an array parameter's length, else
    the width the diagram's wiring gives it (built, not run); None when neither says."""
    for key in _WIDTH_KEYS:
        value = spec.get(key)
        if isinstance(value, list):
            return len(value)
    from cosim.config import load_diagram

    try:
        diagram = load_diagram(path)
        diagram.build()
        return diagram[block].out_ports["u"].width
    except CosimError:
        return None  # a diagram that does not build yet: the edit decides on its own


def _read_target(path: Path, block: str) -> _Target:
    """Read and check the --write diagram before anything is designed."""
    where = f"--write {path}"
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TuneError(f"{where}: no such file") from None
    except OSError as exc:
        raise TuneError(f"{where}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except UnicodeDecodeError:
        raise TuneError(f"{where}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise TuneError(f"{where}: malformed TOML: {exc}") from None
    blocks = data.get("blocks")
    if not isinstance(blocks, dict) or block not in blocks:
        names = list(blocks) if isinstance(blocks, dict) else []
        raise TuneError(
            f"{where}: no block '{block}' ([blocks.{block}]){did_you_mean(block, names)}"
        )
    spec = blocks[block]
    if not isinstance(spec, dict):
        raise TuneError(f"{where}: blocks.{block} is not a table")
    kind = spec.get("type")
    if kind is not None and kind != "PID":
        raise TuneError(f"{where}: block '{block}' is of type {kind!r}, not 'PID'")
    sim = data.get("simulation", {})
    dt = sim.get("dt") if isinstance(sim, dict) else None
    rate = spec.get("rate", 1)
    h = float(dt) * int(rate) if isinstance(dt, int | float) and isinstance(rate, int) else None
    methods = {
        k: spec.get(k) if isinstance(spec.get(k), str) else None
        for k in ("integrator", "derivative")
    }
    if not os.access(path, os.W_OK):
        raise TuneError(f"{where}: the file is not writable")
    width = _pid_width(path, block, spec)
    return _Target(path, block, text, h, methods["integrator"], methods["derivative"], width)


def check_write_width(target: _Target, cases: list[_Case], n: int | None) -> None:
    """Refuse a --write whose PID block has a width the designed joints cannot fill.

    A PID of the arm's ``n`` channels takes one joint's gains in that joint's channel; a
    one-channel PID (a single servo, e.g. ``servo_step``) takes one joint's gains as its
    scalars; any other width would widen or misplace the gains, so it is an error naming
    the width (checked before anything is designed).
    """
    width = target.width
    if width is None or cases[0].joint is None or width == n:
        return
    where = f"--write {target.path}: block '{target.block}'"
    channels = f"{width} channel{'s' if width != 1 else ''}"
    if len(cases) > 1:
        raise TuneError(f"{where} has {channels}, --joint all designs {n} joints (give --joint J)")
    if width != 1:
        raise TuneError(
            f"{where} has {channels}, neither 1 nor the arm's {n} joints: "
            f"no channel is joint {cases[0].joint + 1}"
        )


def _write(target: _Target, cases: list[_Case], n: int | None) -> str:
    # the writer is shared with cosim serve's "save" (cosim.config.tomledit)
    from cosim.config.tomledit import edit_block, replace_file, toml_float

    gains = [c.design.gains for c in cases]
    keys = [k for k in _GAIN_KEYS if k != "tf" or gains[0].form in ("pd", "pid", "pidf")]
    one_channel = target.width == 1 and cases[0].joint is not None and len(cases) == 1
    new: dict[str, Any] = {}  # key -> str (scalar) | list[str] (vector) | (index, str)
    for k in keys:
        vals = [toml_float(getattr(g, k)) for g in gains]
        if cases[0].joint is None or one_channel:
            new[k] = vals[0]
        elif len(cases) == n:
            new[k] = vals
        else:
            new[k] = (cases[0].joint, vals[0])
    text = edit_block(target.text, target.block, new, n=n, where=f"--write {target.path}")
    replace_file(target.path, text)
    if cases[0].joint is None:
        which = ""
    elif one_channel:
        which = f" (its one channel: joint {cases[0].joint + 1})"
    elif len(cases) == n:
        which = " (every joint)"
    else:
        which = f" (joint {cases[0].joint + 1})"
    return f"wrote     {', '.join(keys)} of [blocks.{target.block}]{which} in {target.path}"
