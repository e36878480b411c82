"""The one stepping loop of every mode.

:func:`run` takes a stepper (an actuation made runnable, :mod:`rich_ocp.sim.actuation`), the
log it writes into, monitors and recorders, and steps from ``k0`` (negative: the settling
phase before the plan) to the plan's end:

* per step: the actuation's Python hook (every ``hook_every`` steps from the first, e.g.
  object mode's IK posture), then one stepper call — command, physics, post — which writes the step's row;
* every ``check_every`` steps, and at once when the physics step reports an instability,
  each :class:`Monitor` reads the rows since its last check and returns the first failing
  row, if any; the run then stops and the log ends at that row, so a failure is reported at
  the step it happened, not at the next check;
* ``frames_every`` steps a qpos snapshot (renders), ``progress(n)`` every 100 steps.

Monitors are small objects with explicit inputs (log rows) and outputs (row, status,
reason); the failure statuses are those of :data:`rich_ocp.sim.schema.STATUS_CODES`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["Monitor", "Failure", "LoopResult", "run", "UnstableMonitor", "TipDropMonitor", "ThresholdRunMonitor"]


@dataclass(frozen=True)
class Failure:
    row: int            # log row of the failure
    status: str         # 'dropped', 'slip', 'unstable'
    reason: str


class Monitor:
    """Checks log rows ``[start, stop)``; returns the first :class:`Failure` or None."""

    def check(self, log: np.ndarray, start: int, stop: int) -> Failure | None:  # pragma: no cover
        raise NotImplementedError


def _t(log, i) -> float:
    return float(log["t"][i])


class UnstableMonitor(Monitor):
    """``flags`` set by the stepper: a MuJoCo instability warning or a non-finite state."""

    def check(self, log, start, stop):
        f = log["flags"][start:stop]
        bad = np.flatnonzero(f > 0)
        if not bad.size:
            return None
        i = start + int(bad[0])
        why = "non-finite state" if int(f[bad[0]]) & 2 else "a MuJoCo instability warning (bad qacc/qpos/qvel, or a full contact/constraint buffer)"
        return Failure(i, "unstable", f"{why} at t = {_t(log, i):.3f} s")


class TipDropMonitor(Monitor):
    """The tip farther than ``limit_mm`` from where it should be: the pen is dropped."""

    def __init__(self, limit_mm: float, what: str):
        self.limit, self.what = float(limit_mm), what

    def check(self, log, start, stop):
        sl = slice(start, stop)
        e = np.sqrt(sum((log[f"tip_{a}"][sl] - log[f"tip_des_{a}"][sl]) ** 2 for a in "xyz")) * 1e3
        bad = np.flatnonzero(~(e <= self.limit))
        if not bad.size:
            return None
        i = start + int(bad[0])
        return Failure(i, "dropped", f"tip error {e[bad[0]]:.2f} mm > {self.what} {self.limit:g} mm "
                                     f"at t = {_t(log, i):.3f} s")


class ThresholdRunMonitor(Monitor):
    """``values(log, slice) > limit`` for more than ``n_max`` consecutive rows (``n_max`` 0: at
    once) fails with ``status`` and ``message(value, row)``."""

    def __init__(self, values: Callable[[np.ndarray, slice], np.ndarray], limit: float, n_max: int, status: str,
                 message: Callable[[float, float], str], only_writing: bool = False):
        self.values, self.limit, self.n_max = values, float(limit), int(n_max)
        self.status, self.message, self.only_writing = status, message, only_writing
        self.run = 0

    def check(self, log, start, stop):
        v = self.values(log, slice(start, stop))
        over = v > self.limit
        if self.only_writing:
            over &= log["writing"][start:stop] > 0.5
        for j, o in enumerate(over):
            self.run = self.run + 1 if o else 0
            if self.run > self.n_max:
                i = start + j
                return Failure(i, self.status, f"{self.message(float(v[j]), self.run)} at t = {_t(log, i):.3f} s")
        return None


@dataclass
class LoopResult:
    n_rows: int                       # rows logged (the failing row included)
    status: str = "ok"
    reason: str = ""
    frames_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frames_qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    wall_s: float = 0.0
    cpu_s: float = 0.0


def run(stepper, data, log: np.ndarray, *, k0: int, n_steps: int, monitors: Sequence[Monitor] = (),
        check_every: int = 100, frames_every: int = 0, progress: Callable[[int], None] | None = None,
        hook: Callable[[int, Any, np.ndarray], None] | None = None, hook_every: int = 0) -> LoopResult:
    """Step ``k = k0 .. k0 + n_steps − 1`` (see the module docstring)."""
    frames_t: list[float] = []
    frames_q: list[np.ndarray] = []
    step = stepper.step
    state = stepper.state
    checked = 0
    status, reason = "ok", ""
    n_rows = n_steps
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    flags_col = log["flags"]
    for i in range(n_steps):
        k = k0 + i
        if hook_every and i % hook_every == 0:
            hook(k, data, state)
        flags = step(k)
        if flags:
            flags_col[i] = flags
        if frames_every and k >= 0 and k % frames_every == 0:
            frames_t.append(float(log["t"][i]))
            frames_q.append(data.qpos.copy())
        if flags or i - checked + 1 >= check_every or i == n_steps - 1:
            fail = None
            for mon in monitors:
                f = mon.check(log, checked, i + 1)
                if f is not None and (fail is None or f.row < fail.row):
                    fail = f
            checked = i + 1
            if fail is None and flags & 2:
                # a non-finite state ends every run, monitored or not: MuJoCo stepping on NaN
                # (a pen flown off a frozen grip) can take the process down
                fail = UnstableMonitor().check(log, i, i + 1)
            if fail is not None:
                status, reason, n_rows = fail.status, fail.reason, fail.row + 1
                break
        if progress is not None and k >= 0 and k % 100 == 99:
            progress(100)
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    nt = [t for t in frames_t if t <= float(log["t"][n_rows - 1])] if n_rows else []
    fq = np.array(frames_q[:len(nt)]) if nt else np.zeros((0, data.qpos.size))
    return LoopResult(n_rows, status, reason, np.array(nt), fq, wall, cpu)


# --------------------------------------------------------------------------------------
# A mode's run: log, stepper, loop, table
# --------------------------------------------------------------------------------------
@dataclass
class SimRun:
    """A simulation: the CSV table (pandas, :func:`rich_ocp.sim.schema.csv_columns`), the
    summary, qpos snapshots for rendering, the whole log (settling included) and the stepper
    (for the physics-only baseline of the benchmarks)."""

    rows: Any
    summary: dict
    frames_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frames_qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    log: np.ndarray | None = None
    stepper: Any = None
    scene: Any = None
    data0: Any = None        # the MjData at the first step (benchmarks replay the physics from it)


class Session:
    """A mode's scene, compiled law and stepper, built once and run along any number of
    reference tables (each run starts from the same initial MuJoCo state and internal state):
    the disturbance search and the claims' sensitivity runs reuse one session."""

    def __init__(self, scene, data, act, monitors: Sequence[Monitor], *, n_sub: int, lp: str, frames_hz: float,
                 control_hz: float, record: bool = False, check_every: int = 100):
        import mujoco

        from rich_ocp.sim.actuation import make_stepper
        from rich_ocp.sim.schema import log_dtype

        self.mj, self.scene, self.data, self.act = mujoco, scene, data, act
        self.monitors, self.check_every = list(monitors), int(check_every)
        self.frames_every = max(1, int(round(control_hz / frames_hz))) if frames_hz > 0 else 0
        self.state0 = np.asarray(act.state0, float).copy()
        self.data0 = mujoco.MjData(scene.model)
        mujoco.mj_copyData(self.data0, scene.model, data)
        self.log = np.zeros(act.n_steps, dtype=log_dtype(act.mode))
        self.stepper = make_stepper(scene.model, data, act, self.log, n_sub, lp=lp, record=record)
        self.stepper.data0 = self.data0
        self._first = True

    def run(self, ref: np.ndarray | None = None, k0: int | None = None, progress=None,
            monitors: Sequence[Monitor] | None = None) -> tuple[LoopResult, np.ndarray]:
        """One run along ``ref`` (rows ``k = k0 ..``; default: the actuation's own table).
        Returns the loop's result and the log cut at its last row."""
        if ref is None:
            ref, k0 = self.act.ref, self.act.k0
        if not self._first:
            self.mj.mj_copyData(self.data, self.scene.model, self.data0)
            for mon in (monitors or self.monitors):
                if hasattr(mon, "run"):
                    mon.run = 0
        if not self._first or ref is not self.act.ref:
            self.stepper.reset(np.asarray(ref, float), self.state0, int(k0))
        self._first = False
        n = len(ref)
        log = self.log[:n]
        log.view(np.float64)[:] = np.nan
        res = run(self.stepper, self.data, log, k0=int(k0), n_steps=n, monitors=monitors or self.monitors,
                  check_every=self.check_every, frames_every=self.frames_every, progress=progress,
                  hook=self.act.hook, hook_every=self.act.hook_every)
        return res, log[:res.n_rows].copy()


    def advance(self, ref: np.ndarray, k0: int, n_steps: int) -> tuple[LoopResult, np.ndarray]:
        """Run the first ``n_steps`` rows of ``ref`` (from ``k0``) and make the state reached —
        MuJoCo's data and the law's internal state — the start of every later run, whose
        reference then begins at row ``k0 + n_steps``. Returns that run's result and log (a
        failure leaves the start where it was)."""
        res, log = self.run(np.asarray(ref, float)[:n_steps], k0)
        if res.status == "ok":
            self.mj.mj_copyData(self.data0, self.scene.model, self.data)
            self.state0 = np.asarray(self.stepper.state, float)[:len(self.state0)].copy()
        return res, log


def execute(scene, data, act, monitors: Sequence[Monitor], *, n_sub: int, lp: str, frames_hz: float,
            control_hz: float, progress=None, record: bool = False, check_every: int = 100):
    """Run actuation ``act`` once on ``scene`` from ``data``'s state: returns ``(LoopResult, log,
    stepper)`` with the log cut at the last row logged. ``record`` keeps the applied controls
    for the physics-only baseline (``stepper.data0`` is the initial state)."""
    ses = Session(scene, data, act, monitors, n_sub=n_sub, lp=lp, frames_hz=frames_hz, control_hz=control_hz,
                  record=record, check_every=check_every)
    res, log = ses.run(progress=progress)
    return res, log, ses.stepper
