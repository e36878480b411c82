"""Actuations and their steppers: a mode's per-step law as data, run natively or in Python.

An :class:`Actuation` is what a mode (object, hand, OCP replay) does in one control step,
expressed as CasADi functions with fixed signatures, plus its data:

* ``lp_rows(qpos, qvel, qfrc_bias, sensordata, state, ref, par) -> (rows, aux)``: the per-step
  force LP's rows (:data:`rich_ocp.sim.schema.LP_ROWS`: ``M`` (n x 3, row-major), then ``b``)
  and what the command needs of the controller (optional: modes without a force LP);
* the LP ``max d s.t. M λ − W d ≥ b`` (:mod:`rich_ocp.sim.lp`), with the fallback weights when
  it is infeasible (and, with ``sim.force_objective: margin_then_min_force``, its second stage:
  the least total normal force that keeps ``d ≥ d* − ε |d*|``); its solution ``lp``
  (:data:`rich_ocp.sim.schema.LP_SOLUTION`) and status ``code``;
* ``command(qpos, qvel, qfrc_bias, sensordata, state, ref, par, aux, lp, code) -> (ctrl, xfrc,
  state', row)``: the controls (``ctrl`` of the actuators ``act``, ``xfrc_applied`` of the pen,
  :data:`rich_ocp.sim.schema.WRENCH`), the next internal state and the log row;
* ``post(state, acc, row) -> (state', row')`` after the physics steps, with ``acc`` the sums of
  the sensordata entries ``acc_idx`` over them (optional).

``ref`` is row ``k − k0`` of the actuation's reference table (the plan and whatever else the
mode needs per step), ``par`` its constant parameters, ``state`` its internal state (filters,
latched contact points, ...). Nothing else is hidden in the law, so a step is a pure function
of MuJoCo's data and these arrays. Each of them has a named layout
(:class:`rich_ocp.sim.schema.Layout`: ``state_layout``, ``ref_layout``, ``par_layout``,
``aux_layout``), through which the law reads and writes them; the steppers check the arrays
against them (:meth:`Actuation.check`), so a table of the wrong width fails loudly instead of
being read at the wrong places by the compiled step.

Steppers run one control step — command, ``n_sub`` physics steps, post — and log its row:
:class:`NativeStepper` (the default) compiles the three functions with the glue in
``native/step.c`` and the LP in ``native/lp.c`` into one shared library (cached on disk by
hash, :mod:`rich_ocp.core.codegen`) and runs a step in one call; :class:`PyStepper` does the same
in Python (the path without a C compiler, and the one that takes another LP solver such as
DAQP). Both give the same numbers (tests).
"""

from __future__ import annotations

import ctypes
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from rich_ocp.sim import lp as simplex
from rich_ocp.sim.schema import LP_ROWS, LP_SOLUTION, LP_STATUSES, N_LP_ROWS, WRENCH, Layout, LayoutError, log_columns

log = logging.getLogger(__name__)

__all__ = ["Actuation", "Symbols", "row_vector", "NativeStepper", "PyStepper", "make_stepper"]

NATIVE_DIR = Path(__file__).resolve().parent / "native"


def _padded(n: int) -> int:
    """The length of an input vector of ``n`` entries: the native glue takes no empty arrays."""
    return max(1, int(n))


@dataclass
class Actuation:
    """A mode's per-step law (see the module docstring)."""

    name: str
    mode: str
    command: Any
    state_layout: Layout
    ref_layout: Layout
    par_layout: Layout
    state0: np.ndarray
    par: np.ndarray
    ref: np.ndarray
    k0: int
    lp_rows: Any = None
    post: Any = None
    aux_layout: Layout | None = None
    act: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    pen_body: int = -1
    acc_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    W: np.ndarray = field(default_factory=lambda: np.zeros(N_LP_ROWS))
    W_fb: np.ndarray = field(default_factory=lambda: np.zeros(N_LP_ROWS))
    hook: Callable[[int, Any, np.ndarray], None] | None = None
    hook_every: int = 0
    min_force_eps: float | None = None     # sim.force_objective: margin_then_min_force (its epsilon)
    tie_delta: float | None = None         # sim.lp_tie_break: least_norm (its delta); None: the LP's vertex
    mu: float | None = None                # the friction coefficient of the LP's weights W (rich.lp_weights)

    @property
    def n_steps(self) -> int:
        return int(self.ref.shape[0])

    @property
    def n_aux(self) -> int:
        return self.aux_layout.size if self.aux_layout is not None else 0

    def check(self, ref=None, state0=None) -> None:
        """Raise :class:`rich_ocp.sim.schema.LayoutError` unless the initial state, the parameters
        and the reference table (or the given ones) fit the actuation's layouts."""
        ref = self.ref if ref is None else ref
        state0 = self.state0 if state0 is None else state0
        for arr, lay, what in ((state0, self.state_layout, "initial state"), (self.par, self.par_layout, "parameters")):
            lay.check(np.asarray(arr, float).reshape(-1), f"{self.name}: the {what}")
        ref = np.asarray(ref, float)
        if ref.ndim != 2:
            raise LayoutError(f"{self.name}: the reference table must be 2-D (rows x {self.ref_layout.size}), "
                              f"got shape {ref.shape}")
        self.ref_layout.check(ref, f"{self.name}: a reference row")


class Symbols:
    """The symbolic inputs of ``lp_rows``/``command`` for a model and an actuation's layouts."""

    def __init__(self, model, state: Layout, ref: Layout, par: Layout):
        import casadi as ca

        self.qpos = ca.SX.sym("qpos", model.nq)
        self.qvel = ca.SX.sym("qvel", model.nv)
        self.bias = ca.SX.sym("qfrc_bias", model.nv)
        self.sens = ca.SX.sym("sensordata", _padded(model.nsensordata))
        self.state = ca.SX.sym("state", _padded(state.size))
        self.ref = ca.SX.sym("ref", _padded(ref.size))
        self.par = ca.SX.sym("par", _padded(par.size))
        self.aux = ca.SX.sym("aux", 1)
        self.lp = ca.SX.sym("lp", LP_SOLUTION.size)
        self.code = ca.SX.sym("code")

    def set_aux(self, layout: Layout):
        """The ``aux`` input of ``command`` with ``layout`` (that of ``lp_rows``' second output); returns it."""
        import casadi as ca

        self.aux = ca.SX.sym("aux", _padded(layout.size))
        return self.aux

    def lp_rows_inputs(self):
        return [self.qpos, self.qvel, self.bias, self.sens, self.state, self.ref, self.par]

    def command_inputs(self):
        return self.lp_rows_inputs() + [self.aux, self.lp, self.code]


def row_vector(mode: str, values: dict):
    """The log row (SX column) of ``mode`` from ``values`` keyed by column name (vector values
    fill consecutive columns from the named one); columns not given are NaN. Unknown names
    raise."""
    import casadi as ca

    cols = log_columns(mode)
    index = {c: i for i, c in enumerate(cols)}
    row = [ca.SX(float("nan"))] * len(cols)
    for name, v in values.items():
        if name not in index:
            raise KeyError(f"log column {name!r} is not in mode {mode!r}'s schema")
        v = ca.SX(v) if not isinstance(v, ca.SX) else v
        i = index[name]
        for j in range(v.numel()):
            row[i + j] = v[j]
    return ca.vertcat(*row)


# --------------------------------------------------------------------------------------
# Native stepper
# --------------------------------------------------------------------------------------
class _Ctx(ctypes.Structure):
    _fields_ = [
        ("m", ctypes.c_void_p), ("d", ctypes.c_void_p), ("n_sub", ctypes.c_int), ("pen_body", ctypes.c_int),
        ("nu", ctypes.c_int), ("act", ctypes.c_void_p), ("n_state", ctypes.c_int), ("state", ctypes.c_void_p),
        ("par", ctypes.c_void_p), ("ref", ctypes.c_void_p), ("n_ref", ctypes.c_int), ("k0", ctypes.c_int),
        ("log", ctypes.c_void_p), ("n_col", ctypes.c_int), ("n_log_rows", ctypes.c_int),
        ("n_acc", ctypes.c_int), ("acc_idx", ctypes.c_void_p), ("acc", ctypes.c_void_p), ("nrow", ctypes.c_int),
        ("W", ctypes.c_void_p), ("W_fb", ctypes.c_void_p), ("n_aux", ctypes.c_int), ("rec", ctypes.c_void_p),
        ("n_rec_rows", ctypes.c_int), ("col_ctrl_us", ctypes.c_int), ("col_cmd_us", ctypes.c_int),
        ("col_phys_us", ctypes.c_int), ("force_objective", ctypes.c_int), ("min_force_eps", ctypes.c_double),
        ("tie_break", ctypes.c_int), ("tie_delta", ctypes.c_double),
        ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p), ("iw", ctypes.c_void_p), ("w", ctypes.c_void_p),
        ("rows", ctypes.c_void_p), ("aux", ctypes.c_void_p), ("state_new", ctypes.c_void_p),
        ("ctrl", ctypes.c_void_p), ("xfrc", ctypes.c_void_p), ("row_new", ctypes.c_void_p),
    ]


def _mujoco_paths() -> tuple[Path, Path, str]:
    import mujoco

    root = Path(mujoco.__file__).resolve().parent
    libs = sorted(root.glob("libmujoco.so*")) or sorted(root.glob("libmujoco*.dylib"))
    if not libs:
        raise FileNotFoundError(f"libmujoco not found in {root}")
    return root / "include", libs[0], mujoco.__version__


def build_library(act: Actuation) -> Path:
    """Generate the actuation's functions and compile them with the glue; returns the .so."""
    from rich_ocp.core import codegen

    name, sources, kw = library_sources(act)
    return codegen.build_shared(name, sources, **kw)


def prebuild_library(act: Actuation):
    """Start compiling the actuation's library in the background
    (:func:`rich_ocp.core.codegen.build_shared_in_background`); None when it is cached."""
    from rich_ocp.core import codegen

    name, sources, kw = library_sources(act)
    return codegen.build_shared_in_background(name, sources, **kw)


def library_sources(act: Actuation) -> tuple[str, dict, dict]:
    """The actuation's library as :func:`rich_ocp.core.codegen.build_shared` arguments: its
    name, its C sources (the generated functions and the stepper's glue) and the keywords."""
    import casadi as ca

    from rich_ocp.core import codegen

    fns = [f for f in (act.lp_rows, act.command, act.post) if f is not None]
    for f, want in ((act.lp_rows, "rich_lp_rows"), (act.command, "rich_command"), (act.post, "rich_post")):
        if f is not None and f.name() != want:
            raise ValueError(f"actuation function named {f.name()!r}, expected {want!r}")
    gen = codegen.casadi_source(fns, f"rich_{act.name}_gen")
    inc, lib, mj_version = _mujoco_paths()
    sources = {"gen.c": f"/* casadi {ca.__version__}, mujoco {mj_version} */\n{gen}",
               "step.c": (NATIVE_DIR / "step.c").read_text(), "lp.c": (NATIVE_DIR / "lp.c").read_text(),
               "lp.h": (NATIVE_DIR / "lp.h").read_text()}
    flags = (*codegen.DEFAULT_FLAGS, f"-DRICH_HAS_LP={int(act.lp_rows is not None)}",
             f"-DRICH_HAS_POST={int(act.post is not None)}")
    return f"rich_sim_{act.name}", sources, {"include_dirs": [inc, "."], "libs": [str(lib)], "rpath": [lib.parent],
                                              "flags": flags}


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class NativeStepper:
    """One control step in one call into the actuation's compiled library."""

    native = True

    def __init__(self, model, data, act: Actuation, log_arr: np.ndarray, n_sub: int, record: bool = False):
        self.model, self.data, self.act = model, data, act
        act.check()
        path = build_library(act)
        self.lib = ctypes.CDLL(str(path))
        self.lib.rich_step.argtypes = [ctypes.POINTER(_Ctx), ctypes.c_int]
        self.lib.rich_step.restype = ctypes.c_int
        self.lib.rich_replay_physics.argtypes = [ctypes.POINTER(_Ctx), ctypes.c_int]
        self.lib.rich_replay_physics.restype = ctypes.c_int
        self.lib.rich_controller.argtypes = [ctypes.POINTER(_Ctx), ctypes.c_int, ctypes.c_void_p]
        self.lib.rich_controller.restype = ctypes.c_int
        self.lib.rich_init.argtypes = [ctypes.POINTER(_Ctx)]
        self.lib.rich_free.argtypes = [ctypes.POINTER(_Ctx)]
        # the arrays the context points at (kept alive here)
        self.state = np.zeros(_padded(act.state_layout.size))
        self.state[:act.state_layout.size] = act.state0
        self.par = np.zeros(_padded(act.par_layout.size))
        self.par[:act.par_layout.size] = act.par
        self.ref = np.ascontiguousarray(act.ref, dtype=np.float64).copy()      # capacity: the log's rows
        self.actv = np.ascontiguousarray(act.act, dtype=np.int32)
        self.acc_idx = np.ascontiguousarray(act.acc_idx, dtype=np.int32)
        self.acc = np.zeros(max(1, len(self.acc_idx)))
        self.W = np.ascontiguousarray(act.W, dtype=np.float64)
        self.W_fb = np.ascontiguousarray(act.W_fb, dtype=np.float64)
        self.log = log_arr
        flat = log_arr.view(np.float64).reshape(len(log_arr), -1)
        cols = log_columns(act.mode)
        n_rec = act.n_steps if record else 0
        self.rec = np.zeros((max(1, n_rec), len(self.actv) + WRENCH.size))
        c = _Ctx()
        c.m, c.d, c.n_sub, c.pen_body = model._address, data._address, int(n_sub), int(act.pen_body)
        c.nu, c.act = len(self.actv), _ptr(self.actv)
        c.n_state, c.state, c.par = self.state.size, _ptr(self.state), _ptr(self.par)
        c.ref, c.n_ref, c.k0 = _ptr(self.ref), self.ref.shape[1], int(act.k0)
        c.log, c.n_col, c.n_log_rows = _ptr(flat), flat.shape[1], flat.shape[0]
        c.n_acc, c.acc_idx, c.acc = len(self.acc_idx), _ptr(self.acc_idx), _ptr(self.acc)
        c.nrow, c.W, c.W_fb, c.n_aux = N_LP_ROWS, _ptr(self.W), _ptr(self.W_fb), _padded(act.n_aux)
        c.rec, c.n_rec_rows = (_ptr(self.rec) if record else None), n_rec
        c.col_ctrl_us, c.col_cmd_us, c.col_phys_us = (cols.index("ctrl_us"), cols.index("cmd_us"),
                                                       cols.index("phys_us"))
        c.force_objective = 1 if act.min_force_eps is not None else 0
        c.min_force_eps = float(act.min_force_eps or 0.0)
        c.tie_break = 0 if act.tie_delta is None else 1
        c.tie_delta = float(act.tie_delta or 0.0)
        if not self.lib.rich_init(ctypes.byref(c)):
            raise MemoryError("rich_init failed")
        self._c = c
        self._cref = ctypes.byref(c)
        self.step = self._step
        self._x = LP_SOLUTION.zeros()

    def _step(self, k: int) -> int:
        return self.lib.rich_step(self._cref, k)

    def reset(self, ref: np.ndarray, state0: np.ndarray, k0: int) -> None:
        """A new run on the same law: the reference table (at most the log's rows), the initial
        internal state and the first step's index (the caller resets MuJoCo's data)."""
        self.act.check(ref, state0)
        n = len(ref)
        if n > len(self.ref):
            raise ValueError(f"reference table {ref.shape} does not fit the stepper's {self.ref.shape}")
        self.ref[:n] = ref
        self.state[:len(state0)] = state0
        self._c.k0 = int(k0)
        self.act.k0 = int(k0)

    def replay_physics(self, k: int) -> int:
        return self.lib.rich_replay_physics(self._cref, k)

    def controller(self, k: int) -> tuple[int, np.ndarray]:
        code = self.lib.rich_controller(self._cref, k, self._x.ctypes.data)
        return int(code), self._x

    def __del__(self):
        try:
            self.lib.rich_free(ctypes.byref(self._c))
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


# --------------------------------------------------------------------------------------
# Python stepper
# --------------------------------------------------------------------------------------
class PyStepper:
    """The same control step in Python (CasADi functions called from Python, compiled when a
    compiler is available; the LP from :mod:`rich_ocp.sim.lp` or a given solver)."""

    native = False

    def __init__(self, model, data, act: Actuation, log_arr: np.ndarray, n_sub: int, record: bool = False,
                 lp_solver: Callable | None = None, compiled: bool = True):
        import mujoco

        from rich_ocp.core import codegen

        self.mj = mujoco
        self.model, self.data, self.act, self.n_sub = model, data, act, int(n_sub)
        act.check()
        fns = [f for f in (act.lp_rows, act.command, act.post) if f is not None]
        self.f = codegen.compiled_functions(fns, f"rich_py_{act.name}") if compiled else {f.name(): f for f in fns}
        self.state = np.zeros(_padded(act.state_layout.size))
        self.state[:act.state_layout.size] = act.state0
        self.par = np.zeros(_padded(act.par_layout.size))
        self.par[:act.par_layout.size] = act.par
        self.flat = log_arr.view(np.float64).reshape(len(log_arr), -1)
        self.cols = log_columns(act.mode)
        self.lp_solver = lp_solver or (lambda M, b: simplex.solve_with_fallback(M, b, act.W, act.W_fb, act.min_force_eps,
                                                                              act.tie_delta))
        self.rec = np.zeros((act.n_steps if record else 0, len(act.act) + WRENCH.size))
        self.acc = np.zeros(len(act.acc_idx))
        self._x = LP_SOLUTION.zeros()
        self.step = self._step
        self._i_ctrl, self._i_cmd, self._i_phys = (self.cols.index("ctrl_us"), self.cols.index("cmd_us"),
                                                   self.cols.index("phys_us"))
        self._warn = [int(getattr(mujoco.mjtWarning, w)) for w in
                      ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_CONTACTFULL",
                       "mjWARN_CNSTRFULL")]

    def reset(self, ref: np.ndarray, state0: np.ndarray, k0: int) -> None:
        """A new run on the same law (see :meth:`NativeStepper.reset`)."""
        self.act.check(ref, state0)
        self.act.ref = np.asarray(ref, float)
        self.act.k0 = int(k0)
        self.state[:len(state0)] = state0

    def _inputs(self, k):
        d, a = self.data, self.act
        ref = a.ref[k - a.k0]
        sens = d.sensordata if self.model.nsensordata else np.zeros(1)
        return [d.qpos, d.qvel, d.qfrc_bias, sens, self.state, ref, self.par]

    def controller(self, k: int) -> tuple[int, np.ndarray]:
        rows, aux = self.f["rich_lp_rows"](*self._inputs(k))
        lp_rows = LP_ROWS.view(np.asarray(rows).reshape(-1))
        x, code = self.lp_solver(lp_rows["M"], lp_rows["b"])
        if x is None:
            x, code = LP_SOLUTION.pack({"lam": np.zeros(3), "d": np.nan}), 3
        self._aux = np.asarray(aux).reshape(-1)
        self._x[:] = x
        return int(code), self._x

    def _step(self, k: int) -> int:
        d, a, mj = self.data, self.act, self.mj
        i = k - a.k0
        if i < 0 or i >= len(self.flat):
            return 4
        t0 = time.perf_counter()
        if a.lp_rows is not None:
            code, x = self.controller(k)
            aux = self._aux
        else:
            code, x, aux = 0, self._x, np.zeros(_padded(a.n_aux))
        t1 = time.perf_counter()
        ctrl, xfrc, st, row = self.f["rich_command"](*self._inputs(k), aux, x, float(code))
        self.state[:] = np.asarray(st).reshape(-1)
        self.flat[i] = np.asarray(row).reshape(-1)
        ctrl = np.asarray(ctrl).reshape(-1)
        xfrc = np.asarray(xfrc).reshape(-1)
        if len(a.act):
            d.ctrl[a.act] = ctrl[:len(a.act)]
        if a.pen_body >= 0:
            d.xfrc_applied[a.pen_body] = xfrc
        if len(self.rec):
            self.rec[i, :len(a.act)] = ctrl[:len(a.act)]
            self.rec[i, len(a.act):] = xfrc
        t2 = time.perf_counter()
        flags = self._physics()
        t3 = time.perf_counter()
        if a.post is not None:
            st, row = self.f["rich_post"](self.state, self.acc, self.flat[i])
            self.state[:] = np.asarray(st).reshape(-1)
            self.flat[i] = np.asarray(row).reshape(-1)
        self.flat[i, self._i_ctrl] = (t1 - t0) * 1e6
        self.flat[i, self._i_cmd] = (t2 - t0) * 1e6
        self.flat[i, self._i_phys] = (t3 - t2) * 1e6
        return flags

    def _physics(self) -> int:
        d, m = self.data, self.model
        w0 = sum(d.warning[w].number for w in self._warn)
        self.acc[:] = 0.0
        idx = self.act.acc_idx
        for _ in range(self.n_sub):
            self.mj.mj_step(m, d)
            if len(idx):
                self.acc += d.sensordata[idx]
        flags = 1 if sum(d.warning[w].number for w in self._warn) != w0 else 0
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            flags |= 2
        return flags

    def replay_physics(self, k: int) -> int:
        d, a = self.data, self.act
        i = k - a.k0
        if len(a.act):
            d.ctrl[a.act] = self.rec[i, :len(a.act)]
        if a.pen_body >= 0:
            d.xfrc_applied[a.pen_body] = self.rec[i, len(a.act):]
        return self._physics()


def tie_delta(sim_cfg) -> float | None:
    """The tie-break's delta of a ``sim`` config block (None: ``lp_tie_break: none``)."""
    return None if sim_cfg.lp_tie_break == "none" else float(sim_cfg.lp_tie_break_delta_N)


def make_stepper(model, data, act: Actuation, log_arr: np.ndarray, n_sub: int, *, lp: str = "simplex",
                 record: bool = False):
    """The native stepper when the LP is the simplex and a compiler is available, else the
    Python one (``lp``: ``simplex``, ``direct`` = DAQP, ``cvxpy``)."""
    from rich_ocp.core import codegen

    if lp == "simplex" and codegen.compilation_enabled("the simulation's control step"):
        try:
            return NativeStepper(model, data, act, log_arr, n_sub, record)
        except codegen.CompileError as exc:
            log.warning("native control step not available (%s); stepping in Python", exc)
    solver = None
    if lp in ("direct", "cvxpy"):
        solver = _lp_solver(lp, act)
    return PyStepper(model, data, act, log_arr, n_sub, record, lp_solver=solver)


def _lp_solver(kind: str, act: Actuation):
    """An LP solver ``(M, b) -> (x, code)`` other than the built-in simplex, on the same rows:
    ``direct`` = DAQP (:class:`rich_ocp.core.rich.ForceLP`), ``cvxpy`` = cvxpy with HiGHS (a
    reference)."""
    if kind == "direct":
        from rich_ocp.core import rich

        # the weights depend on mu only; mu as the weights hold it (1 / (1 / mu)), the LP of the simplex's rows
        F = rich.ForceLP(1.0 / (1.0 / float(act.mu)), 1.0, act.tie_delta)

        def solve(M, b):
            try:
                x, status = F.solve_rows(M, b)
            except Exception:  # noqa: BLE001 - recorded as failed, counted
                return None, 3
            return x, LP_STATUSES.index(status)

        return solve
    import cvxpy as cp

    Mp, bp, Wp = cp.Parameter(LP_ROWS.shape("M")), cp.Parameter(N_LP_ROWS), cp.Parameter(N_LP_ROWS)
    lam, dv = cp.Variable(3), cp.Variable()
    prob = cp.Problem(cp.Maximize(dv), [Mp @ lam - cp.multiply(Wp, dv) >= bp, dv <= 1e6])

    floor, lam2 = cp.Parameter(N_LP_ROWS), cp.Variable(3)      # the tie-break's rows M λ >= b + W d_floor
    tie = cp.Problem(cp.Minimize(cp.sum_squares(lam2)), [Mp @ lam2 >= floor])

    def solve(M, b):
        Mp.value, bp.value = M, b
        for W, (ok_code, relaxed_code) in ((act.W, (0, 1)), (act.W_fb, (2, 2))):
            Wp.value = W
            prob.solve(solver=cp.HIGHS)
            if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                x = LP_SOLUTION.pack({"lam": lam.value, "d": dv.value})
                d = LP_SOLUTION.get(x, "d")
                code = (ok_code if d >= 0 else relaxed_code) if ok_code == 0 else 2
                if act.tie_delta is not None:
                    floor.value = b + W * (d - act.tie_delta)
                    tie.solve(solver=cp.CLARABEL)
                    if tie.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                        return x, simplex.TIE_FAILED
                    x = LP_SOLUTION.pack({"lam": lam2.value, "d": simplex.margin(M, W, b, lam2.value)})
                return x, code
        return None, 3

    return solve
