"""Receding-horizon re-planning (MPC) of the OCP in MuJoCo hand mode.

The window
    :class:`Window` is the collocation transcription (:class:`rich_ocp.ocp.transcription.
    Collocation`, the same stage functions, rows and cost) over ``ocp.mpc.knots`` intervals of
    ``h = horizon_s / knots`` starting at any plan time ``t_0``: the pen path of the plan on its
    knots, the posture reference (the contact-tracking posture of the whole plan, computed
    once) at its nodes, the margin rows of :mod:`.margin` if set. Its first stage imposes
    ``x_0 = (q_r, q̇_r)`` given as a parameter (``start = "state"``) instead of the rest
    conditions, and its last stage imposes nothing (``end_rest = False``): the window ends
    where the next one takes over. The redundant joints are those of the whole plan, so
    every window has the same compiled NLP (built once; its parameters carry the window).
    With ``ocp.transcription: multiple_shooting`` the window is :class:`ShootingWindow`
    (the shooting transcription, state ``(q, q̇)`` given, no margin rows); both read the
    problem's one declaration (:mod:`rich_ocp.ocp.declaration`). Measured at the full config
    (``rk4_steps`` 4, 5 knots): gcc ran out of memory on the shooting window's library
    (``cc1`` killed; the NLP then runs interpreted, 2.9 s a solve); with ``optimize: O0`` tcc
    compiles it, into a 1.5 GB library (10 GB of memory) that takes 7-10 s a solve (7-9
    iterations, 20 solves on the triangle). So the MPC's practical transcription is collocation;
    the shooting window is tested at the quick sizes.

Starting from a measured state
    The OCP's state is the redundant joint of each finger and its velocity; the other nine
    joints are algebraic, fixed at every node by sticking on the *planned* pen pose. A
    measured MuJoCo state does not satisfy that exactly (the pen is off its plan by the
    tracking error, the contacts have crept). The window therefore starts from the measured
    ``(q_r, q̇_r)`` of the three redundant joints (clipped into their limits) and re-plans the
    fingers' null-space motion and the internal forces along the planned pen path; the pen's
    pose error is the inner loop's: the object-level feedback of the replay
    (:mod:`rich_ocp.sim.replay`, ``object_fb``) acts on it at the control rate, as it does
    around the full-horizon plan. The measured state enters no sticking row, so every window
    is feasible whatever the measurement (docs/conventions.md, "The receding horizon").

The loop (:func:`rich_ocp.ocp.mpc_stage.run_mpc`, the module that uses the simulation package)
    Hand mode's scene and the replay's law (feed-forward torques + joint PD + object-level
    feedback + squeeze). Solves at ``t_j = j / rate_hz`` of the plan: the MuJoCo state at
    ``t_j`` is measured, the window from ``t_j`` solved, and its dense plan (joints, torques,
    forces at the control period) replaces the reference from ``t_j + 1/rate_hz`` on — one
    period of latency, the time the solve may take. A failed solve (or, with ``deadline:
    enforce``, a late one: wall time above the period) installs nothing: the previous plan,
    which is a function of plan time, runs on (the *shifted* previous plan). Both are counted
    and logged. Simulated time and wall time are apart: the physics waits for the solver,
    and the solve's wall time is logged and compared with the period afterwards.

Warm start: the previous used solution shifted by the period (whole stages, the period being
a whole number of knot intervals), ``x_0`` replaced by the measurement; with IPOPT also the
multipliers (``warm_start_init_point``); FATROP 1.1.8 takes no multipliers. IPOPT's warm solves
use :data:`WARM_IPOPT` and, by default, the monotone barrier from ``ocp.mpc.mu_init`` with the
adaptive one as a second try (below).

Where a warm solve's time goes (IPOPT, the default window at ``-O1``, measured on the triangle)
    Counted in instructions (valgrind's callgrind over the 193 warm solves of the triangle's loop,
    each solver call on its captured arguments: repeatable, unlike wall time on a shared host),
    with IPOPT's options of the previous default (adaptive barrier, MUMPS's scaling and NLP
    scaling on), 13.3 G instructions: MUMPS 38 % (its analysis is repeated every call: CasADi
    hands IPOPT a new problem each solve), the generated NLP functions 26 % (the Lagrangian
    Hessian most of it), OpenBLAS under MUMPS 10 %, IPOPT itself 8 %. What changed, each step on
    the same 193 calls, the same iterations:

    * :data:`WARM_IPOPT` (no MUMPS scaling or permutation, no NLP scaling: its gradient-based
      scaling evaluates the Jacobian once more per call; no residual check of the step):
      9.4 G (0.71x), the same iterations and objectives;
    * ``mu_strategy: monotone`` from ``mu_init`` 1e-8, about the warm start's complementarity,
      so the barrier stays there (a Newton method on one barrier problem; from 1e-4 it needs ~8
      iterations): 8.5 G (0.64x), no quality-function search, iterations 2.3 (max 7, was 10),
      objectives within 1.8e-5 of a 1e-9-tolerance solve (the adaptive update's: 1.1e-4). Alone
      it stalls where the active set changes much (the pen lifts or lands: on the wrapped
      sentence of examples/my_text.yaml the first stall came at 1.4 s, 408 of the first 480
      solves failed and the pen dropped at 9.6 s), so a warm solve that ends unusable is solved
      again at once from the same start with the adaptive update (the ``fallback`` solver; the
      record's ``fallback``): on that sentence 25 of 3,948 solves, 1 failed, the pen held at
      0.107 mm RMS; on the triangle none;
    * ``ocp.mpc.degree`` 2 (the full OCP's ``ocp.degree`` is 3): 206 variables instead of 291;
      paired wall times (every window solved by both, alternating, best of 3) 0.74x mean and
      0.75x p95, the same tracking and robustness tables to 1e-4 (docs/fatrop.md, "The MPC's
      solve time").

    Not taken: MUMPS's AMD, METIS or QAMD orderings (more instructions), SPRAL (in CasADi's
    IPOPT: ~2x MUMPS's time here), ``mu_oracle`` probing or loqo (more iterations),
    ``quality_function_max_section_steps`` 2 (more iterations), ``-O2`` for the window (no faster
    than ``-O1``, ~100 s to compile), a 4-knot window (0.92x p95 more, with less look-ahead).

An SQP instead of IPOPT (CasADi 3.8.2's ``sqpmethod`` on the same window, exact Hessian, the
window's own derivative functions; 20 loop solves of the triangle, tried by hand, not offered)
    with HPIPM as its QP solver (the window's stage structure, as FATROP's): 19 of 20 converged in
    2.15 iterations on average to IPOPT's objectives (1e-8 relative), one stopped with
    ``Search_Direction_Becomes_Too_Small``, but at 52 ms a solve (mean) against IPOPT's ~12 ms;
    with ``qrqp`` (no convexification) 5 of 20 failed and single QPs took up to 130 s; with
    ``eigen-clip`` convexification ``sqpmethod`` returned no status at all. So the MPC's
    solvers stay IPOPT and FATROP.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from rich_ocp.ocp.problem import NQ, PenPath, Problem
from rich_ocp.ocp.transcription import Collocation, Scheme, Shooting, Solution, check_transcription

log = logging.getLogger(__name__)

__all__ = ["Window", "ShootingWindow", "make_window", "PostureReference", "MPC", "SolveRecord", "cold_z_guess", "prebuild",
           "SUCCESS"]

WARM_IPOPT = {"ipopt.mumps_permuting_scaling": 0, "ipopt.mumps_scaling": 0, "ipopt.nlp_scaling_method": "none",
              "ipopt.fast_step_computation": "yes", "ipopt.min_refinement_steps": 0}
"""IPOPT's linear-algebra options of a warm solve (the module docstring, "Where a warm solve's time
goes"): no MUMPS scaling or permutation, no NLP scaling, no residual check of the step."""

FALLBACK_MU_INIT = 1e-4
"""IPOPT's first barrier parameter of a warm solve with the adaptive update (the previous
default; the adaptive update's first iteration sets its own, so it barely matters)."""

FATROP_WARM_MU_INIT = 1e-4
"""FATROP's first barrier parameter in a warm solve (its default 1e2 is far from a warm start's
complementarity; from 1e-8, as IPOPT's monotone update, 113 of the triangle's 193 solves hit the
iteration cap, against 25 from 1e-4)."""

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "FATROP_Success")
CAPPED = ("Maximum_Iterations_Exceeded", "FATROP_Failed_1")


class PostureReference:
    """The contact-tracking posture of the whole plan (the full transcription's IK through its
    knots and nodes at about the window's knot spacing) as a clamped cubic spline of plan time,
    and the redundant joints chosen along it."""

    def __init__(self, pb: Problem, h: float):
        from scipy.interpolate import CubicSpline

        T = float(pb.plan.duration)
        full = Collocation(pb, max(2, int(np.ceil(T / h - 1e-9))))
        self.T = T
        self.red = full.red
        self.spline = CubicSpline(full.t_track, full.Q_track, axis=0, bc_type="clamped")

    def __call__(self, t, nu: int = 0) -> np.ndarray:
        return self.spline(np.clip(np.asarray(t, float), 0.0, self.T), nu)


class _Receding:
    """A transcription over a window of the plan (see the module docstring): ``knots``
    intervals of ``h`` from any plan time ``t_0``, the first stage's declared ``start_x`` row
    (``x_0`` a parameter) instead of the rest rows, no end rows. Mixed into a transcription
    class (:class:`Window`: collocation; :class:`ShootingWindow`: multiple shooting), which
    supplies the stage functions, the cost and the rows."""

    start = "state"
    end_rest = False

    def _init_window(self, pb: Problem, ref: PostureReference, knots: int, h: float) -> None:
        oc = pb.oc
        self.pb, self.ref = pb, ref
        self.N, self.h = int(knots), float(h)
        self.sch = Scheme(oc.collocation, oc.mpc.degree or oc.degree)
        self.d = self.sch.d
        self.cost_scale = 1.0

    def set_start(self, t0: float) -> None:
        """Move the window to start at plan time ``t0``."""
        pb = self.pb
        self.t0 = float(t0)
        self.t = self.t0 + self.h * np.arange(self.N + 1)
        self.path = PenPath(pb.plan, self.t)
        self.t_nodes = self.t[:-1, None] + self.h * self.sch.tau[None, :]
        self.nodes = pb.pen_states(self.t_nodes.reshape(-1), self.path)
        self.knots = pb.pen_states(self.t, self.path)
        self.Q_knots = self.ref(self.t)
        self.Q_nodes = self.ref(self.t_nodes.reshape(-1)).reshape(self.N, self.d, NQ)
        tt = np.concatenate([self.t[:-1, None], self.t_nodes], axis=1).reshape(-1)
        self.t_track = np.append(tt, self.t[-1])
        self.Q_track = self.ref(self.t_track)
        self._window_moved()

    def _window_moved(self) -> None:
        pass

    def _first_params(self) -> np.ndarray:
        return self.x0

    def _name_suffix(self) -> str:
        return super()._name_suffix() + "_window"

    def state_of(self, q, dq) -> np.ndarray:
        """The window's state from the joints' angles and velocities (12 each)."""
        raise NotImplementedError


class Window(_Receding, Collocation):
    """The collocation transcription over a window of the plan (see the module docstring)."""

    def __init__(self, pb: Problem, ref: PostureReference, knots: int, h: float):
        self._init_window(pb, ref, knots, h)
        self.red = ref.red
        self.red_smin = np.full(3, np.nan)
        self.jr = np.array([4 * i + self.red[i] for i in range(3)])
        self.ja = np.array([j for j in range(NQ) if j not in set(self.jr)])
        self.x0 = np.concatenate([pb.q_start[self.jr], np.zeros(3)])
        self.set_start(0.0)

    def guess(self, Zn: np.ndarray) -> Solution:
        """The posture reference's redundant joints (velocities and accelerations from its
        spline), the measured start state, ``Zn`` at the nodes."""
        N, d = self.N, self.d
        X = np.hstack([self.ref(self.t)[:, self.jr], self.ref(self.t, 1)[:, self.jr]])
        X[0] = self.x0
        U = self.ref(self.t_nodes.reshape(-1), 2)[:, self.jr].reshape(N, d, 3)
        Qa = self.Q_nodes[:, :, self.ja]
        return Solution(X, U, np.asarray(Zn, float).reshape(N, d, 5), Qa)

    def state_of(self, q, dq) -> np.ndarray:
        return np.concatenate([np.asarray(q, float)[self.jr], np.asarray(dq, float)[self.jr]])


class ShootingWindow(_Receding, Shooting):
    """The multiple-shooting transcription over a window of the plan: the state ``x_0 = (q,
    q̇)`` (24) given, RK4 with ``ocp.rk4_steps`` substeps on the window's intervals."""

    def __init__(self, pb: Problem, ref: PostureReference, knots: int, h: float):
        self._init_window(pb, ref, knots, h)
        self.M = int(pb.oc.rk4_steps)
        self.beta = self.M / self.h
        self.s_rk = np.arange(2 * self.M + 1) / (2 * self.M)
        self._rk_fun = None
        self.x0 = np.concatenate([pb.q_start, np.zeros(NQ)])
        self.set_start(0.0)

    def _window_moved(self) -> None:
        self.rk = self.pb.pen_states((self.t[:-1, None] + self.h * self.s_rk[None, :]).reshape(-1), self.path)

    def guess(self, Zn: np.ndarray) -> Solution:
        sol = Shooting.guess(self, Zn)
        sol.X[0] = self.x0
        return sol

    def state_of(self, q, dq) -> np.ndarray:
        return np.concatenate([np.asarray(q, float), np.asarray(dq, float)])


def make_window(pb: Problem, ref: PostureReference, knots: int, h: float):
    """The receding-horizon window of ``ocp.transcription`` (collocation: :class:`Window`;
    multiple_shooting: :class:`ShootingWindow`, without the margin rows)."""
    return (ShootingWindow if check_transcription(pb) == "multiple_shooting" else Window)(pb, ref, knots, h)


@dataclass
class SolveRecord:
    """One window's solve (a row of ``solves.csv``)."""

    index: int
    t_sim_s: float
    wall_s: float
    cpu_s: float
    iterations: int
    status: str
    used: bool
    late: bool
    failed: bool
    objective: float
    max_violation: float
    plan_margin_N: float
    plan_min_normal_N: float
    dense_wall_s: float
    prep_wall_s: float
    fallback: bool
    eval_wall_s: float
    x0_prediction_error_rad: float
    warm: bool


@dataclass
class MPC:
    """The window, its compiled NLP and solvers, the warm start (see the module docstring)."""

    pb: Problem
    win: Window
    nlp: object
    solvers: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    shift: int
    last: dict | None = None
    records: list = field(default_factory=list)

    @classmethod
    def build(cls, pb: Problem, compile: bool = True) -> MPC:
        import casadi as ca

        from rich_ocp.ocp.solver import solver_options

        mc = pb.oc.mpc
        win, nlp = _window_nlp(pb, compile)
        solvers = {}
        kinds = [("cold", int(pb.oc.max_iter), float(pb.oc.tol), False, None, None),
                 ("warm", int(mc.max_iter), float(mc.tol), bool(mc.warm_start), mc.mu_strategy, float(mc.mu_init))]
        if mc.solver == "ipopt" and mc.warm_start and mc.mu_strategy == "monotone":
            kinds.append(("fallback", int(mc.max_iter), float(mc.tol), True, "adaptive", FALLBACK_MU_INIT))
        for kind, it, tol, warm, mu_strategy, mu_init in kinds:
            opts = solver_options(nlp, mc.solver, pb.oc)
            opts["calc_lam_p"] = False          # the parameters' multipliers: unused (5 ms a solve here)
            if mc.solver == "ipopt":
                opts.update({"ipopt.print_level": 0, "ipopt.max_iter": it, "ipopt.tol": tol})
                if kind != "cold":
                    opts["ipopt.constr_viol_tol"] = tol
                if warm:
                    opts.update(WARM_IPOPT)
                    opts.update({"ipopt.mu_strategy": mu_strategy, "ipopt.warm_start_init_point": "yes",
                                 "ipopt.mu_init": mu_init,
                                 "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                                 "ipopt.warm_start_slack_bound_push": 1e-6})
            else:
                opts["fatrop"] = {"tol": tol, "max_iter": it, "print_level": 0}
                if warm:
                    opts["fatrop"]["mu_init"] = FATROP_WARM_MU_INIT
            solvers[kind] = ca.nlpsol(f"mpc_{kind}", mc.solver, nlp.oracle(), opts)
        lbx, ubx = win.bounds_x()
        lbg, ubg, _ = win.bounds_g()
        period = 1.0 / float(mc.rate_hz)
        return cls(pb, win, nlp, solvers, lbx, ubx, lbg, ubg, int(round(period / win.h)))

    # ---- warm start
    def _shifted(self, n: int, groups: list):
        """The last used solution shifted by ``n`` stages (``x``, ``lam_x``, ``lam_g``), or None;
        ``groups`` are the window's row groups (:meth:`bounds_g`'s third output)."""
        if self.last is None or n >= self.win.N:
            return None
        K = self.win.N
        nz = self.win.nx + self.win.nu()
        w, lx = self.last["w"], self.last["lam_x"]
        blocks = [min(k + n, K - 1) for k in range(K)]
        x = np.concatenate([w[b * nz:(b + 1) * nz] for b in blocks] + [w[K * nz:]])
        lamx = np.concatenate([lx[b * nz:(b + 1) * nz] for b in blocks] + [lx[K * nz:]])
        lg = self.last["lam_g"]
        idx = {(name, k): (a, b) for name, k, a, b in groups}
        lamg = np.zeros_like(lg)
        for name, k, a, b in groups:
            src = idx.get((name, min(k + n, K - 1))) if name != "start_x" else (a, b)
            if src is None or src[1] - src[0] != b - a:
                src = (a, b)
            lamg[a:b] = lg[src[0]:src[1]]
        return x, lamx, lamg

    def solve(self, t0: float, x0: np.ndarray, z_guess) -> tuple[dict, SolveRecord]:
        """Solve the window from plan time ``t0`` and state ``x0`` (the window's, :meth:`Window.state_of`).
        ``z_guess(win)`` gives the internal-force coordinates at the window's nodes for a cold start."""
        t_p = time.perf_counter()
        win = self.win
        nx = win.nx
        win.set_start(t0)
        win.x0 = np.clip(np.asarray(x0, float), self.lbx[:nx] + 1e-9, self.ubx[:nx] - 1e-9)
        lbx, ubx = win.bounds_x()
        lbg, ubg, groups = win.bounds_g()
        warm = None
        if self.last is not None and self.pb.oc.mpc.warm_start:
            n = int(round((t0 - self.last["t0"]) / win.h))
            warm = self._shifted(n, groups)
        if warm is None:
            x_init = np.clip(win.pack(win.guess(z_guess(win))), lbx, ubx)
            lamx = lamg = None
        else:
            x_init, lamx, lamg = warm
        x_init = x_init.copy()
        x_init[:nx] = win.x0
        x_init = np.clip(x_init, lbx, ubx)
        if win.cost_scale == 1.0 and self.last is None:
            from rich_ocp.ocp.solver import OBJ_SCALE

            J0 = float(self.nlp.functions["nlp_f"](x_init, win.stage_params()))
            win.cost_scale = OBJ_SCALE / max(J0, 1e-12)
        p = win.stage_params()
        S = self.solvers["warm" if self.last is not None else "cold"]
        args = {"x0": x_init, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if lamx is not None and self.pb.oc.mpc.solver == "ipopt":
            args.update({"lam_x0": lamx, "lam_g0": lamg})
        t_w, c_w = time.perf_counter(), time.thread_time()
        prep = t_w - t_p
        sol, st, status, w, viol, ok = self._call(S, args, lbx, ubx, lbg, ubg)
        iters = int(st.get("iter_count", -1))
        evals = _eval_wall(st)
        fallback = False
        if not ok and self.last is not None and "fallback" in self.solvers:
            # the monotone barrier stalled (the active set changed: the pen lifts or lands):
            # the same start with IPOPT's adaptive update, within the same call's time
            fallback = True
            sol, st, status, w, viol, ok = self._call(self.solvers["fallback"], args, lbx, ubx, lbg, ubg)
            iters += int(st.get("iter_count", -1))
            evals += _eval_wall(st)
        wall, cpu = time.perf_counter() - t_w, time.thread_time() - c_w
        out = {"w": w, "lam_x": np.asarray(sol["lam_x"]).reshape(-1), "lam_g": np.asarray(sol["lam_g"]).reshape(-1),
               "t0": float(t0), "sol": win.unpack(w), "ok": ok}
        rec = SolveRecord(index=len(self.records), t_sim_s=float(t0), wall_s=wall, cpu_s=cpu,
                          iterations=iters, status=status, used=False,
                          late=False, failed=not ok, objective=float(sol["f"]) / win.cost_scale, max_violation=viol,
                          plan_margin_N=float("nan"), plan_min_normal_N=float("nan"), dense_wall_s=0.0,
                          prep_wall_s=prep,
                          eval_wall_s=evals, fallback=fallback,
                          x0_prediction_error_rad=float("nan"), warm=warm is not None)
        return out, rec

    def _call(self, S, args, lbx, ubx, lbg, ubg):
        """One solver call: the solution, the solver's statistics, its status, ``w``, the largest
        row or bound violation and whether the plan is usable (converged, or capped within
        ``ocp.mpc.accept_violation``)."""
        sol = S(**args)
        st = S.stats()
        if self.pb.oc.mpc.solver == "fatrop":
            rs = st.get("return_status", -1)
            status = "FATROP_Success" if rs == 0 else f"FATROP_Failed_{rs}"
        else:
            status = str(st.get("return_status", "unknown"))
        w = np.asarray(sol["x"]).reshape(-1)
        g = np.asarray(sol["g"]).reshape(-1)
        viol = float(max(np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0)),
                         np.max(np.maximum(lbx - w, 0) + np.maximum(w - ubx, 0))))
        ok = bool(np.all(np.isfinite(w))) and (status in SUCCESS or (
            status in CAPPED and viol <= float(self.pb.oc.mpc.accept_violation)))
        return sol, st, status, w, viol, ok

    def accept(self, out: dict) -> None:
        self.last = out


def prebuild(pb: Problem):
    """Compile the window's library in a forked child process while the caller goes on (the
    robustness stage solves the OCP and runs the other controllers meanwhile); returns the
    process (``join()`` it) or None where there is nothing to compile here (compilation off,
    the window interpreted, no ``fork``). A later :meth:`MPC.build` finds the library, or waits
    on its build lock (``rich_ocp.core.codegen``); if the child failed, it builds it itself and
    reports the error. The child builds exactly what :meth:`MPC.build` builds, so the library
    and its numbers are the same."""
    from rich_ocp.core import codegen
    from rich_ocp.core.processes import start_in_background

    if not codegen.compilation_enabled("MPC window"):
        return None
    return start_in_background(_window_nlp, (pb, True), "build MPC window")


def _window_nlp(pb: Problem, compile: bool):
    """The window of ``ocp.mpc`` and its NLP, built (and compiled) as :meth:`MPC.build` and
    :func:`prebuild` use them."""
    mc = pb.oc.mpc
    h = float(mc.horizon_s) / int(mc.knots)
    win = make_window(pb, PostureReference(pb, h), int(mc.knots), h)
    return win, win.build(compile=compile, optimize=mc.optimize)


def _eval_wall(st: dict) -> float:
    """The NLP's function and derivative evaluations' wall time in a solver call's statistics."""
    return float(sum(v for k, v in st.items() if k.startswith("t_wall_nlp") and isinstance(v, (int, float))))


def cold_z_guess(pb):
    """``z`` at a window's nodes for a cold start: the per-node RICH force LP (``ocp.guess:
    ik_lp``; a window has no LP run of its own)."""
    import copy
    import dataclasses

    from rich_ocp.ocp import guess

    pb_lp = copy.copy(pb)
    pb_lp.oc = dataclasses.replace(pb.oc, guess="ik_lp")

    def f(win):
        Zn, _ = guess.z_guess(pb_lp, win.nodes)
        return Zn
    return f
