"""Solving a transcribed OCP with IPOPT (MUMPS; the reference) or FATROP (Riccati on the
stage structure), both from CasADi's ``nlpsol`` on the compiled external oracle of
:class:`rich_ocp.ocp.nlp.StagedNLP`.

Objective scaling: the NLP minimises ``10 · J / J_0`` (``J_0`` the cost of the initial
guess). Measured on the logo at N = 100: both solvers agree to < 1e-6 relative there; with
``J / J_0`` (an objective ~0.04 at the optimum) the solvers stop ~3e-4 above the optimum,
with ``100 · J / J_0`` FATROP no longer meets its tolerance (its dual infeasibility is not
scaled).

Progress: the solvers print their iteration tables to the C-level stdout; :func:`solve`
captures that file descriptor while solving and logs the iteration lines (iteration,
objective, primal and dual infeasibility, barrier parameter) at INFO (every 10th and the
last; every line at DEBUG), everything else at DEBUG.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from rich_ocp.ocp.nlp import StagedNLP
from rich_ocp.ocp.transcription import Solution, Transcription

log = logging.getLogger(__name__)

__all__ = ["SolveResult", "solve", "OBJ_SCALE", "SOLVERS", "FATROP_SUCCESS"]

OBJ_SCALE = 10.0
SOLVERS = ("ipopt", "fatrop")
FATROP_SUCCESS = "FATROP_Success"
_ITER = re.compile(r"^\s*(\d+)r?\s+([-+0-9.eE]+)\s+([-+0-9.eE]+)\s+([-+0-9.eE]+)\s+([-+0-9.eE]+)")


@dataclass
class SolveResult:
    """One solve: the solver's status, statistics, the solution in physical units."""

    solver: str
    status: str
    success: bool
    objective: float
    iterations: int
    solve_time_s: float
    w: np.ndarray
    sol: Solution
    g: np.ndarray
    lam_g: np.ndarray
    stats: dict = field(default_factory=dict)
    progress: list = field(default_factory=list)        # (iteration, objective, inf_pr, inf_du)


class _FdLogger:
    """Capture the process's file descriptor 1 (the solvers' C-level printing) while solving;
    log iteration lines at INFO (every ``every``-th) and everything at DEBUG."""

    def __init__(self, label: str, every: int = 10):
        self.label, self.every = label, every
        self.rows: list = []
        self._buf = b""

    @contextmanager
    def capture(self):
        try:
            sys.stdout.flush()
            fd = sys.stdout.fileno()
        except (AttributeError, ValueError, OSError):
            yield self
            return
        saved = os.dup(fd)
        r, w = os.pipe()
        os.dup2(w, fd)
        os.close(w)
        th = threading.Thread(target=self._read, args=(r,), daemon=True)
        th.start()
        try:
            yield self
        finally:
            try:
                sys.stdout.flush()
            except (AttributeError, ValueError, OSError):
                pass
            os.dup2(saved, fd)
            os.close(saved)
            th.join(timeout=10)

    def _read(self, r: int) -> None:
        with os.fdopen(r, "rb") as fh:
            for raw in fh:
                self._line(raw.decode("utf-8", "replace").rstrip())

    def _line(self, line: str) -> None:
        m = _ITER.match(line)
        if m and "iter" not in line:
            it, obj, pr, du, mu = (float(x) for x in m.groups())
            self.rows.append((int(it), obj, pr, du))
            if int(it) % self.every == 0:
                log.info("%s iteration %d: objective %.6g (scaled), inf_pr %.2e, inf_du %.2e, lg(mu) %.1f",
                         self.label, int(it), obj, pr, du, mu)
            else:
                log.debug("%s %s", self.label, line)
        elif line.strip():
            log.debug("%s %s", self.label, line)


def solver_options(nlp: StagedNLP, solver: str, oc) -> dict:
    """``nlpsol`` options of ``solver`` from the config's ``ocp`` block."""
    if solver == "ipopt":
        opts = {
            "ipopt.tol": float(oc.tol),
            "ipopt.constr_viol_tol": float(oc.constr_viol_tol),
            "ipopt.max_iter": int(oc.max_iter),
            "ipopt.print_level": 5,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "ipopt.acceptable_iter": 0,              # no early 'acceptable' stop
            "ipopt.sb": "yes",
            "print_time": False,
        }
        if oc.hessian == "exact":
            opts.update(nlp.ipopt_options())
        else:
            opts.update({k: v for k, v in nlp.ipopt_options().items() if k != "hess_lag"})
            opts["ipopt.hessian_approximation"] = "limited-memory"
        return opts
    if solver == "fatrop":
        return {**nlp.fatrop_structure(), "print_time": False,
                "fatrop": {"tol": float(oc.tol), "max_iter": int(oc.max_iter), "print_level": 5}}
    raise ValueError(f"ocp.solver: {solver!r} is not one of {list(SOLVERS)}")


def solve(tr: Transcription, nlp: StagedNLP, guess: Solution, solver: str | None = None) -> SolveResult:
    """Solve from ``guess`` (``solver`` default ``ocp.solver``); the objective is scaled by
    ``OBJ_SCALE / J(guess)`` (the stage parameters carry the scale)."""
    import casadi as ca

    oc = tr.pb.oc
    solver = solver or oc.solver
    lbx, ubx = tr.bounds_x()
    lbg, ubg, _ = tr.bounds_g()
    x0 = np.clip(tr.pack(guess), lbx, ubx)
    tr.cost_scale = 1.0
    J0 = float(nlp.functions["nlp_f"](x0, tr.stage_params()))
    tr.cost_scale = OBJ_SCALE / max(J0, 1e-12)
    p = tr.stage_params()
    opts = solver_options(nlp, solver, oc)
    if solver == "fatrop" and not nlp.compiled:
        log.warning("FATROP without compiled functions: derivatives by CasADi's AD of the interpreted "
                    "oracle (slow)")
    S = ca.nlpsol("ocp", solver, nlp.oracle(), opts)
    cap = _FdLogger(solver.upper())
    t0 = time.perf_counter()
    with cap.capture():
        sol = S(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    dt = time.perf_counter() - t0
    st = S.stats()
    if solver == "fatrop":
        rs = st.get("return_status", -1)
        status = FATROP_SUCCESS if rs == 0 else f"FATROP_Failed_{rs}"
    else:
        status = str(st.get("return_status", "unknown"))
    success = bool(st.get("success", False)) and (status in ("Solve_Succeeded", FATROP_SUCCESS))
    w = np.asarray(sol["x"]).reshape(-1)
    keep = {k: float(v) for k, v in st.items()
            if (k.startswith("t_wall_") or k.startswith("n_call_")) and isinstance(v, (int, float))}
    if solver == "fatrop" and isinstance(st.get("fatrop"), dict):
        keep.update({f"fatrop_{k}": float(v) for k, v in st["fatrop"].items() if isinstance(v, (int, float))})
    it = int(st.get("iter_count", -1))
    if cap.rows:
        log.info("%s finished: %s after %d iterations, %.1f s (objective %.6g scaled, inf_pr %.2e, inf_du %.2e)",
                 solver.upper(), status, it, dt, *cap.rows[-1][1:])
    else:
        log.info("%s finished: %s after %d iterations, %.1f s", solver.upper(), status, it, dt)
    return SolveResult(solver, status, success, float(sol["f"]) / tr.cost_scale, it, dt, w, tr.unpack(w),
                       np.asarray(sol["g"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1), keep, cap.rows)
