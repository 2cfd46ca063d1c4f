"""One open page: its own diagram, its edits, its live run, checkpoints and tuning.

A :class:`PageSession` reads its diagram file itself (two pages never share a block),
keeps the page's edits as loader overrides (``{"block.param": value}``) and validates
every edit by the loader's own path (:func:`~cosim.config.loader.apply_overrides`, then
:func:`~cosim.config.loader.build_diagram`, whose blocks check their parameters), so a
value the TOML file could not hold is refused with the same message. Values from the
page are numbers, strings or lists of numbers (JSON), never code.

Runs go through :mod:`cosim.serve.session` (the one adapter to the core Run). Each edit
bumps the generation counter; an update computed for an older generation is dropped
(latest wins). The methods are called from worker threads and hold the session's lock.
"""

from __future__ import annotations

import dataclasses
import io
import math
import re
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.config.loader import DiagramSpec, apply_overrides, build_diagram, parse_diagram
from cosim.core.results import Results
from cosim.errors import CosimError, InputError
from cosim.serve.layout import diagram_layout
from cosim.serve.refused import RefusedError
from cosim.serve.session import Checkpoint, LiveRun
from cosim.serve.traces import COLUMNS, decimate_channels, encode_frame

#: Bounds per page: checkpoints kept, pinned runs, forks alive, elements of a vector edit.
MAX_CHECKPOINTS, MAX_PINNED, MAX_FORKS, MAX_ELEMENTS = 8, 4, 2, 64
#: The pixel columns a page may ask its traces decimated to.
MIN_COLUMNS, MAX_COLUMNS = 50, 4000
#: The share of the page's plot width one panel of a per-joint figure draws in: two
#: panels a row, 0.08 of the width between them (plots.js, ``drawPlot``).
PANEL_SHARE = 0.5 - 0.08 / 2
#: Units of common parameters (the block's own ``unit`` names its output).
PARAM_UNITS = {
    "kp": "out/rad", "ki": "out/(rad s)", "kd": "out s/rad", "tf": "s", "time": "s",
    "gear_ratio": "1", "rotor_inertia": "kg m^2", "motor_viscous": "N m s/rad",
    "torque_constant": "N m/A", "current_limit": "A", "torque_bandwidth": "Hz",
    "u_min": "N m", "u_max": "N m", "u0": "N m", "tau0": "N m", "q0": "rad",
    "durations": "s", "waypoints": "rad", "gear_stiffness": "N m/rad",
    "gear_damping": "N m s/rad", "coulomb": "N m", "coulomb_velocity": "rad/s",
    "payload_mass": "kg", "t_end": "s", "dt": "s",
}  # fmt: skip
#: Parameters whose slider is logarithmic (gains and time constants: positive, wide).
LOG_PARAMS = {"kp", "ki", "kd", "tf", "gain", "rotor_inertia", "motor_viscous", "torque_bandwidth"}
_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
NOMINAL_Q = (0.0, -1.2, 1.4, -1.6, -1.57, 0.0)


def parse_value(key: str, raw: Any, current: Any) -> Any:
    """A page value as the TOML loader would have it: a number (from a number or its
    text), a list of numbers, a bool or a string. Nothing is evaluated."""
    if isinstance(raw, list):
        if len(raw) > MAX_ELEMENTS:
            raise RefusedError(key, f"at most {MAX_ELEMENTS} values, got {len(raw)}")
        cur = current if isinstance(current, list) else [None] * len(raw)
        cur = cur + [None] * (len(raw) - len(cur))
        out = []
        for i, (r, c) in enumerate(zip(raw, cur, strict=False)):
            if isinstance(r, list):
                raise RefusedError(f"{key}[{i}]", "nested lists are edited in the file")
            out.append(parse_value(f"{key}[{i}]", r, c))
        return out
    if isinstance(raw, bool) or raw is None:
        if raw is None:
            raise RefusedError(key, "empty value")
        return raw
    if isinstance(raw, int | float):
        value: Any = raw
    elif isinstance(raw, str):
        text = raw.strip()
        if not text:
            raise RefusedError(key, "empty value")
        if isinstance(current, bool):
            if text not in ("true", "false"):
                raise RefusedError(key, f"must be true or false, got {text!r}")
            return text == "true"
        if isinstance(current, str):  # a word parameter (mode, method): the loader checks it
            if len(text) > 200:
                raise RefusedError(key, "too long")
            return text
        if not _NUMBER.match(text):
            raise RefusedError(key, f"not a number: {text!r}")
        value = float(text)
        if isinstance(current, int) and not isinstance(current, bool) and value.is_integer():
            value = int(value)
    else:
        raise RefusedError(key, f"unsupported value {raw!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise RefusedError(key, f"must be a finite number, got {value!r}")
    return value


def _slider(name: str, value: Any) -> dict[str, Any] | None:
    """The slider of a numeric value: a log range of two decades around a positive gain,
    else a linear range from the value."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    v = float(value)
    if name in LOG_PARAMS and v > 0:
        return {"log": True, "min": v / 10.0, "max": v * 10.0}
    span = max(abs(v), 1.0)
    return {"log": False, "min": v - span, "max": v + span}


@dataclass
class Update:
    """What one advance of the live run gives the page."""

    gen: int
    info: dict[str, Any]
    frame: bytes | None = None
    metrics: dict[str, Any] | None = None
    final: bool = False


@dataclass
class _Pinned:
    label: str
    frame: bytes


@dataclass
class _Tuned:
    gains: Any
    block: str
    joint: int | None


class PageSession:
    """One page's diagram and run (module docstring).

    Parameters
    ----------
    path
        The diagram file (already checked to be allowed by the server).
    engine
        The engine of the live runs (``"compiled"`` for the workbench).
    columns
        Pixel columns the traces are decimated to.
    """

    def __init__(self, path: Path, *, engine: str = "auto", columns: int = COLUMNS):
        self.path = path
        self.text = path.read_text(encoding="utf-8")
        self.spec: DiagramSpec = parse_diagram(self.text, file=path, base_dir=path.resolve().parent)
        self.engine, self.columns = engine, columns
        self.overrides: dict[str, Any] = {}
        self.lock = threading.RLock()
        self.gen = 0
        self.live: LiveRun | None = None
        self.playing = False
        self.step_target: int | None = None
        self.checkpoints: dict[int, Checkpoint] = {}
        self._next_checkpoint = 1
        self.pinned: list[_Pinned] = []
        #: the lazy plot groups the page shows (their series go into the frames too)
        self.open_groups: set[str] = set()
        #: the blocks of the page's edits, built alone (the fast path of :meth:`edit`)
        self._edited: dict[str, Any] = {}
        self._arm_cache: tuple[int, int, bytes] | None = None  # (gen, k, frame)
        self.forks: list[LiveRun] = []
        self.last_good: Results | None = None
        self.tuned: dict[str, _Tuned] = {}
        self.diagram = build_diagram(self.spec)  # checks the file; the layout's blocks
        self.layout = diagram_layout(self.diagram)
        self._plot_specs: list[dict[str, Any]] | None = None

    # ----------------------------------------------------------------- description

    def describe(self) -> dict[str, Any]:
        """The page's picture of the diagram: layout, parameters, plots, tuning."""
        blocks = {}
        for b in self.spec.blocks:
            cls = type(self.diagram.blocks[b.name])
            fixed = set(getattr(cls, "PATH_PARAMETERS", ()))
            params = []
            for key, value in self._params(b.name).items():
                if key == "unit":
                    continue
                vector = isinstance(value, list) and all(
                    isinstance(v, int | float) and not isinstance(v, bool) for v in value
                )
                params.append(
                    {
                        "key": key,
                        "value": value,
                        "unit": PARAM_UNITS.get(key, ""),
                        "editable": key not in fixed
                        and not (isinstance(value, list) and not vector),
                        "vector": vector,
                        "slider": [_slider(key, v) for v in value]
                        if vector
                        else _slider(key, value),
                    }
                )
            blocks[b.name] = {
                "type": b.type,
                "unit": b.params.get("unit", ""),
                "params": params,
            }
        return {
            "name": self.spec.name,
            "file": self.path.name,
            "layout": self.layout,
            "blocks": blocks,
            "plots": self._plots(),
            "pid": [b.name for b in self.spec.blocks if b.type == "PID"],
            "arm": self._arm_block() is not None,
            "n_joints": self._n_joints(),
            "nominal_q": list(self._nominal_q()),
        }

    def _params(self, block: str) -> dict[str, Any]:
        spec = next(b for b in self.spec.blocks if b.name == block)
        out = dict(spec.params)
        for key, value in self.overrides.items():
            head, _, param = key.partition(".")
            if head == block:
                out[param] = value
        return out

    def _arm_block(self) -> Any:
        for block in self.diagram.blocks.values():
            if type(block).__name__ == "ArmDynamics":
                return block
        return None

    def _n_joints(self) -> int:
        arm = self._arm_block()
        return int(arm.model.n) if arm is not None else 1

    def _nominal_q(self) -> tuple[float, ...]:
        arm = self._arm_block()
        if arm is None:
            return ()
        q0 = getattr(arm, "q0", None)
        return tuple(float(x) for x in q0) if q0 is not None else NOMINAL_Q[: arm.model.n]

    def _plots(self) -> list[dict[str, Any]]:
        """The figure groups of ``cosim run``: tracking, error, torques for an arm run,
        the step response for a servo step, every recorded signal by block (the page's
        diagram's: what it records does not change with the page's values)."""
        if self._plot_specs is None:
            self._plot_specs = self._make_plots()
        return self._plot_specs

    def _make_plots(self) -> list[dict[str, Any]]:
        from cosim.figures.tracking import REFERENCES, TORQUES

        names = self._recorded()
        plots: list[dict[str, Any]] = []
        ref = next((r for r in REFERENCES if r in names), None)
        if "arm.q" in names and ref is not None:
            # one panel per joint, each on its own scale, as cosim run's figures draw them
            n = names["arm.q"]
            panels = [f"joint {j + 1}" for j in range(n)]
            plots.append({"id": "tracking", "title": f"{ref} (dashed) vs arm.q", "unit": "rad",
                          "panels": panels,
                          "series": [[f"{ref}[{j}]", j, "ref"] for j in range(n)]
                          + [[f"arm.q[{j}]", j, "act"] for j in range(n)]})  # fmt: skip
            plots.append({"id": "error", "title": f"tracking error {ref} - arm.q", "unit": "mrad",
                          "panels": panels,
                          "series": [[f"error[{j}]", j, "act"] for j in range(n)]})  # fmt: skip
            tau = next((t for t in TORQUES if t in names), None)
            if tau is not None:
                plots.append({"id": "torques", "title": f"{tau} against the limits (dashed)",
                              "unit": "N m", "limits": self._limits(n), "panels": panels,
                              "series": [[f"{tau}[{j}]", j, "act"] for j in range(n)]})  # fmt: skip
        step = self._step_signals(names)
        if step is not None:
            ref_out = [[f"{step[0]}[0]", -1, "ref"], [f"{step[1]}[0]", 0, "act"]]
            plots.append({"id": "step", "title": f"step response {step[1]}", "unit": "",
                          "series": ref_out})  # fmt: skip
        by_block: dict[str, list[list[Any]]] = {}
        for name, width in names.items():
            blk = name.split(".", 1)[0]
            for j in range(width):
                by_block.setdefault(blk, []).append([f"{name}[{j}]", j, "act"])
        for blk, series in by_block.items():
            plots.append({"id": f"signals:{blk}", "title": f"{blk}: recorded signals",
                          "unit": "", "series": series, "lazy": True})  # fmt: skip
        return plots

    def _recorded(self) -> dict[str, int]:
        from cosim.core.master import recorded

        return recorded(self.diagram, self.spec.settings.record)

    @staticmethod
    def _step_signals(names: dict[str, int]) -> tuple[str, str] | None:
        from cosim.figures.response import STEP_SIGNALS

        for ref, out in STEP_SIGNALS:
            if ref in names and out in names:
                return ref, out
        return None

    def _limits(self, n: int) -> list[float]:
        arm = self._arm_block()  # the arm file's limits, as joint_torques draws them
        if arm is not None and np.all(np.isfinite(arm.model.tau_max)):
            return [float(v) for v in arm.model.tau_max][:n]
        return []

    # ----------------------------------------------------------------- edits and runs

    def check(self, overrides: dict[str, Any]) -> Any:
        """The diagram with ``overrides`` on top of the file, built (its blocks check every
        value as the TOML loader does); raises :class:`RefusedError` naming the field."""
        try:
            spec = apply_overrides(self.spec, overrides)
            diagram = build_diagram(spec)
            diagram.build()
        except CosimError as exc:
            key = getattr(exc, "key", None) or next(iter(overrides), "")
            key = key.removeprefix("blocks.")
            raise RefusedError(key, getattr(exc, "reason", None) or str(exc)) from None
        return diagram

    def edit(self, changes: dict[str, Any]) -> int:
        """Apply the page's ``{"block.param": value}`` edits and start a new live run.

        Returns the new generation. A refused value changes nothing (the last good
        results stay) and raises :class:`RefusedError`.
        """
        parsed = {}
        for key, raw in changes.items():
            head, dot, param = key.partition(".")
            if not dot or (head == "simulation" and param not in ("t_end", "dt")):
                raise RefusedError(key, "not an editable parameter")
            block = next((b for b in self.spec.blocks if b.name == head), None)
            if head != "simulation":
                if block is None:
                    raise RefusedError(key, f"no block '{head}'")
                cls = type(self.diagram.blocks[head])
                if param in getattr(cls, "PATH_PARAMETERS", ()):
                    raise RefusedError(key, "file paths are edited in the file, not the page")
                current = self._params(head).get(param)
            else:
                current = getattr(self.spec.settings, param)
            parsed[key] = parse_value(key, raw, current)
        with self.lock:
            merged = {**self.overrides, **parsed}
            edited = self._edited_blocks(merged, parsed)
            if edited is None:  # the whole diagram built and checked
                diagram = self.check(merged)
                self.overrides = merged
                self._edited = {}
                return self._start(diagram, key=next(iter(parsed)))
            self.overrides = merged
            self._edited = edited
            return self._start(self.diagram, edited, key=next(iter(parsed)))

    def _edited_blocks(self, merged: dict[str, Any], parsed: dict[str, Any]) -> Any:
        """The edit's fast path: when every new value has the shape of the value it
        replaces (a number for a number, a list of as many numbers), the edit cannot change
        the diagram's signals, and only the edited blocks are built again (by the loader,
        whose blocks check every value as for the TOML file); they replace the page's
        blocks in the run. None: the edit goes the whole way (:meth:`check`)."""
        heads = {key.partition(".")[0] for key in merged}
        if "simulation" in heads:
            return None
        types = {b.name: b.type for b in self.spec.blocks}
        for key, value in parsed.items():
            head = key.partition(".")[0]
            if types.get(head) == "Subsystem" or not _same_shape(value, self._current(key)):
                return None
        changed = {key.partition(".")[0] for key in parsed}
        rebuild = sorted(h for h in heads if h in changed or h not in self._edited)
        try:
            spec = apply_overrides(self.spec, merged)
            alone = dataclasses.replace(
                spec, blocks=tuple(b for b in spec.blocks if b.name in rebuild), connections=()
            )
            built = build_diagram(alone)
        except CosimError as exc:
            key = getattr(exc, "key", None) or next(iter(parsed), "")
            key = key.removeprefix("blocks.")
            raise RefusedError(key, getattr(exc, "reason", None) or str(exc)) from None
        return {h: built.blocks[h] if h in rebuild else self._edited[h] for h in sorted(heads)}

    def _run_args(self, checked: Any) -> tuple[Any, dict[str, Any]]:
        """The diagram and the replaced blocks of a run of ``checked`` (the page's diagram
        built with its overrides): the page's own diagram with the overridden blocks taken
        from ``checked`` (built once per page, not per edit), or ``checked`` itself when
        the run's settings are overridden."""
        heads = {key.partition(".")[0] for key in self.overrides}
        if "simulation" in heads:
            return checked, {}
        return self.diagram, {name: checked.blocks[name] for name in sorted(heads)}

    def _start(
        self,
        diagram: Any = None,
        replace: dict[str, Any] | None = None,
        *,
        play: bool = True,
        key: str | None = None,
    ) -> int:
        """A new live run: of ``diagram`` (the page's diagram built with its overrides,
        :meth:`check`), or of the page's diagram with the blocks ``replace``."""
        with self.lock:
            if diagram is None:  # the page's current values
                if not self.overrides:
                    diagram, replace = self.diagram, {}
                elif self._edited:  # (set only while no run setting is overridden)
                    diagram, replace = self.diagram, dict(self._edited)
                else:
                    diagram = self.check(self.overrides)
            if replace is None:
                base, replace = self._run_args(diagram)
            else:
                base = diagram
            self._finish_live()
            self.gen += 1
            try:
                self.live = LiveRun(base, engine=self.engine, replace=replace)
            except CosimError as exc:
                self.live = None
                why = key or next(iter(self.overrides), "")
                raise RefusedError(why, str(exc)) from None
            self.checkpoints.clear()
            self.playing, self.step_target = play, None
            return self.gen

    def restart(self, *, play: bool = True) -> int:
        """A new live run of the current values (the page's first run, "run" after the
        end; ``play=False``: "reset", paused at tick 0)."""
        return self._start(play=play)

    def _finish_live(self) -> None:
        # the previous run's traces are the page's: it keeps the last complete run's frame
        if self.live is not None:
            self.live.close()
            self.live = None

    def advance(self, gen: int, budget_s: float = 0.05, *, frame: bool = True) -> Update | None:
        """Step the live run for ``budget_s``; None when ``gen`` is stale or nothing runs.
        ``frame=False``: the traces only when the run stopped (streaming sends them at
        its own pace)."""
        with self.lock:
            live = self.live
            if gen != self.gen or live is None:
                return None
            ticks = None if self.step_target is None else max(0, self.step_target - live.k)
            ended = live.advance(budget_s, ticks)
            if ended:
                self.playing = False
                self.step_target = None
            return self.update(final=live.done, frame=frame or ended)

    def time_left(self) -> float:
        """The live run's wall time to its end at its latest pace [s] (inf: not known)."""
        live = self.live
        if live is None:
            return 0.0
        rate = live.pulse.tick_s
        return (live.n + 1 - live.k) * rate if rate > 0 else math.inf

    def update(self, *, final: bool = False, frame: bool = True) -> Update:
        """The page's view of the live run now: progress, traces, step metrics."""
        with self.lock:
            live = self.live
            assert live is not None
            info = live.info()
            info["playing"] = self.playing
            traces = self._frame(live, slot="live") if live.k > 0 and frame else None
            metrics = None
            if live.done and live.failure is None:
                res = live.results()
                self.last_good = res
                metrics = self._metrics(res)
            return Update(self.gen, info, traces, metrics, final)

    def pause(self) -> None:
        with self.lock:
            self.playing = False

    def play(self) -> bool:
        """Continue the live run to its end; False when it is at its end already."""
        with self.lock:
            if self.live is None or self.live.done:
                return False
            self.playing, self.step_target = True, None
            return True

    def step(self, ticks: int) -> None:
        """Run ``ticks`` more ticks, then pause."""
        if isinstance(ticks, bool) or not isinstance(ticks, int) or not 1 <= ticks <= 10**7:
            raise RefusedError("ticks", f"must be an integer in 1 .. 10000000, got {ticks!r}")
        with self.lock:
            if self.live is None or self.live.done:
                raise RefusedError("ticks", "the run is at its end: run it again first")
            self.playing, self.step_target = True, self.live.k + ticks

    def checkpoint(self) -> dict[str, Any]:
        with self.lock:
            if self.live is None or self.live.failure is not None:
                raise RefusedError("checkpoint", "no live run to checkpoint")
            if len(self.checkpoints) >= MAX_CHECKPOINTS:
                del self.checkpoints[min(self.checkpoints)]
            cid = self._next_checkpoint
            self._next_checkpoint += 1
            self.checkpoints[cid] = self.live.checkpoint()
            return {"id": cid, "k": self.checkpoints[cid].k, "t": self.checkpoints[cid].t}

    def rollback(self, cid: int) -> None:
        with self.lock:
            cp = self.checkpoints.get(cid)
            if cp is None or self.live is None:
                raise RefusedError("checkpoint", f"no checkpoint {cid}")
            self.playing, self.step_target = False, None
            self.live.rollback(cp)

    def fork(self, cid: int, changes: dict[str, Any]) -> int:
        """Continue the run from checkpoint ``cid`` with other values (``changes``): the
        fork becomes the live run; the parent stays alive (paused) among the forks."""
        with self.lock:
            cp = self.checkpoints.get(cid)
            if cp is None or self.live is None:
                raise RefusedError("checkpoint", f"no checkpoint {cid}")
            parsed = {k: parse_value(k, v, self._current(k)) for k, v in changes.items()}
            merged = {**self.overrides, **parsed}
            diagram = self.check(merged)
            replace = {name: diagram.blocks[name] for name in sorted(
                {key.partition(".")[0] for key in merged} - {"simulation"})}  # fmt: skip
            try:
                child = self.live.fork(cp, replace)
            except CosimError as exc:
                raise RefusedError(next(iter(changes), "checkpoint"), str(exc)) from None
            self.forks.append(self.live)
            while len(self.forks) > MAX_FORKS:
                self.forks.pop(0).close()
            self.overrides = merged
            self._edited = {}
            self.gen += 1
            self.live = child
            self.checkpoints = {cid: child.checkpoint()}  # the same point, of the fork
            self.playing, self.step_target = True, None
            return self.gen

    def _current(self, key: str) -> Any:
        head, _, param = key.partition(".")
        if not any(b.name == head for b in self.spec.blocks):
            raise RefusedError(key, f"no block '{head}'")
        return self._params(head).get(param)

    def pin(self) -> int:
        """Keep the last complete run's traces beside the live one."""
        with self.lock:
            if self.live is None or not self.live.done or self.live.failure is not None:
                raise RefusedError("pin", "pin a complete run")
            if len(self.pinned) >= MAX_PINNED:
                self.pinned.pop(0)
            label = ", ".join(f"{k}={_short(v)}" for k, v in self.overrides.items()) or "file"
            slot = f"pin{len(self.pinned)}"
            self.pinned.append(_Pinned(label, self._frame(self.live, slot=slot, label=label)))
            return len(self.pinned)

    def pinned_frames(self) -> list[bytes]:
        with self.lock:
            return [p.frame for p in self.pinned]

    def close(self) -> None:
        with self.lock:
            self.gen += 1
            self.playing = False
            if self.live is not None:
                self.live.close()
                self.live = None
            for f in self.forks:
                f.close()
            self.forks.clear()

    # ----------------------------------------------------------------- traces

    def view(self, open_groups: Any = None, columns: Any = None) -> None:
        """What the page shows: the lazy plot groups open (their series go into the
        frames from now on) and the pixel columns of its plots (the decimation)."""
        groups = open_groups if open_groups is not None else sorted(self.open_groups)
        if not isinstance(groups, list) or len(groups) > 64:
            raise RefusedError("view", "expected a list of plot groups")
        lazy = {p["id"] for p in self._plots() if p.get("lazy")}
        unknown = [g for g in groups if g not in lazy]
        if unknown:
            raise RefusedError("view", f"no lazy plot group {unknown[0]!r}")
        if columns is not None:
            if isinstance(columns, bool) or not isinstance(columns, int | float):
                raise RefusedError("columns", f"must be a number, got {columns!r}")
            columns = int(min(MAX_COLUMNS, max(MIN_COLUMNS, columns)))
        with self.lock:
            self.open_groups = set(groups)
            if columns is not None:
                self.columns = columns

    def _wanted(self) -> set[str]:
        """The series the page's plots draw: every shown group's, and the open lazy ones'."""
        out: set[str] = set()
        for plot in self._plots():
            if not plot.get("lazy") or plot["id"] in self.open_groups:
                out.update(s[0] for s in plot["series"])
        return out

    def _columns(self) -> int:
        """The pixel columns of the frames' traces: the page's plot width, or one panel's
        width when every plot drawn has its panels per joint (two side by side)."""
        shown = [p for p in self._plots() if not p.get("lazy") or p["id"] in self.open_groups]
        paneled = bool(shown) and all(len(p.get("panels") or ()) > 1 for p in shown)
        if paneled:
            return max(MIN_COLUMNS, int(self.columns * PANEL_SHARE))
        return self.columns

    def _frame(self, live: LiveRun, *, slot: str, label: str = "") -> bytes:
        """The binary frame of ``live``'s records: the recorded columns the page's plots
        show and, for an arm run, the tracking error [mrad], decimated for the screen."""
        res = live.results()
        t = np.asarray(res.time)
        wanted = self._wanted()
        cols = res.columns()
        index = [i for i, name in enumerate(cols) if name in wanted]
        names = [cols[i] for i in index]
        rows = np.asarray(res.data)[:, index].T  # channel-major: a copy of what is drawn
        from cosim.figures.tracking import REFERENCES

        ref = next((r for r in REFERENCES if r in res.names), None)
        if ref is not None and "arm.q" in res.names and "error[0]" in wanted:
            err = (np.asarray(res[ref]) - np.asarray(res["arm.q"])).T * 1e3
            names += [f"error[{j}]" for j in range(err.shape[0])]
            rows = np.concatenate([rows, err])
        td, yd = decimate_channels(t, rows, self._columns())
        header = {
            "kind": "traces",
            "slot": slot,
            "label": label,
            "gen": self.gen,
            "k": min(live.k, live.n),
            "n": live.n,
            "complete": bool(live.done and live.failure is None),
            "t_end": float(live.run.spec.t0 + live.n * live.run.spec.dt),
            "names": names,
        }
        return encode_frame(header, td, yd)

    def _metrics(self, res: Results) -> dict[str, Any] | None:
        """The step metrics of a servo step (the functions ``cosim run`` draws with)."""
        from cosim.figures.response import find_step_signals, step_metrics_of

        step = find_step_signals(res)
        if step is None:
            return None
        try:
            m = step_metrics_of(res, *step)
        except InputError:
            return None
        return {
            "rise_time": _finite(m.rise_time),
            "settling_time": _finite(m.settling_time),
            "overshoot": _finite(m.overshoot),
            "peak": _finite(m.peak),
            "text": step_text(m),
        }

    # ----------------------------------------------------------------- arm in 3-D

    def arm_frames(self, frames: int = 200) -> bytes | None:
        """The arm's joint origins (from ``fk`` frames of the recorded ``q``) at ``frames``
        times, and the TCP path: one binary frame (series ``x{i}``, ``y{i}``, ``z{i}`` of
        joint origin i, then the TCP ``tx``, ``ty``, ``tz``)."""
        with self.lock:
            arm = self._arm_block()
            live = self.live
            if arm is None or live is None or live.k == 0:
                return None
            gen, k = self.gen, live.k
            if self._arm_cache is not None and self._arm_cache[:2] == (gen, k):
                return self._arm_cache[2]
            res = live.results()
        from cosim.robot.arm import Arm

        q = np.asarray(res["arm.q"])
        t = np.asarray(res.time)
        idx = np.unique(np.linspace(0, len(t) - 1, min(frames, len(t))).round().astype(int))
        origins = Arm(arm.model).frames(np.ascontiguousarray(q[idx]))[:, :, :3, 3]  # (F, n+1, 3)
        series = []
        for i in range(origins.shape[1]):
            series += [origins[:, i, 0], origins[:, i, 1], origins[:, i, 2]]
        names = [f"{c}{i}" for i in range(origins.shape[1]) for c in "xyz"]
        header = {"kind": "arm", "joints": int(origins.shape[1]), "gen": gen, "names": names}
        frame = encode_frame(header, t[idx], series)
        with self.lock:
            self._arm_cache = (gen, k, frame)
        return frame

    # ----------------------------------------------------------------- tuning

    def tune(self, block: str, joint: int, crossover_hz: float, phase_margin: float,
             form: str, q: list[float] | None = None) -> dict[str, Any]:  # fmt: skip
        """Design the PID ``block``'s gains for ``joint`` (``cosim.servo.tune``) and the
        loop's picture: margins (python-control's ``stability_margins``), Bode, the
        continuous and sampled step responses."""
        from cosim.serve.tuning import design

        with self.lock:
            if block not in [b.name for b in self.spec.blocks if b.type == "PID"]:
                raise RefusedError("tune", f"no PID block '{block}'")
            diagram = self.check(self.overrides)
            params = self._params(block)
        out = design(diagram, self.spec, block, params, joint, crossover_hz, phase_margin,
                     form, q)  # fmt: skip
        with self.lock:
            self.tuned[block] = _Tuned(out.pop("_gains"), block, out["joint"])
        return out

    def apply_tuned(self, block: str) -> int:
        """Put the last tuned gains of ``block`` into the live diagram (a new run)."""
        with self.lock:
            tuned = self.tuned.get(block)
            if tuned is None:
                raise RefusedError("apply", f"tune '{block}' first")
            return self.edit(self._gain_changes(tuned))

    def _gain_changes(self, tuned: _Tuned) -> dict[str, Any]:
        g = tuned.gains
        keys = ["kp", "ki", "kd"] + (["tf"] if g.form in ("pd", "pid", "pidf") else [])
        params = self._params(tuned.block)
        changes: dict[str, Any] = {}
        n = self._n_joints()
        for k in keys:
            v = float(getattr(g, k))
            cur = params.get(k, 0.0)
            if tuned.joint is None:
                changes[f"{tuned.block}.{k}"] = v
                continue
            vec = list(cur) if isinstance(cur, list) else [cur] * n
            vec[tuned.joint] = v
            changes[f"{tuned.block}.{k}"] = vec
        return changes

    def save_gains(self, block: str) -> str:
        """Write ``block``'s current kp, ki, kd, tf into the diagram file with the writer of
        ``cosim tune --write`` (text edited in place, comments kept, atomic)."""
        from cosim.config.tomledit import edit_block, replace_file, toml_float

        with self.lock:
            params = self._params(block)
            new: dict[str, Any] = {}
            n = self._n_joints()
            for k in ("kp", "ki", "kd", "tf"):
                if k not in params:
                    continue
                v = params[k]
                new[k] = [toml_float(float(x)) for x in v] if isinstance(v, list) else (
                    toml_float(float(v)))  # fmt: skip
            text = self.path.read_text(encoding="utf-8")
            try:
                out = edit_block(text, block, new, n=n, where=f"save {self.path.name}")
            except CosimError as exc:
                raise RefusedError("save", str(exc)) from None
            replace_file(self.path, out)
            self.text = out
            return f"wrote {', '.join(new)} of [blocks.{block}] in {self.path.name}"

    # ----------------------------------------------------------------- downloads

    def download(self, fmt: str) -> tuple[bytes, str]:
        """The live run's results as npz, csv or mat (Results' own writers)."""
        if fmt not in ("npz", "csv", "mat"):
            raise RefusedError("format", f"must be npz, csv or mat, got {fmt!r}")
        with self.lock:
            if self.live is None or self.live.k == 0:
                raise RefusedError("download", "nothing recorded yet")
            res = self.live.results()
        with tempfile.TemporaryDirectory(prefix="cosim-serve-") as tmp:
            path = res.save(Path(tmp) / f"{self.spec.name}.{fmt}", fmt)  # type: ignore[arg-type]
            return path.read_bytes(), f"{self.spec.name}.{fmt}"

    def figure(self, name: str, fmt: str) -> tuple[bytes, str]:
        """A figure of the live run drawn by cosim.figures (PNG or SVG)."""
        if fmt not in ("png", "svg"):
            raise RefusedError("format", f"must be png or svg, got {fmt!r}")
        with self.lock:
            if self.live is None or self.live.k == 0:
                raise RefusedError("figure", "nothing recorded yet")
            res = self.live.results()
            diagram = self.check(self.overrides)
        from cosim.figures import style

        if name == "diagram":
            from cosim.figures.diagram import diagram_figure

            fig = diagram_figure(diagram)
        elif name == "step_response":
            from cosim.figures.response import find_step_signals, step_response

            step = find_step_signals(res)
            if step is None:
                raise RefusedError("figure", "no step response in this diagram")
            fig = step_response(res, *step)
        elif name in ("joint_tracking", "tracking_error", "joint_torques", "tcp_path"):
            from cosim.figures import tracking

            fig = getattr(tracking, name)(res)
        elif name == "signals":
            from cosim.figures.signals import plot_signals

            fig = plot_signals(res)
        else:
            raise RefusedError("figure", f"unknown figure {name!r}")
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt)
        del style
        return buf.getvalue(), f"{self.spec.name}_{name}.{fmt}"


def step_text(m: Any) -> str:
    """``rise 25.1 ms · settling 120 ms · overshoot 9.87 %`` (the step figure's words)."""
    from cosim.figures.response import _duration

    return (
        f"rise {_duration(m.rise_time)} · settling {_duration(m.settling_time)} · "
        f"overshoot {m.overshoot:.3g} %"
    )


def _same_shape(value: Any, current: Any) -> bool:
    """Whether ``value`` is a float like ``current`` or a list of as many floats (an
    edit that cannot change the diagram's structure: integers and words may size ports
    or choose modes)."""

    def real(x: Any) -> bool:
        return isinstance(x, float)

    if isinstance(value, list):
        return (
            isinstance(current, list)
            and len(value) == len(current)
            and all(real(v) and real(c) for v, c in zip(value, current, strict=True))
        )
    return real(value) and real(current)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _short(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ",".join(_short(x) for x in v[:3]) + (",…]" if len(v) > 3 else "]")
    return f"{v:.4g}" if isinstance(v, float) else str(v)


__all__ = ["PageSession", "RefusedError", "Update", "parse_value", "step_text"]
