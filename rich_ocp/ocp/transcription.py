"""Transcriptions of the OCP into a stage-structured NLP (:class:`rich_ocp.ocp.nlp.StagedNLP`).

Both transcriptions share the knots ``t_k = k T/N`` (uniform over the plan), ``d`` nodes
``τ_1..τ_d`` per interval (Legendre or Radau roots; ``ocp.collocation``, ``ocp.degree``)
and, at every node, the internal-force coordinates ``z = (λ_1..3, ξ, f_n)`` of
:meth:`rich_ocp.ocp.problem.Problem.pen_states`: the pen's Newton–Euler equations hold for
any ``z``. Control functions inside an interval are the Lagrange polynomials (degree
``d − 1``) through their node values, extrapolated to the interval's ends (collocation's
dense trajectory: in an interval with a touch-down or lift-off inside it, ``z`` is that of the
nearest node of the sample's contact phase, :meth:`Collocation.dense_z`).

Sticking removes three of each finger's four degrees of freedom, so the finger motion has
one free coordinate per finger. Imposing the three sticking equations on all four joints at
several points per interval over-determines a C¹ piecewise polynomial (the joints that the
contact fixes, e.g. the abduction of the index finger, would then follow an unstable slope
recursion, and ``q̇(T) = 0`` becomes a dependent row); both transcriptions therefore treat the
constrained motion exactly and leave the free coordinate to the optimiser:

``collocation`` (default, :class:`Collocation`: minimal coordinates, inverse dynamics)
    States ``x_k = (q_r, q̇_r)`` (3 + 3): per finger one *redundant joint* (the one whose
    removal leaves the best-conditioned 3x3 contact Jacobian ``J_a`` along the guess, see
    :func:`rich_ocp.ocp.problem.redundant_joints`). Its acceleration at the nodes is the
    control, ``q̈_r(t)`` their Lagrange polynomial, ``q_r(t) = q_r,k + (t − t_k) q̇_r,k + ∬ q̈_r``
    (degree ``d + 1``, C¹ at the knots; linear gap rows). The other nine joints ``q_a`` at
    each node are algebraic variables with the sticking rows ``c(q) = C(t)`` (the material
    contact point on the pen-fixed point: exact at every node), their velocities and
    accelerations follow exactly from sticking, ``q̇_a = J_a⁻¹ (Ċ − J_r q̇_r)``, ``q̈_a = J_a⁻¹
    (C̈ − J̇ q̇ − J_r q̈_r)``, and the finger dynamics hold at every node by defining the torque
    there, ``τ_j = M q̈ + C q̇ + g + D q̇ + J_cᵀ f`` (recursive Newton–Euler; torque limits as
    path rows). Between nodes the dense trajectory (:meth:`Collocation.dense`) solves the same
    sticking equations for ``q_a`` at every sample, so sticking holds along the whole
    trajectory.

``multiple_shooting`` (:class:`Shooting`: full coordinates, forward dynamics)
    States ``x_k = (q, q̇)`` (24). Controls: per finger the generalised force along the null
    direction ``n(q)`` of its contact Jacobian, ``u_n = nᵀ τ`` (Lagrange polynomial), and ``z``.
    The finger acceleration ``q̈ = q̈_p + n α`` keeps the contact on the pen at the
    acceleration level (``q̈_p = J⁺ (C̈ − J̇ q̇ − 2β (J q̇ − Ċ) − β² (c − C))``, Baumgarte with
    ``β = M/h``) and ``α`` solves the finger dynamics along ``n``: ``nᵀ (M q̈ + C q̇ + g + D q̇ +
    J_cᵀ f) = u_n``; the torque is then ``τ = M q̈ + ... + J_cᵀ f``. RK4 with ``ocp.rk4_steps``
    substeps per interval; torque limits at the substep starts (and the final knot).

Rest conditions: start in the start posture with ``q̇ = 0`` and ``q̈ = 0`` (collocation:
``q_r``, ``q̇_r`` and ``q̈_r``; shooting: ``q``, ``q̇`` and the null component of ``q̈``), end with
the free coordinate's velocity and acceleration zero; the constrained part of the motion is
at rest there because the pen is (the plan starts and ends with a dwell, ``p̈_e = 0``). The
summary reports the resulting ``|q̇|``, ``|q̈|`` at both ends.

Cost (quadrature: collocation at the nodes, shooting by the trapezoid rule on the substep
grid): ``∫ w_tau ‖τ‖² + w_force ‖f‖² + w_dq ‖q̇‖² + w_ddq ‖q̈‖² + w_centre ‖s(q) − s_pen‖² dt``
— the last term keeps each fingertip sphere's centre near its pen-fixed place (the sphere
pivots about its sticking contact otherwise; the free coordinate chooses how much) — plus a
regularisation of ``f_n`` while the pen is up (where it does not act). Scaling: accelerations
as ``A / 10 rad/s²``, torques ``τ / 0.1 N m``, sticking rows in cm, the objective divided by
its value at the initial guess.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from rich_ocp.core import decide
from rich_ocp.model import kinematics
from rich_ocp.ocp import margin
from rich_ocp.ocp.nlp import StageGroup, StagedNLP
from rich_ocp.ocp.problem import NQ, OCPError, PenPath, PenStates, Problem, redundant_joints

log = logging.getLogger(__name__)

NODE_TIE_BAND_S = 1e-9
"""Two collocation nodes whose distances to a sample time differ by less than this [s] are
equally near (rounding of the node times is ~1e-15 s, node spacing > 1e-3 s)."""

__all__ = ["Scheme", "Transcription", "Collocation", "Shooting", "make_transcription", "Solution", "Dense",
           "A_SCALE", "TAU_SCALE", "L_STICK"]

A_SCALE = 10.0        # rad/s^2: collocation's accelerations are optimised as A / A_SCALE
TAU_SCALE = 0.1       # N m: torque rows / shooting's null-space force controls as tau / TAU_SCALE
L_STICK = 0.01        # m: sticking rows in cm
NZ = 5                # internal-force coordinates per node: lambda (3), xi, fn
W_FN_UP = 1.0         # 1/N^2 s: regularisation of fn while the pen is up
NP0 = 10              # stage parameters before the nodes: p_local (9, unused: in the SX), cost scale
NPN = 130             # stage parameters per node (see Transcription._node_params)
NPI = 25              # atom parameters (per node and finger)
NPR = 81              # shooting: parameters per RK4 time (C, Cd, Cdd, f0, B)


class Scheme:
    """Nodes ``τ_1..τ_d`` in (0, 1] and the polynomial integrals of both transcriptions:
    Lagrange basis ``ℓ_m``, ``a_m(τ) = ∫_0^τ ℓ_m``, ``α_m(τ) = ∫_0^τ (τ − r) ℓ_m(r) dr``;
    quadrature weights ``b_m = a_m(1)``."""

    def __init__(self, kind: str, degree: int):
        import casadi as ca
        from numpy.polynomial import polynomial as P

        if kind not in ("legendre", "radau"):
            raise OCPError(f"ocp.collocation: {kind!r} is not one of ['legendre', 'radau']")
        self.kind, self.d = kind, int(degree)
        self.tau = np.asarray(ca.collocation_points(self.d, kind), float)
        self.ell, self.a, self.alpha = [], [], []
        for m in range(self.d):
            c = np.array([1.0])
            for j in range(self.d):
                if j != m:
                    c = P.polymul(c, np.array([-self.tau[j], 1.0]) / (self.tau[m] - self.tau[j]))
            self.ell.append(c)
            self.a.append(P.polyint(c))
            self.alpha.append(P.polyint(c, 2))
        self.b = self.basis_int(np.array([1.0]))[0]

    def _eval(self, polys, s) -> np.ndarray:
        from numpy.polynomial import polynomial as P

        s = np.atleast_1d(np.asarray(s, float))
        return np.stack([P.polyval(s, c) for c in polys], axis=-1)

    def basis(self, s) -> np.ndarray:
        """``ℓ_m(s)`` (len(s), d)."""
        return self._eval(self.ell, s)

    def basis_int(self, s) -> np.ndarray:
        return self._eval(self.a, s)

    def basis_int2(self, s) -> np.ndarray:
        return self._eval(self.alpha, s)


@dataclass
class Solution:
    """A transcription's variables in physical units: knot states ``X`` (N+1, nx), node
    controls ``U`` (N, d, nv) (collocation: ``q̈_r``; shooting: ``u_n``), internal-force
    coordinates ``Z`` (N, d, 5) and, for collocation, the algebraic joints ``Qa`` (N, d, 9)."""

    X: np.ndarray
    U: np.ndarray
    Z: np.ndarray
    Qa: np.ndarray | None = None


@dataclass
class Dense:
    """The optimum at the times ``t`` (see :func:`rich_ocp.ocp.dense.dense_trajectory`)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    f: np.ndarray
    z: np.ndarray
    pen: PenStates
    extra: dict = field(default_factory=dict)


def _lagrange(sch: Scheme, vals, s: float):
    ell = sch.basis(s)[0]
    return sum(float(ell[m]) * vals[m] for m in range(sch.d))


def n_friction_rows(pb: Problem) -> int:
    return 4 if pb.friction_model == "pyramid" else 1


def _cone_expr(ca, pb: Problem, c_r, c_t, c_z):
    """The friction rows of one contact (each ``>= 0``, with the row ``c_r,min ≤ c_r ≤
    c_max``, ``c_r ≥ 0``; docs/conventions.md, "Friction constraints"): ``friction.model:
    pyramid`` (the default, as in the paper, A.3–A.4) the linearised pyramid
    ``μ_d c_r ∓ c_θ``, ``μ_d c_r ∓ c_z`` (linear in the forces, so in ``z``); ``cone`` the
    exact cone ``μ_d² c_r² − c_θ² − c_z²`` [N²]. The pyramid with the design coefficient
    ``μ_d = 0.5 μ`` lies inside the true cone (``√2 μ_d < μ``). Measured:
    the smoothed cone ``μ_d c_r − sqrt(c_θ² + c_z² + ε²)`` (curvature ~1/ε at zero tangential
    force) stalled FATROP (no convergence in 1000 iterations at N = 20); the squared cone
    converged there but lost IPOPT on the logo at N = 400 (its gradient vanishes with the
    force); the pyramid has neither problem."""
    if pb.friction_model == "pyramid":
        m = pb.mu_d * c_r
        return ca.vertcat(m - c_t, m + c_t, m - c_z, m + c_z)
    return pb.mu_d ** 2 * c_r ** 2 - c_t ** 2 - c_z ** 2


def _cone_rows(ca, pb: Problem, f, ER, ETH, EZ):
    cone, cr = [], []
    for i in range(3):
        fi = f[3 * i:3 * i + 3]
        er, eth, ez = ER[3 * i:3 * i + 3], ETH[3 * i:3 * i + 3], EZ[3 * i:3 * i + 3]
        c_r, c_t, c_z = -ca.dot(er, fi), ca.dot(eth, fi), ca.dot(ez, fi)
        cone.append(_cone_expr(ca, pb, c_r, c_t, c_z))
        cr.append(c_r)
    return ca.vertcat(*cone), ca.vertcat(*cr)


def _tips(ca, pb: Problem, q):
    return ca.vertcat(*[pb.kin.fk_tip[fg](q[4 * i:4 * i + 4]) for i, fg in enumerate(pb.fingers)])


MAX_INTERVALS = 4000
"""The most knot intervals a full-horizon OCP gets (``ocp.knots_per_s`` times a long path's
duration): beyond it the problem is refused with its duration (the MPC re-plans a long path
window by window at a constant cost per second)."""


def n_intervals(oc, duration_s: float) -> int:
    """The OCP's knot intervals over a path of ``duration_s``: ``ocp.n_intervals`` when given, else
    ``round(ocp.knots_per_s · duration_s)`` (at least 2, at most :data:`MAX_INTERVALS`)."""
    if oc.n_intervals is not None:
        return int(oc.n_intervals)
    n = max(2, int(round(float(oc.knots_per_s) * float(duration_s))))
    if n > MAX_INTERVALS:
        raise OCPError(f"ocp.knots_per_s = {oc.knots_per_s:g} gives {n} knot intervals over the path's "
                       f"{duration_s:.1f} s, more than {MAX_INTERVALS}: give ocp.n_intervals (at most {MAX_INTERVALS}), "
                       f"a smaller ocp.knots_per_s, or write the path with the MPC (rich-ocp mpc)")
    return n


class Transcription:
    """Common parts: knots, nodes, the pen at the nodes, the contact-tracking joint guess,
    stage parameters, bounds, packing."""

    kind = ""
    nx = 0
    nv = 0           # node controls per node besides z (and collocation's q_a)
    v_scale = 1.0

    def __init__(self, pb: Problem, N: int | None = None):
        oc = pb.oc
        self.pb = pb
        T = float(pb.plan.duration)
        self.N = int(N or n_intervals(oc, T))
        if self.N < 2:
            raise OCPError(f"ocp.n_intervals = {self.N}: at least 2 intervals are needed")
        self.sch = Scheme(oc.collocation, oc.degree)
        self.d = self.sch.d
        self.t = np.linspace(0.0, T, self.N + 1)
        self.h = float(self.t[1] - self.t[0])
        self.path = PenPath(pb.plan, self.t)
        self.t_nodes = self.t[:-1, None] + self.h * self.sch.tau[None, :]          # (N, d)
        self.nodes = pb.pen_states(self.t_nodes.reshape(-1), self.path)
        self.knots = pb.pen_states(self.t, self.path)
        self.cost_scale = 1.0
        # contact-tracking IK at the knots and nodes, in time order (the guess's joints)
        tt = np.concatenate([self.t[:-1, None], self.t_nodes], axis=1).reshape(-1)
        Ct = np.concatenate([self.knots.C[:-1, None], self.nodes.C.reshape(self.N, self.d, 3, 3)],
                            axis=1).reshape(-1, 3, 3)
        Qt = pb.track(np.concatenate([Ct, self.knots.C[-1:]]))
        Qt = Qt.reshape(-1, NQ)
        self.Q_knots = np.concatenate([Qt[:-1].reshape(self.N, self.d + 1, NQ)[:, 0], Qt[-1:]])
        self.Q_nodes = Qt[:-1].reshape(self.N, self.d + 1, NQ)[:, 1:]
        # the guess's spline through them (Radau's last node is the next knot: once)
        t_all = np.append(tt, self.t[-1])
        keep = np.concatenate([np.diff(t_all) > 1e-12 * max(T, 1.0), [True]])
        self.t_track, self.Q_track = t_all[keep], Qt[keep]

    # ---- parameters
    def _node_params(self, st: PenStates, sl=slice(None), qref=None) -> np.ndarray:
        """(n, NPN): per node C, Cd, Cdd, S, f0, B (column-major), ER, ETH, EZ, pen-up flag,
        the posture reference (12: the contact-tracking IK)."""
        n = len(st.t[sl])
        qref = np.zeros((n, NQ)) if qref is None else qref
        return np.concatenate([st.C[sl].reshape(n, 9), st.Cd[sl].reshape(n, 9), st.Cdd[sl].reshape(n, 9),
                               st.S[sl].reshape(n, 9), st.f0[sl], st.B[sl].transpose(0, 2, 1).reshape(n, 45),
                               st.ER[sl].reshape(n, 9), st.ETH[sl].reshape(n, 9), st.EZ[sl].reshape(n, 9),
                               (~st.down[sl]).astype(float)[:, None], qref], axis=1)

    @staticmethod
    def _unpack_node(ca, pn):
        return {"C": pn[0:9], "Cd": pn[9:18], "Cdd": pn[18:27], "S": pn[27:36], "f0": pn[36:45],
                "B": ca.reshape(pn[45:90], 9, 5), "ER": pn[90:99], "ETH": pn[99:108], "EZ": pn[108:117],
                "up": pn[117], "qref": pn[118:130]}

    def _head(self) -> np.ndarray:
        return np.concatenate([self.pb.p_local.reshape(-1), [self.cost_scale]])

    def _first_params(self) -> np.ndarray:
        raise NotImplementedError

    def _extra_params(self, k: int) -> np.ndarray:
        return np.zeros(0)

    def stage_params(self) -> np.ndarray:
        """The NLP parameter vector ``p`` (all stages)."""
        NPn = self._node_params(self.nodes, qref=self.Q_nodes.reshape(-1, NQ)).reshape(self.N, -1)
        rows = []
        for k in range(self.N):
            extra = self._first_params() if k == 0 else np.zeros(0)
            rows.append(np.concatenate([self._head(), NPn[k], self._extra_params(k), extra]))
        return np.concatenate(rows)

    # ---- groups and the NLP
    def groups(self) -> list:
        N = self.N
        gs = [self.stage_group("first", True, False, 1)]
        if N > 2:
            gs.append(self.stage_group("mid", False, False, N - 2))
        gs.append(self.stage_group("last", False, True, 1))
        gs.append(StageGroup("term", self.terminal_fun(), 1))
        return gs

    def terminal_layout(self) -> list:
        """The terminal stage's rows: the free coordinates' velocities at rest."""
        return [("rest_dq_end", 3, 0.0, 0.0)]

    def stage_group(self, name: str, first: bool, last: bool, count: int) -> StageGroup:
        return StageGroup(name, self.stage_fun(first=first, last=last), count)

    def build(self, compile: bool = True) -> StagedNLP:
        name = f"ocp_{self.kind}_{self.sch.kind}{self.d}_N{self.N}" + self._name_suffix()
        self.nlp = StagedNLP.build(self.groups(), name, compile=compile)
        return self.nlp

    def _name_suffix(self) -> str:
        return ""

    def bounds_g(self) -> tuple[np.ndarray, np.ndarray, list]:
        """``lbg, ubg`` and the row groups ``[(name, stage, start, stop)]``."""
        lb, ub, groups = [], [], []
        off = 0
        for k in range(self.N + 1):
            if k < self.N:
                layout = [("gap", self.nx, 0.0, 0.0)] + self.row_layout(first=k == 0, last=k == self.N - 1)
            else:
                layout = self.terminal_layout()
            for name, n, lo, hi in layout:
                lb.append(np.broadcast_to(np.asarray(lo, float), (n,)).copy())
                ub.append(np.broadcast_to(np.asarray(hi, float), (n,)).copy())
                groups.append((name, k, off, off + n))
                off += n
        return np.concatenate(lb), np.concatenate(ub), groups

    def _z_bounds(self, down) -> tuple[np.ndarray, np.ndarray]:
        pb = self.pb
        lo = np.full((len(down), NZ), -np.inf)
        hi = np.full((len(down), NZ), np.inf)
        lo[:, 3] = 0.0
        lo[:, 4] = np.where(down, pb.fn_min, -np.inf)
        hi[:, 4] = np.where(down, pb.fn_max, np.inf)
        return lo, hi

    def nu(self) -> int:
        return self.d * (self.nv + NZ)

    # ---- packing
    def pack(self, sol: Solution) -> np.ndarray:
        parts = []
        for k in range(self.N + 1):
            parts.append(sol.X[k])
            if k < self.N:
                parts.append(self._pack_u(sol, k))
        return np.concatenate(parts)

    def _pack_u(self, sol: Solution, k: int) -> np.ndarray:
        return np.concatenate([(sol.U[k] / self.v_scale).reshape(-1), sol.Z[k].reshape(-1)])

    def unpack(self, w) -> Solution:
        w = np.asarray(w, float).reshape(-1)
        N, d, nx = self.N, self.d, self.nx
        nz = nx + self.nu()
        X = np.zeros((N + 1, nx))
        U = np.zeros((N, d, self.nv))
        Z = np.zeros((N, d, NZ))
        for k in range(N):
            blk = w[k * nz:(k + 1) * nz]
            X[k] = blk[:nx]
            U[k] = blk[nx:nx + d * self.nv].reshape(d, self.nv) * self.v_scale
            Z[k] = blk[nz - d * NZ:].reshape(d, NZ)
        X[N] = w[N * nz:]
        return Solution(X, U, Z)

    def bounds_x(self) -> tuple[np.ndarray, np.ndarray]:
        zl, zh = self._z_bounds(self.nodes.down)
        xl, xh = self._x_bounds()
        lb, ub = [], []
        for k in range(self.N + 1):
            lb.append(xl)
            ub.append(xh)
            if k < self.N:
                ul, uh = self._u_bounds(k)
                lb += [ul, zl[k * self.d:(k + 1) * self.d].reshape(-1)]
                ub += [uh, zh[k * self.d:(k + 1) * self.d].reshape(-1)]
        return np.concatenate(lb), np.concatenate(ub)

    # ---- common outputs
    def knot_states(self, sol: Solution) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles and velocities (N+1, 12) at the knots."""
        d = self.dense(sol, self.t)
        return d.q, d.dq

    def guess_z_times(self) -> np.ndarray:
        return self.nodes.t


# --------------------------------------------------------------------------------------
# Direct collocation in minimal coordinates
# --------------------------------------------------------------------------------------
class Collocation(Transcription):
    kind = "collocation"
    nx = 6
    nv = 3
    v_scale = A_SCALE
    start = "rest"       # first stage: "rest" (q_r = start posture, q̇_r = 0, q̈_r = 0) | "state" (x_0 given, :mod:`.mpc`)
    end_rest = True      # last stage: q̈_r = 0 at the end and the terminal q̇_r = 0

    def __init__(self, pb: Problem, N: int | None = None):
        super().__init__(pb, N)
        self.red, self.red_smin = redundant_joints(pb, self.Q_track)
        if self.red_smin.min() < 1e-3:
            i = int(np.argmin(self.red_smin))
            raise OCPError(f"finger {pb.fingers[i]}: its contact Jacobian is near-singular along the path "
                           f"(smallest singular value {self.red_smin[i]:.2g} m/rad); the path or grasp is "
                           "at the edge of the finger's workspace")
        self.jr = np.array([4 * i + self.red[i] for i in range(3)])          # redundant joints (of 12)
        self.ja = np.array([j for j in range(NQ) if j not in set(self.jr)])  # the other nine

    def nu(self) -> int:
        return self.d * (3 + 9 + NZ)

    def _first_params(self) -> np.ndarray:
        return self.pb.q_start[self.jr]

    def _extra_params(self, k: int) -> np.ndarray:
        return margin.stage_params(self, k)

    # ---- the stage through per-(node, finger) atoms and the chain rule
    def atoms(self):
        """Per finger the SX atom ``φ_i(y, π) -> (rows, l)`` of one node: ``y = (q_i (4),
        q̇_r, q̈_r, f_i (3))``, ``π = (C, Ċ, C̈, S, e_r, e_θ, e_z)`` of the contact (21);
        rows = sticking (3, cm), torque (4, /0.1 N m), ``c_r``, cone; ``l`` the cost
        integrand (:meth:`rich_ocp.ocp.problem.Problem.finger_node`). With its Jacobian, the
        gradient of ``l`` and the Hessian of ``σ l + λᵀ rows`` in ``y``."""
        import casadi as ca

        if getattr(self, "_atoms", None) is not None:
            return self._atoms
        pb, oc = self.pb, self.pb.oc
        out = []
        for i, fg in enumerate(pb.fingers):
            r = int(self.red[i])
            y = ca.SX.sym("y", 9)
            par = ca.SX.sym("pi", NPI)
            qi, dqr, ddqr, fi = y[0:4], y[4], y[5], y[6:9]
            C, Cd, Cdd, S = par[0:3], par[3:6], par[6:9], par[9:12]
            ER, ETH, EZ, qref = par[12:15], par[15:18], par[18:21], par[21:25]
            nd = pb.finger_node(ca, i, r, qi, dqr, ddqr, fi, Cd, Cdd)
            c, tau, dq, ddq = nd["c"], nd["tau"], nd["dq"], nd["ddq"]
            c_r, c_t, c_z = -ca.dot(ER, fi), ca.dot(ETH, fi), ca.dot(EZ, fi)
            cone = _cone_expr(ca, pb, c_r, c_t, c_z)
            cen = nd["tip"] - S
            l = (oc.w_tau * ca.sumsqr(tau) + oc.w_force * ca.sumsqr(fi) + oc.w_dq * ca.sumsqr(dq)
                 + oc.w_ddq * ca.sumsqr(ddq) + oc.w_centre * ca.sumsqr(cen) + oc.w_posture * ca.sumsqr(qi - qref))
            rows = ca.vertcat((c - C) / L_STICK, tau / TAU_SCALE, c_r, cone)
            sig = ca.SX.sym("sigma")
            lam = ca.SX.sym("lam", rows.shape[0])
            H, _ = ca.hessian(sig * l + ca.dot(lam, rows), y)
            H = 0.5 * (H + H.T)
            fe = ca.Function(f"atom_{fg}", [y, par], [rows, l])
            fj = ca.Function(f"atom_jac_{fg}", [y, par], [ca.jacobian(rows, y), ca.gradient(l, y)])
            fgr = ca.Function(f"atom_grad_{fg}", [y, par], [ca.gradient(l, y)])
            fh = ca.Function(f"atom_hess_{fg}", [y, par, sig, lam], [H])
            out.append({"eval": fe, "jac": fj, "grad": fgr, "hess": fh})
        self._atoms = out
        return out

    def _maps(self, ca, z, pk, first: bool):
        """SX: the atom inputs of a stage, ``Y_i`` (9 x d) and ``Π_i`` (21 x d) per finger,
        as functions of ``z = (x, u)`` and the stage parameters; and the stage's linear parts
        (next state ``F z``, first/last rest rows, the ``f_n`` regulariser's weights)."""
        d, h, sch = self.d, self.h, self.sch
        nz = z.shape[0]
        iA = lambda m, i: 6 + 3 * m + i                      # noqa: E731  (scaled q̈_r of node m, finger i)
        iQa = lambda j, m: 6 + 3 * d + 9 * j + m             # noqa: E731
        iZ = lambda j, m: 6 + 12 * d + NZ * j + m            # noqa: E731
        a_int = sch.basis_int(sch.tau)
        a_int2 = sch.basis_int2(sch.tau)
        Y = [[None] * d for _ in range(3)]
        PI = [[None] * d for _ in range(3)]
        for j in range(d):
            P = self._unpack_node(ca, pk[NP0 + NPN * j:NP0 + NPN * (j + 1)])
            zj = z[iZ(j, 0):iZ(j, 0) + NZ]
            f = P["f0"] + ca.mtimes(P["B"], zj)
            for i in range(3):
                r = int(self.red[i])
                a = [m for m in range(4) if m != r]
                q = [None] * 4
                for m, jj in enumerate(a):
                    q[jj] = z[iQa(j, 3 * i + m)]
                q[r] = (z[i] + h * sch.tau[j] * z[3 + i]
                        + sum(h * h * a_int2[j, m] * A_SCALE * z[iA(m, i)] for m in range(d)))
                dqr = z[3 + i] + sum(h * a_int[j, m] * A_SCALE * z[iA(m, i)] for m in range(d))
                ddqr = A_SCALE * z[iA(j, i)]
                Y[i][j] = ca.vertcat(*q, dqr, ddqr, f[3 * i:3 * i + 3])
                PI[i][j] = ca.vertcat(*[P[k][3 * i:3 * i + 3] for k in ("C", "Cd", "Cdd", "S", "ER", "ETH", "EZ")],
                                      P["qref"][4 * i:4 * i + 4])
        b1 = sch.basis_int(1.0)[0]
        b2 = sch.basis_int2(1.0)[0]
        F = ca.vertcat(*[z[i] + h * z[3 + i] + sum(h * h * b2[m] * A_SCALE * z[iA(m, i)] for m in range(d))
                         for i in range(3)],
                       *[z[3 + i] + sum(h * b1[m] * A_SCALE * z[iA(m, i)] for m in range(d)) for i in range(3)])
        rows_first = rows_last = None
        if first and self.start == "state":
            npk = pk.shape[0]
            rows_first = z[0:6] - pk[npk - 6:npk]
        elif first:
            l0 = sch.basis(0.0)[0]
            npk = pk.shape[0]
            rows_first = ca.vertcat(z[0:3] - pk[npk - 3:npk], z[3:6],
                                    *[sum(l0[m] * z[iA(m, i)] for m in range(d)) for i in range(3)])
        l1 = sch.basis(1.0)[0]
        rows_last = ca.vertcat(*[sum(l1[m] * z[iA(m, i)] for m in range(d)) for i in range(3)])
        fn = ca.vertcat(*[z[iZ(j, 4)] for j in range(d)])
        fn_w = ca.vertcat(*[h * sch.b[j] * W_FN_UP * pk[NP0 + NPN * j + 117] for j in range(d)])
        return Y, PI, F, rows_first, rows_last, fn, fn_w

    def stage_group(self, name: str, first: bool, last: bool, count: int) -> StageGroup:
        """The stage as MX: one SX *gather* (atom inputs from ``z`` and ``p``), the atoms
        mapped over the ``d`` nodes per finger, one SX *assembler* (rows, Jacobian ``Σ J_a
        T_a``, Hessian ``Σ T_aᵀ H_a T_a`` with ``T_a = ∂y_a/∂z``, exact: ``y_a`` is affine in
        ``z``)."""
        import casadi as ca

        atoms = self.atoms()
        d, sch = self.d, self.sch
        nx, nu = self.nx, self.nu()
        nz = nx + nu
        npm = margin.n_params(self)
        npk = NP0 + NPN * d + npm + (len(self._first_params()) if first else 0)
        zs, ps = ca.SX.sym("z", nz), ca.SX.sym("p", npk)
        Y, PI, F, rf, rl, fn, fn_w = self._maps(ca, zs, ps, first)
        if not (last and self.end_rest):
            rl = None
        mrows = None
        if npm:
            # the margin rows on the dense grid (rich_ocp.ocp.margin), linear (pyramid) in z
            Zn = [zs[6 + 12 * d + NZ * j:6 + 12 * d + NZ * (j + 1)] for j in range(d)]
            mrows = margin.stage_rows(ca, self, Zn, ps[NP0 + NPN * d:NP0 + NPN * d + npm])
        cs = ps[9]
        wts = [cs * h_b for h_b in (self.h * sch.b)]
        Ymat = [ca.horzcat(*Y[i]) for i in range(3)]
        Pmat = [ca.horzcat(*PI[i]) for i in range(3)]
        gather = ca.Function(f"gather_{name}", [zs, ps], Ymat + Pmat)
        T = [[ca.jacobian(Y[i][j], zs) for j in range(d)] for i in range(3)]       # ∂y/∂z (SX, p-dependent)
        # atom outputs as SX symbols, for the assembler
        nfr = n_friction_rows(self.pb)
        nra = 8 + nfr                                            # rows per atom
        R_ = [ca.SX.sym(f"R{i}", nra, d) for i in range(3)]
        L_ = [ca.SX.sym(f"L{i}", 1, d) for i in range(3)]
        Ja = [[ca.SX.sym(f"J{i}_{j}", atoms[i]["jac"].sparsity_out(0)) for j in range(d)] for i in range(3)]
        Ga = [ca.SX.sym(f"G{i}", 9, d) for i in range(3)]
        Ha = [[ca.SX.sym(f"H{i}_{j}", atoms[i]["hess"].sparsity_out(0)) for j in range(d)] for i in range(3)]

        def rows_of(Rm):
            blocks = {"stick": [], "tau": [], "cr": [], "cone": []}
            for j in range(d):
                for i in range(3):
                    col = Rm[i][:, j]
                    blocks["stick"].append(col[0:3])
                    blocks["tau"].append(col[3:7])
                    blocks["cr"].append(col[7])
                    blocks["cone"].append(col[8:8 + nfr])
            c = [] if rf is None else [rf]
            c += [ca.vertcat(*blocks[k]) for k in ("stick", "tau", "cr", "cone")]
            if mrows is not None:
                c.append(mrows)
            if rl is not None:
                c.append(rl)
            return ca.vertcat(*c)

        c_expr = rows_of(R_)
        l_expr = sum(ca.dot(ca.horzcat(*[wts[j] for j in range(d)]), L_[i]) for i in range(3)) + cs * ca.dot(fn_w, fn * fn)
        nc = c_expr.shape[0]
        lin = [zs, ps]
        asm_eval = ca.Function(f"asm_eval_{name}", lin + R_ + L_, [l_expr, F, c_expr])
        # Jacobian rows: atom rows J_a T_a, linear rows exact
        JT = [[ca.mtimes(Ja[i][j], T[i][j]) for j in range(d)] for i in range(3)]
        blocks = {"stick": [], "tau": [], "cr": [], "cone": []}
        for j in range(d):
            for i in range(3):
                Jm = JT[i][j]
                blocks["stick"].append(Jm[0:3, :])
                blocks["tau"].append(Jm[3:7, :])
                blocks["cr"].append(Jm[7, :])
                blocks["cone"].append(Jm[8:8 + nfr, :])
        Jc = [] if rf is None else [ca.jacobian(rf, zs)]
        Jc += [ca.vertcat(*blocks[k]) for k in ("stick", "tau", "cr", "cone")]
        if mrows is not None:
            Jc.append(ca.jacobian(mrows, zs))
        if rl is not None:
            Jc.append(ca.jacobian(rl, zs))
        Jc = ca.vertcat(*Jc)
        JF = ca.jacobian(F, zs)
        grad_l = sum(wts[j] * ca.mtimes(T[i][j].T, Ga[i][:, j]) for i in range(3) for j in range(d))
        grad_l = grad_l + ca.gradient(cs * ca.dot(fn_w, fn * fn), zs)
        sig = ca.SX.sym("sigma")
        lF = ca.SX.sym("lam_F", F.shape[0])
        lc = ca.SX.sym("lam_c", nc)
        Hs = sum(ca.mtimes(T[i][j].T, ca.mtimes(Ha[i][j], T[i][j])) for i in range(3) for j in range(d))
        Hs = Hs + ca.hessian(sig * cs * ca.dot(fn_w, fn * fn), zs)[0]
        if mrows is not None and self.pb.friction_model != "pyramid":
            m_off = nc - mrows.shape[0] - (rl.shape[0] if rl is not None else 0)
            Hs = Hs + ca.hessian(ca.dot(lc[m_off:m_off + mrows.shape[0]], mrows), zs)[0]
        gL = sig * grad_l - ca.mtimes(JF.T, lF) + ca.mtimes(Jc.T, lc)
        asm_jac = ca.Function(f"asm_jac_{name}", lin + [ca.vertcat(*[ca.vec(Ja[i][j]) for j in range(d)]) for i in range(3)]
                              + Ga, [grad_l, Jc])
        asm_grad = ca.Function(f"asm_grad_{name}", lin + Ga, [grad_l])
        asm_hess = ca.Function(f"asm_hess_{name}", lin + [sig, lF, lc]
                               + [ca.vertcat(*[ca.vec(Ha[i][j]) for j in range(d)]) for i in range(3)] + Ga + [
                                   ca.vertcat(*[ca.vec(Ja[i][j]) for j in range(d)]) for i in range(3)],
                               [Hs, gL])
        # multipliers of each atom's rows from the stage's row multipliers, and the Hessian weights
        n0 = int(rf.shape[0]) if rf is not None else 0
        lam_idx = []
        for i in range(3):
            idx = []
            for j in range(d):
                ks = 3 * j + i
                idx.append([n0 + 3 * ks + m for m in range(3)] + [n0 + 9 * d + 4 * ks + m for m in range(4)]
                           + [n0 + 21 * d + ks] + [n0 + 24 * d + nfr * ks + m for m in range(nfr)])
            lam_idx.append(np.array(idx).T)          # (nra, d)

        def derivs(has_prev: bool, fname: str):
            z = ca.MX.sym("z", nz)
            pk = ca.MX.sym("p", npk)
            sg = ca.MX.sym("sigma")
            lFm = ca.MX.sym("lam_F", F.shape[0])
            lcm = ca.MX.sym("lam_c", nc)
            g_out = gather(z, pk)
            Ys, Ps = g_out[:3], g_out[3:]
            ev = [atoms[i]["eval"].map(d)(Ys[i], Ps[i]) for i in range(3)]
            l, Fv, c = asm_eval(z, pk, *[e[0] for e in ev], *[e[1] for e in ev])
            jv = [atoms[i]["jac"].map(d)(Ys[i], Ps[i]) for i in range(3)]
            Jflat = [ca.vertcat(*[ca.vec(jv[i][0][:, 9 * j:9 * (j + 1)]) for j in range(d)]) for i in range(3)]
            gvs = [jv[i][1] for i in range(3)]
            gl, Jcm = asm_jac(z, pk, *Jflat, *gvs)
            Jr = ca.vertcat(-_dm(ca, JF), Jcm)
            if has_prev:
                Jr = ca.vertcat(ca.horzcat(ca.DM.eye(nx), ca.DM(nx, nu)), Jr)
            Hv = []
            for i in range(3):
                wv = ca.vertcat(*[sg * wts_mx(pk, j) for j in range(d)]).T
                Lam = ca.reshape(lcm[lam_idx[i].T.reshape(-1).tolist()], nra, d)
                Hv.append(atoms[i]["hess"].map(d)(Ys[i], Ps[i], wv, Lam))
            Hflat = [ca.vertcat(*[ca.vec(Hv[i][:, 9 * j:9 * (j + 1)]) for j in range(d)]) for i in range(3)]
            Hm, gLm = asm_hess(z, pk, sg, lFm, lcm, *Hflat, *gvs, *Jflat)
            # gradient of the Lagrangian in p: CasADi AD through the (SX) gather, atoms, assembler
            Lx = sg * l - ca.dot(lFm, Fv) + ca.dot(lcm, c)
            fe = ca.Function(f"{fname}_eval", [z, pk], [l, Fv, c])
            fj = ca.Function(f"{fname}_jac", [z, pk], [gl, Jr])
            fh = ca.Function(f"{fname}_hess", [z, pk, sg, lFm, lcm], [Hm, ca.triu(Hm), gLm])
            fp = ca.Function(f"{fname}_gradp", [z, pk, sg, lFm, lcm], [ca.gradient(Lx, pk)])
            gg = asm_grad(z, pk, *[atoms[i]["grad"].map(d)(Ys[i], Ps[i]) for i in range(3)])
            fg = ca.Function(f"{fname}_grad", [z, pk], [gg])
            return {"eval": fe, "jac": fj, "hess": fh, "gradp": fp, "grad": fg}

        def wts_mx(pk, j):
            return pk[9] * float(self.h * sch.b[j])

        xs, us = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
        pm = ca.MX.sym("p", npk)
        fx = derivs(False, f"coll_{name}_f")["eval"]
        l_, F_, c_ = fx(ca.vertcat(xs, us), pm)
        fun_xu = ca.Function(f"coll_{name}", [xs, us, pm], [F_, c_, l_])
        return StageGroup(name, fun_xu, count, derivs)

    def terminal_fun(self):
        import casadi as ca

        x = ca.SX.sym("x", self.nx)
        rows = x[3:] if self.end_rest else ca.SX(0, 1)
        return ca.Function("terminal", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [ca.SX(0, 1), rows, ca.SX(0)])

    def terminal_layout(self) -> list:
        return super().terminal_layout() if self.end_rest else []

    def row_layout(self, first: bool, last: bool) -> list:
        pb, d = self.pb, self.d
        lay = []
        if first and self.start == "state":
            lay += [("start_x", 6, 0.0, 0.0)]
        elif first:
            lay += [("rest_q0", 3, 0.0, 0.0), ("rest_dq0", 3, 0.0, 0.0), ("rest_ddq0", 3, 0.0, 0.0)]
        lay += [("sticking", 9 * d, 0.0, 0.0),
                ("torque", NQ * d, -pb.tau_max / TAU_SCALE, pb.tau_max / TAU_SCALE),
                ("c_r", 3 * d, pb.c_r_min, pb.c_max), ("cone", 3 * d * n_friction_rows(pb), 0.0, np.inf)]
        lay += margin.layout(self)
        if last and self.end_rest:
            lay.append(("rest_ddq_end", 3, 0.0, 0.0))
        return lay

    def _x_bounds(self):
        pb = self.pb
        return (np.concatenate([pb.q_lo[self.jr], np.full(3, -np.inf)]),
                np.concatenate([pb.q_hi[self.jr], np.full(3, np.inf)]))

    def _u_bounds(self, k: int):
        pb, d = self.pb, self.d
        lo = np.concatenate([np.full(3 * d, -np.inf), np.tile(pb.q_lo[self.ja], d)])
        hi = np.concatenate([np.full(3 * d, np.inf), np.tile(pb.q_hi[self.ja], d)])
        return lo, hi

    def _pack_u(self, sol: Solution, k: int) -> np.ndarray:
        return np.concatenate([(sol.U[k] / A_SCALE).reshape(-1), sol.Qa[k].reshape(-1), sol.Z[k].reshape(-1)])

    def unpack(self, w) -> Solution:
        w = np.asarray(w, float).reshape(-1)
        N, d = self.N, self.d
        nz = self.nx + self.nu()
        X = np.zeros((N + 1, self.nx))
        U = np.zeros((N, d, 3))
        Qa = np.zeros((N, d, 9))
        Z = np.zeros((N, d, NZ))
        for k in range(N):
            blk = w[k * nz:(k + 1) * nz]
            X[k] = blk[:6]
            U[k] = blk[6:6 + 3 * d].reshape(d, 3) * A_SCALE
            Qa[k] = blk[6 + 3 * d:6 + 12 * d].reshape(d, 9)
            Z[k] = blk[6 + 12 * d:].reshape(d, NZ)
        X[N] = w[N * nz:]
        return Solution(X, U, Z, Qa)

    # ---- guess
    def guess(self, Zn: np.ndarray) -> Solution:
        """From the contact-tracking IK (the redundant joints' cubic spline gives their
        velocities and accelerations) and ``Zn`` (N*d, 5) at the nodes."""
        from scipy.interpolate import CubicSpline

        N, d = self.N, self.d
        sp = CubicSpline(self.t_track, self.Q_track[:, self.jr], axis=0, bc_type="clamped")
        X = np.hstack([self.Q_knots[:, self.jr], sp(self.t, 1)])
        X[0] = np.concatenate([self.pb.q_start[self.jr], np.zeros(3)])
        X[-1, 3:] = 0.0
        U = sp(self.t_nodes.reshape(-1), 2).reshape(N, d, 3)
        Qa = self.Q_nodes[:, :, self.ja]
        return Solution(X, U, np.asarray(Zn, float).reshape(N, d, NZ), Qa)

    # ---- dense trajectory
    def dense_z(self, sol: Solution, t, k, L, down) -> np.ndarray:
        """The internal-force coordinates ``z`` at the times ``t`` (intervals ``k``, Lagrange
        basis ``L``, pen-down flags ``down``): the Lagrange polynomial through the interval's
        nodes where those nodes share the sample's contact phase (pen on / off the paper), else
        (an interval with a touch-down or lift-off inside it) the value at the nearest node of
        the sample's phase. The paper's force switches on and off at such a time, so the
        fingertip forces jump there; a polynomial through nodes of both phases would swing
        across the cones between the nodes (measured on the logo: pyramid margins down to
        −0.87 N with the physical μ). Any ``z`` satisfies the pen's Newton–Euler equations and
        the torques follow from it by inverse dynamics, so the dense trajectory stays exact.
        Nodes within :data:`NODE_TIE_BAND_S` of equally near are a tie, taken by the later node."""
        z = np.einsum("nm,nmj->nj", L, sol.Z[k])
        nd = self.nodes.down.reshape(self.N, self.d)
        mixed = ~np.all(nd[k] == down[:, None], axis=1)
        if mixed.any():
            tn = self.t_nodes.reshape(-1)
            Zf = sol.Z.reshape(-1, sol.Z.shape[-1])
            dn = nd.reshape(-1)
            for ph in (False, True):
                sel = np.flatnonzero(mixed & (down == ph))
                cand = np.flatnonzero(dn == ph)
                if len(sel) and len(cand):
                    # the nearest node; two nodes equidistant (a sample at a knot between two
                    # intervals' symmetric nodes) go to the later one, the interval starting there
                    dist = np.abs(tn[cand][None, :] - t[sel][:, None])[:, ::-1]
                    last, _ = decide.first_near_min(dist, NODE_TIE_BAND_S)
                    z[sel] = Zf[cand[len(cand) - 1 - last]]
        return z

    def dense(self, sol: Solution, t) -> Dense:
        """The optimum at the times ``t``: ``q_r`` from its polynomial, ``q_a`` by solving the
        sticking equations (Newton from the node values' Lagrange interpolation), velocities
        and accelerations from sticking, torques by inverse dynamics, forces from ``z``
        (:meth:`dense_z`) and the pen's Newton–Euler solution at ``t``."""
        K = kinematics
        pb, sch, h = self.pb, self.sch, self.h
        t = np.atleast_1d(np.asarray(t, float))
        n = len(t)
        k, s = self.path.interval(t)
        L, a, al = sch.basis(s), sch.basis_int(s), sch.basis_int2(s)
        Xk = sol.X[k]
        Ak = sol.U[k]
        ddqr = np.einsum("nm,nmj->nj", L, Ak)
        dqr = Xk[:, 3:] + h * np.einsum("nm,nmj->nj", a, Ak)
        qr = Xk[:, :3] + h * s[:, None] * Xk[:, 3:] + h * h * np.einsum("nm,nmj->nj", al, Ak)
        qa = np.einsum("nm,nmj->nj", L, sol.Qa[k])
        st = pb.pen_states(t, self.path)
        z = self.dense_z(sol, t, k, L, st.down)
        q = np.zeros((n, NQ))
        q[:, self.jr], q[:, self.ja] = qr, qa
        dq = np.zeros((n, NQ))
        ddq = np.zeros((n, NQ))
        worst = 0.0
        for i, chain in enumerate(pb.chains):
            r = int(self.red[i])
            ai = [m for m in range(4) if m != r]
            qi = q[:, 4 * i:4 * i + 4].copy()
            for _ in range(30):
                fr = K.frames(K.NUMPY, chain, qi)
                c = K.point(K.NUMPY, fr, pb.p_local[i])
                e = st.C[:, i] - c
                err = float(np.abs(e).max()) if n else 0.0
                if err < 1e-14:
                    break
                J = K.point_jacobian(K.NUMPY, fr, c)
                qi[:, ai] += np.linalg.solve(J[:, :, ai], e[..., None])[..., 0]
            worst = max(worst, err)
            q[:, 4 * i:4 * i + 4] = qi
            fr = K.frames(K.NUMPY, chain, qi)
            c = K.point(K.NUMPY, fr, pb.p_local[i])
            J = K.point_jacobian(K.NUMPY, fr, c)
            dqi = np.zeros((n, 4))
            dqi[:, r] = dqr[:, i]
            dqi[:, ai] = np.linalg.solve(J[:, :, ai], (st.Cd[:, i] - J[:, :, r] * dqr[:, i:i + 1])[..., None])[..., 0]
            a0 = np.asarray(pb.f_point[i].map(n)(qi.T, dqi.T)[2]).T if n else np.zeros((0, 3))
            ddqi = np.zeros((n, 4))
            ddqi[:, r] = ddqr[:, i]
            ddqi[:, ai] = np.linalg.solve(J[:, :, ai], (st.Cdd[:, i] - a0 - J[:, :, r] * ddqr[:, i:i + 1])[..., None])[..., 0]
            dq[:, 4 * i:4 * i + 4], ddq[:, 4 * i:4 * i + 4] = dqi, ddqi
        if worst > 1e-9:
            raise OCPError(f"dense trajectory: the sticking equations did not converge (residual {worst:.2g} m)")
        f = st.forces(z)
        tau = np.asarray(pb.f_id.map(n)(q.T, dq.T, ddq.T, f.T)).T if n else np.zeros((0, NQ))
        return Dense(t, q, dq, ddq, tau, f, z, st)


def _dm(ca, e):
    """An SX expression without symbols as a (sparse) DM."""
    return ca.DM(ca.Function("c", [], [e])()["o0"])


# --------------------------------------------------------------------------------------
# Multiple shooting in full coordinates
# --------------------------------------------------------------------------------------
class Shooting(Transcription):
    kind = "multiple_shooting"
    nx = 2 * NQ
    nv = 3
    v_scale = TAU_SCALE

    def __init__(self, pb: Problem, N: int | None = None):
        super().__init__(pb, N)
        self.M = int(pb.oc.rk4_steps)
        self.beta = self.M / self.h
        self.s_rk = np.arange(2 * self.M + 1) / (2 * self.M)
        self.rk = pb.pen_states((self.t[:-1, None] + self.h * self.s_rk[None, :]).reshape(-1), self.path)
        self._rk_fun = None

    def _name_suffix(self) -> str:
        return f"_rk{self.M}"

    def _first_params(self) -> np.ndarray:
        return self.pb.q_start

    def _rk_params(self, st: PenStates, sl) -> np.ndarray:
        n = len(st.t[sl])
        return np.concatenate([st.C[sl].reshape(n, 9), st.Cd[sl].reshape(n, 9), st.Cdd[sl].reshape(n, 9),
                               st.f0[sl], st.B[sl].transpose(0, 2, 1).reshape(n, 45)], axis=1)

    def _extra_params(self, k: int) -> np.ndarray:
        n = 2 * self.M + 1
        return self._rk_params(self.rk, slice(k * n, (k + 1) * n)).reshape(-1)

    # ---- the constrained finger dynamics, one finger at a time
    def accel(self, ca, q, dq, un, f, C, Cd, Cdd):
        """``q̈`` (12) and ``τ`` (12) of the reduced dynamics (see the module docstring), one
        finger at a time by :meth:`rich_ocp.ocp.problem.Problem.finger_fd`."""
        ddq, taus = [], []
        for i in range(3):
            sl = slice(4 * i, 4 * i + 4)
            a_, t_ = self.pb.finger_fd(ca, i, q[sl], dq[sl], un[i], f[3 * i:3 * i + 3], C[3 * i:3 * i + 3],
                                       Cd[3 * i:3 * i + 3], Cdd[3 * i:3 * i + 3], self.beta)
            ddq.append(a_)
            taus.append(t_)
        return ca.vertcat(*ddq), ca.vertcat(*taus)

    def _rk_unpack(self, ca, pr):
        return (pr[0:9], pr[9:18], pr[18:27], pr[27:36], ca.reshape(pr[36:81], 9, 5))

    def stage_fun(self, first: bool, last: bool):
        import casadi as ca

        pb, oc, d, h, sch, M = self.pb, self.pb.oc, self.d, self.h, self.sch, self.M
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu())
        n_rk = 2 * M + 1
        npk = NP0 + NPN * d + NPR * n_rk + (NQ if first else 0)
        pk = ca.SX.sym("p", npk)
        q, dq = x[:NQ], x[NQ:]
        Un = [TAU_SCALE * u[3 * m:3 * (m + 1)] for m in range(d)]
        Zs = [u[3 * d + NZ * m:3 * d + NZ * (m + 1)] for m in range(d)]
        rk0 = NP0 + NPN * d

        def at(i_rk, xx):
            C, Cd, Cdd, f0, B = self._rk_unpack(ca, pk[rk0 + NPR * i_rk:rk0 + NPR * (i_rk + 1)])
            s = float(self.s_rk[i_rk])
            f = f0 + B @ _lagrange(sch, Zs, s)
            ddq, tau = self.accel(ca, xx[:NQ], xx[NQ:], _lagrange(sch, Un, s), f, C, Cd, Cdd)
            return ddq, tau, f

        def ode(xx, i_rk):
            ddq, tau, f = at(i_rk, xx)
            return ca.vertcat(xx[NQ:], ddq), tau, f, ddq

        hs = h / M
        xs = x
        taus, cost = [], 0
        samples = []
        for m in range(M):
            i0 = 2 * m
            k1, tau, f, ddq = ode(xs, i0)
            taus.append(tau / TAU_SCALE)
            samples.append((xs, tau, f, ddq))
            k2 = ode(xs + hs / 2 * k1, i0 + 1)[0]
            k3 = ode(xs + hs / 2 * k2, i0 + 1)[0]
            k4 = ode(xs + hs * k3, i0 + 2)[0]
            xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _, tau1, f1, ddq1 = ode(xs, 2 * M)
        samples.append((xs, tau1, f1, ddq1))
        if last:
            taus.append(tau1 / TAU_SCALE)
        # the trapezoid rule on the substep grid (posture reference: the nodes' Lagrange polynomial)
        qrefs = [pk[NP0 + NPN * j + 118:NP0 + NPN * j + 130] for j in range(d)]
        for m, (xx, tau, f, ddq) in enumerate(samples):
            wgt = hs * (0.5 if m in (0, M) else 1.0)
            qref = _lagrange(sch, qrefs, float(m) / M)
            lj = (oc.w_tau * ca.sumsqr(tau) + oc.w_force * ca.sumsqr(f) + oc.w_dq * ca.sumsqr(xx[NQ:])
                  + oc.w_ddq * ca.sumsqr(ddq) + oc.w_posture * ca.sumsqr(xx[:NQ] - qref))
            cost = cost + wgt * lj
        crs, cones = [], []
        for j in range(d):
            P = self._unpack_node(ca, pk[NP0 + NPN * j:NP0 + NPN * (j + 1)])
            fj = P["f0"] + P["B"] @ Zs[j]
            cone, cr = _cone_rows(ca, pb, fj, P["ER"], P["ETH"], P["EZ"])
            cones.append(cone)
            crs.append(cr)
            cost = cost + h * float(sch.b[j]) * W_FN_UP * P["up"] * Zs[j][4] ** 2
        cost = cost + self._centre_cost(ca, samples, pk, rk0, hs)
        rows = []
        if first:
            rows += [q - pk[npk - NQ:], dq]
            ddq0 = samples[0][3]
            nv = pb.f_null(q)
            rows.append(ca.vertcat(*[ca.dot(nv[4 * i:4 * i + 4], ddq0[4 * i:4 * i + 4]) for i in range(3)]))
        rows += [ca.vertcat(*taus), ca.vertcat(*crs), ca.vertcat(*cones)]
        if last:
            nv = pb.f_null(xs[:NQ])
            rows.append(ca.vertcat(*[ca.dot(nv[4 * i:4 * i + 4], ddq1[4 * i:4 * i + 4]) for i in range(3)]))
        name = "shoot_" + ("first" if first else "last" if last else "mid")
        return ca.Function(name, [x, u, pk], [xs, ca.vertcat(*rows), pk[9] * cost])

    def _centre_cost(self, ca, samples, pk, rk0, hs):
        """``w_centre ∫ ‖s(q) − s_pen‖²`` by the trapezoid rule: the pen-fixed sphere centres
        at the RK4 grid times follow from the contacts ``C`` there and the start geometry
        (``s_pen = C + (S − C)`` at the node, which is rigid in the pen frame)."""
        pb, oc, M = self.pb, self.pb.oc, self.M
        if oc.w_centre == 0:
            return 0
        out = 0
        for m, (xx, *_rest) in enumerate(samples):
            pr = pk[rk0 + NPR * 2 * m:rk0 + NPR * (2 * m + 1)]
            C = pr[0:9]
            off = self._centre_offsets(ca, pk, m)
            cen = _tips(ca, pb, xx[:NQ]) - (C + off)
            out = out + hs * (0.5 if m in (0, M) else 1.0) * oc.w_centre * ca.sumsqr(cen)
        return out

    def _centre_offsets(self, ca, pk, m):
        """``S − C`` (the sphere centre relative to its contact, 9) at substep end ``m``:
        interpolated between the nodes' values (rigid in the pen frame, it rotates with the
        pen by at most a few mrad over an interval)."""
        d = self.d
        offs = [pk[NP0 + NPN * j + 27:NP0 + NPN * j + 36] - pk[NP0 + NPN * j:NP0 + NPN * j + 9] for j in range(d)]
        return _lagrange(self.sch, offs, float(m) / self.M)

    def terminal_fun(self):
        import casadi as ca

        x = ca.SX.sym("x", self.nx)
        nv = self.pb.f_null(x[:NQ])
        rows = ca.vertcat(*[ca.dot(nv[4 * i:4 * i + 4], x[NQ + 4 * i:NQ + 4 * i + 4]) for i in range(3)])
        return ca.Function("terminal", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [ca.SX(0, 1), rows, ca.SX(0)])

    def row_layout(self, first: bool, last: bool) -> list:
        pb, d, M = self.pb, self.d, self.M
        lay = []
        if first:
            lay += [("rest_q0", NQ, 0.0, 0.0), ("rest_dq0", NQ, 0.0, 0.0), ("rest_ddq0", 3, 0.0, 0.0)]
        nt = M + (1 if last else 0)
        lay += [("torque", NQ * nt, -pb.tau_max / TAU_SCALE, pb.tau_max / TAU_SCALE),
                ("c_r", 3 * d, pb.c_r_min, pb.c_max), ("cone", 3 * d * n_friction_rows(pb), 0.0, np.inf)]
        if last:
            lay.append(("rest_ddq_end", 3, 0.0, 0.0))
        return lay

    def _x_bounds(self):
        pb = self.pb
        return (np.concatenate([pb.q_lo, np.full(NQ, -np.inf)]), np.concatenate([pb.q_hi, np.full(NQ, np.inf)]))

    def _u_bounds(self, k: int):
        return np.full(3 * self.d, -np.inf), np.full(3 * self.d, np.inf)

    # ---- guess
    def guess(self, Zn: np.ndarray) -> Solution:
        """Knot states from the contact-tracking IK (velocities from its spline); the null
        forces ``u_n = nᵀ τ`` of the inverse dynamics along the spline with the forces of
        ``Zn``."""
        from scipy.interpolate import CubicSpline

        pb, N, d = self.pb, self.N, self.d
        sp = CubicSpline(self.t_track, self.Q_track, axis=0, bc_type="clamped")
        X = np.hstack([self.Q_knots, sp(self.t, 1)])
        X[0] = np.concatenate([pb.q_start, np.zeros(NQ)])
        tn = self.t_nodes.reshape(-1)
        q, dq, ddq = sp(tn), sp(tn, 1), sp(tn, 2)
        f = self.nodes.forces(np.asarray(Zn, float))
        tau = np.asarray(pb.f_id.map(len(tn))(q.T, dq.T, ddq.T, f.T)).T
        nv = np.asarray(pb.f_null.map(len(tn))(q.T)).T
        un = np.stack([np.sum(nv[:, 4 * i:4 * i + 4] * tau[:, 4 * i:4 * i + 4], axis=1) for i in range(3)], axis=1)
        return Solution(X, un.reshape(N, d, 3), np.asarray(Zn, float).reshape(N, d, NZ))

    # ---- dense trajectory: the transcription's own RK4 on its substep grid, cubic Hermite between
    def _substep_fun(self):
        import casadi as ca

        if self._rk_fun is not None:
            return self._rk_fun
        d, M = self.d, self.M
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu())
        prs = ca.SX.sym("prs", NPR * 3)
        s0 = ca.SX.sym("s0")
        hs = self.h / M
        Un = [TAU_SCALE * u[3 * m:3 * (m + 1)] for m in range(d)]
        Zs = [u[3 * d + NZ * m:3 * d + NZ * (m + 1)] for m in range(d)]

        def lag(vals, s):
            # Lagrange polynomial at a symbolic s
            out = 0
            for m in range(d):
                lm = 1
                for jj in range(d):
                    if jj != m:
                        lm = lm * (s - float(self.sch.tau[jj])) / float(self.sch.tau[m] - self.sch.tau[jj])
                out = out + lm * vals[m]
            return out

        def ode(xx, i, s):
            C, Cd, Cdd, f0, B = self._rk_unpack(ca, prs[NPR * i:NPR * (i + 1)])
            f = f0 + B @ lag(Zs, s)
            ddq, tau = self.accel(ca, xx[:NQ], xx[NQ:], lag(Un, s), f, C, Cd, Cdd)
            return ca.vertcat(xx[NQ:], ddq), tau, f

        k1, tau0, f0_ = ode(x, 0, s0)
        k2 = ode(x + hs / 2 * k1, 1, s0 + 0.5 / M)[0]
        k3 = ode(x + hs / 2 * k2, 1, s0 + 0.5 / M)[0]
        k4 = ode(x + hs * k3, 2, s0 + 1.0 / M)[0]
        xn = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step = ca.Function("rk_step", [x, u, prs, s0], [xn])
        # state derivative, torque and forces at a state and time (one RK4 time's pen data)
        pr1 = ca.SX.sym("pr", NPR)
        C, Cd, Cdd, f0, B = self._rk_unpack(ca, pr1)
        f = f0 + B @ lag(Zs, s0)
        ddq, tau = self.accel(ca, x[:NQ], x[NQ:], lag(Un, s0), f, C, Cd, Cdd)
        at = ca.Function("rk_at", [x, u, pr1, s0], [ddq, tau, f])
        self._rk_fun = (step, at)
        return self._rk_fun

    def dense(self, sol: Solution, t) -> Dense:
        pb, h, M, d = self.pb, self.h, self.M, self.d
        step, at = self._substep_fun()
        t = np.atleast_1d(np.asarray(t, float))
        n = len(t)
        k, s = self.path.interval(t)
        q = np.zeros((n, NQ))
        dq = np.zeros((n, NQ))
        st = pb.pen_states(t, self.path)
        nrk = 2 * M + 1
        grid = {}
        for kk in np.unique(k):
            u = self._pack_u(sol, kk)
            prs = self._extra_params(kk).reshape(nrk, NPR)
            xs = [sol.X[kk]]
            for m in range(M):
                xs.append(np.asarray(step(xs[-1], u, prs[2 * m:2 * m + 3].reshape(-1), m / M)).ravel())
            acc = [np.asarray(at(xs[m], u, prs[2 * m], m / M)[0]).ravel() for m in range(M + 1)]
            grid[kk] = (np.array(xs), np.array(acc), u)
        ddq = np.zeros((n, NQ))
        tau = np.zeros((n, NQ))
        f = np.zeros((n, 9))
        z = np.zeros((n, NZ))
        L = self.sch.basis(s)
        hs = h / M
        for i in range(n):
            xs, acc, u = grid[k[i]]
            m = min(int(s[i] * M), M - 1)
            r = s[i] * M - m
            x0, x1 = xs[m], xs[m + 1]
            # cubic Hermite of q with its velocities; of dq with its accelerations
            h00, h10, h01, h11 = 2 * r ** 3 - 3 * r ** 2 + 1, r ** 3 - 2 * r ** 2 + r, -2 * r ** 3 + 3 * r ** 2, r ** 3 - r ** 2
            q[i] = h00 * x0[:NQ] + h10 * hs * x0[NQ:] + h01 * x1[:NQ] + h11 * hs * x1[NQ:]
            dq[i] = h00 * x0[NQ:] + h10 * hs * acc[m] + h01 * x1[NQ:] + h11 * hs * acc[m + 1]
            pr = self._rk_params(st, slice(i, i + 1)).ravel()
            a_, tau_, f_ = at(np.concatenate([q[i], dq[i]]), u, pr, float(s[i]))
            ddq[i], tau[i], f[i] = np.asarray(a_).ravel(), np.asarray(tau_).ravel(), np.asarray(f_).ravel()
            z[i] = L[i] @ sol.Z[k[i]]
        return Dense(t, q, dq, ddq, tau, f, z, st)


def make_transcription(pb: Problem, N: int | None = None) -> Transcription:
    kind = pb.oc.transcription
    if kind == "collocation":
        return Collocation(pb, N)
    if kind == "multiple_shooting":
        if margin.active(pb):
            raise OCPError("ocp.min_friction_margin_N and ocp.min_normal_force_N need ocp.transcription: collocation "
                           "(multiple_shooting has no margin rows)")
        return Shooting(pb, N)
    raise OCPError(f"ocp.transcription: {kind!r} is not one of ['collocation', 'multiple_shooting']")
