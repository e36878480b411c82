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
from rich_ocp.ocp import declaration as D
from rich_ocp.ocp import margin
from rich_ocp.ocp.declaration import A_SCALE, L_STICK, NZ, TAU_SCALE
from rich_ocp.ocp.nlp import OCP_CFLAGS, StageGroup, StagedNLP
from rich_ocp.ocp.problem import NQ, OCPError, PenPath, PenStates, Problem, redundant_joints

log = logging.getLogger(__name__)

NODE_TIE_BAND_S = 1e-9
"""Two collocation nodes whose distances to a sample time differ by less than this [s] are
equally near (rounding of the node times is ~1e-15 s, node spacing > 1e-3 s)."""

__all__ = ["Scheme", "Transcription", "Collocation", "Shooting", "make_transcription", "Solution", "Dense",
           "A_SCALE", "TAU_SCALE", "L_STICK"]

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
    start = "rest"       # first stage: "rest" (the declared rest rows) | "state" (x_0 given, :mod:`.mpc`)
    end_rest = True      # last stage and terminal: the declared end rest rows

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
    @property
    def terms(self) -> tuple:
        """The cost terms (:data:`rich_ocp.ocp.declaration.COST_TERMS`, the problem's)."""
        return self.pb.cost_terms

    def stage_layout(self, first: bool) -> D.Layout:
        """The parameters of one stage by name: ``head`` (:data:`~rich_ocp.ocp.declaration.HEAD`),
        ``node0..`` (:data:`~rich_ocp.ocp.declaration.NODE`), the transcription's own fields and,
        in the first stage, ``start`` (the start posture or state)."""
        f = [D.Field("head", D.HEAD.size)] + [D.Field(f"node{j}", D.NODE.size) for j in range(self.d)]
        f += [x for x in self._extra_fields() if x.size]
        if first:
            f.append(D.Field("start", len(self._first_params())))
        return D.Layout(f"stage_{self.kind}", f)

    def _extra_fields(self) -> list:
        return []

    @staticmethod
    def _cost_scale(pk, lay: D.Layout):
        """The objective's scale among a stage's parameters ``pk`` (layout ``lay``)."""
        return pk[D.HEAD.index("cost_scale", lay.offset["head"])]

    def _node(self, ca, pk, lay: D.Layout, j: int) -> dict:
        """Node ``j``'s parameters of a stage (SX views by name)."""
        return D.NODE.view(ca, pk, base=lay.offset[f"node{j}"])

    def _boundary(self, ca, bexpr: dict, where: str):
        """The declared boundary rows of ``where`` (:meth:`boundary_layout`), in order, from their
        expressions ``bexpr`` (name -> thunk); None if there are none."""
        names = [b[0] for b in self.boundary_layout(where)]
        return ca.vertcat(*[bexpr[n]() for n in names]) if names else None

    def _node_params(self, st: PenStates, sl=slice(None), qref=None) -> np.ndarray:
        """(n, NODE.size): the nodes' parameters (:data:`~rich_ocp.ocp.declaration.NODE`)."""
        n = len(st.t[sl])
        qref = np.zeros((n, NQ)) if qref is None else qref
        return D.NODE.pack(n, C=st.C[sl], Cd=st.Cd[sl], Cdd=st.Cdd[sl], S=st.S[sl], f0=st.f0[sl], B=st.B[sl],
                           ER=st.ER[sl], ETH=st.ETH[sl], EZ=st.EZ[sl], up=(~st.down[sl]).astype(float), qref=qref)

    def _head(self) -> np.ndarray:
        return D.HEAD.pack(1, p_local=self.pb.p_local.reshape(1, -1), cost_scale=[self.cost_scale])[0]

    def boundary_layout(self, where: str) -> list:
        """The declared boundary rows (:data:`~rich_ocp.ocp.declaration.BOUNDARY_ROWS`) of the
        first stage (``start``), the last (``end``) or the terminal stage, as row layout."""
        when = self.start if where == "start" else ("rest" if self.end_rest else None)
        return [(b.name, self.boundary_size(b.name), 0.0, 0.0) for b in D.boundary_rows(where, when)]

    def boundary_size(self, name: str) -> int:
        raise NotImplementedError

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
        """The terminal stage's rows: the free coordinates' velocities at rest (if ``end_rest``)."""
        return self.boundary_layout("terminal")

    def stage_group(self, name: str, first: bool, last: bool, count: int) -> StageGroup:
        return StageGroup(name, self.stage_fun(first=first, last=last), count)

    def build(self, compile: bool = True, optimize: str = "O0") -> StagedNLP:
        """The stage-structured NLP, compiled at the C optimisation level ``optimize``."""
        name = f"ocp_{self.kind}_{self.sch.kind}{self.d}_N{self.N}" + self._name_suffix()
        self.nlp = StagedNLP.build(self.groups(), name, compile=compile, cflags=(f"-{optimize}",) + OCP_CFLAGS[1:])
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

    def path_layout(self, counts: dict) -> list:
        """The declared path rows (:data:`~rich_ocp.ocp.declaration.PATH_ROWS`) of a stage:
        ``counts[on]`` points per finger of the rows acting ``on`` dynamics or forces."""
        lay = []
        for r in D.PATH_ROWS:
            lo, hi = r.bounds(self.pb)
            lay.append((r.name, 3 * counts[r.on] * r.size(self.pb), lo, hi))
        return lay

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

    def _extra_fields(self) -> list:
        return [D.Field("margin", margin.n_params(self))]

    def boundary_size(self, name: str) -> int:
        return {"rest_q0": 3, "rest_dq0": 3, "rest_ddq0": 3, "start_x": 6, "rest_ddq_end": 3, "rest_dq_end": 3}[name]

    def atom_rows(self) -> list:
        """One atom's row blocks ``(name, rows)``: sticking, then the declared path rows."""
        return [("sticking", 3)] + [(r.name, r.size(self.pb)) for r in D.PATH_ROWS]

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
            par = ca.SX.sym("pi", D.ATOM.size)
            qi, dqr, ddqr, fi = y[0:4], y[4], y[5], y[6:9]
            P = D.ATOM.view(ca, par)
            nd = pb.finger_node(ca, i, r, qi, dqr, ddqr, fi, P["Cd"], P["Cdd"])
            v = D.Vars(q=qi, dq=nd["dq"], ddq=nd["ddq"], tau=nd["tau"], f=fi, qref=P["qref"], tip=nd["tip"],
                       S=P["S"], ER=P["ER"], ETH=P["ETH"], EZ=P["EZ"])
            l = D.integrand(ca, oc, v, self.terms)
            rows = ca.vertcat((nd["c"] - P["C"]) / L_STICK, *[row.expr(ca, pb, v) for row in D.PATH_ROWS])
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

    def _maps(self, ca, z, pk, first: bool, lay: D.Layout):
        """SX: the atom inputs of a stage, ``Y_i`` (9 x d) and ``Π_i`` (ATOM x d) per finger,
        as functions of ``z = (x, u)`` and the stage parameters (layout ``lay``); and the
        stage's linear parts (next state ``F z``, the declared first and last boundary rows, the
        node terms of the cost)."""
        d, h, sch = self.d, self.h, self.sch
        nz = z.shape[0]
        iA = lambda m, i: 6 + 3 * m + i                      # noqa: E731  (scaled q̈_r of node m, finger i)
        iQa = lambda j, m: 6 + 3 * d + 9 * j + m             # noqa: E731
        iZ = lambda j, m: 6 + 12 * d + NZ * j + m            # noqa: E731
        a_int = sch.basis_int(sch.tau)
        a_int2 = sch.basis_int2(sch.tau)
        Y = [[None] * d for _ in range(3)]
        PI = [[None] * d for _ in range(3)]
        node_cost = 0
        for j in range(d):
            P = self._node(ca, pk, lay, j)
            zj = z[iZ(j, 0):iZ(j, 0) + NZ]
            node_cost = node_cost + float(h * sch.b[j]) * D.integrand(ca, self.pb.oc, D.Vars(z=zj, up=P["up"]),
                                                                     self.terms, on="node")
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
                PI[i][j] = D.ATOM.vertcat(ca, {f.name: P[f.name][f.size * i:f.size * (i + 1)] for f in D.ATOM.fields})
        b1 = sch.basis_int(1.0)[0]
        b2 = sch.basis_int2(1.0)[0]
        F = ca.vertcat(*[z[i] + h * z[3 + i] + sum(h * h * b2[m] * A_SCALE * z[iA(m, i)] for m in range(d))
                         for i in range(3)],
                       *[z[3 + i] + sum(h * b1[m] * A_SCALE * z[iA(m, i)] for m in range(d)) for i in range(3)])
        l0, l1 = sch.basis(0.0)[0], sch.basis(1.0)[0]
        bexpr = {"rest_ddq_end": lambda: ca.vertcat(*[sum(l1[m] * z[iA(m, i)] for m in range(d)) for i in range(3)])}
        if first:
            x0 = pk[lay.slice("start")]
            bexpr.update({"start_x": lambda: z[0:6] - x0, "rest_q0": lambda: z[0:3] - x0, "rest_dq0": lambda: z[3:6],
                          "rest_ddq0": lambda: ca.vertcat(*[sum(l0[m] * z[iA(m, i)] for m in range(d))
                                                            for i in range(3)])})
        rows_first = self._boundary(ca, bexpr, "start") if first else None
        rows_last = self._boundary(ca, bexpr, "end")
        return Y, PI, F, rows_first, rows_last, node_cost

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
        lay = self.stage_layout(first)
        npk = lay.size
        zs, ps = ca.SX.sym("z", nz), ca.SX.sym("p", npk)
        Y, PI, F, rf, rl, node_cost = self._maps(ca, zs, ps, first, lay)
        if not last:
            rl = None
        mrows = None
        if "margin" in lay:
            # the margin rows on the dense grid (rich_ocp.ocp.margin), linear (pyramid) in z
            Zn = [zs[6 + 12 * d + NZ * j:6 + 12 * d + NZ * (j + 1)] for j in range(d)]
            mrows = margin.stage_rows(ca, self, Zn, ps[lay.slice("margin")])
        cs = self._cost_scale(ps, lay)
        wts = [cs * h_b for h_b in (self.h * sch.b)]
        Ymat = [ca.horzcat(*Y[i]) for i in range(3)]
        Pmat = [ca.horzcat(*PI[i]) for i in range(3)]
        gather = ca.Function(f"gather_{name}", [zs, ps], Ymat + Pmat)
        T = [[ca.jacobian(Y[i][j], zs) for j in range(d)] for i in range(3)]       # ∂y/∂z (SX, p-dependent)
        # atom outputs as SX symbols, for the assembler
        ablocks = self.atom_rows()                               # (name, rows) per atom
        aoff = np.concatenate([[0], np.cumsum([n for _, n in ablocks])]).astype(int)
        nra = int(aoff[-1])                                      # rows per atom
        R_ = [ca.SX.sym(f"R{i}", nra, d) for i in range(3)]
        L_ = [ca.SX.sym(f"L{i}", 1, d) for i in range(3)]
        Ja = [[ca.SX.sym(f"J{i}_{j}", atoms[i]["jac"].sparsity_out(0)) for j in range(d)] for i in range(3)]
        Ga = [ca.SX.sym(f"G{i}", 9, d) for i in range(3)]
        Ha = [[ca.SX.sym(f"H{i}_{j}", atoms[i]["hess"].sparsity_out(0)) for j in range(d)] for i in range(3)]

        def by_block(part):
            """Stage rows from per-atom parts (``part(i, j, a, b)``: atom (finger i, node j)'s
            rows a:b): block by block of :meth:`atom_rows`, each node by node, finger by finger."""
            return [ca.vertcat(*[part(i, j, aoff[q], aoff[q + 1]) for j in range(d) for i in range(3)])
                    for q in range(len(ablocks))]

        def rows_of(Rm):
            c = [] if rf is None else [rf]
            c += by_block(lambda i, j, a, b: Rm[i][a:b, j])
            if mrows is not None:
                c.append(mrows)
            if rl is not None:
                c.append(rl)
            return ca.vertcat(*c)

        c_expr = rows_of(R_)
        l_expr = sum(ca.dot(ca.horzcat(*[wts[j] for j in range(d)]), L_[i]) for i in range(3)) + cs * node_cost
        nc = c_expr.shape[0]
        lin = [zs, ps]
        asm_eval = ca.Function(f"asm_eval_{name}", lin + R_ + L_, [l_expr, F, c_expr])
        # Jacobian rows: atom rows J_a T_a, linear rows exact
        JT = [[ca.mtimes(Ja[i][j], T[i][j]) for j in range(d)] for i in range(3)]
        Jc = [] if rf is None else [ca.jacobian(rf, zs)]
        Jc += by_block(lambda i, j, a, b: JT[i][j][a:b, :])
        if mrows is not None:
            Jc.append(ca.jacobian(mrows, zs))
        if rl is not None:
            Jc.append(ca.jacobian(rl, zs))
        Jc = ca.vertcat(*Jc)
        JF = ca.jacobian(F, zs)
        grad_l = sum(wts[j] * ca.mtimes(T[i][j].T, Ga[i][:, j]) for i in range(3) for j in range(d))
        grad_l = grad_l + ca.gradient(cs * node_cost, zs)
        sig = ca.SX.sym("sigma")
        lF = ca.SX.sym("lam_F", F.shape[0])
        lc = ca.SX.sym("lam_c", nc)
        Hs = sum(ca.mtimes(T[i][j].T, ca.mtimes(Ha[i][j], T[i][j])) for i in range(3) for j in range(d))
        Hs = Hs + ca.hessian(sig * cs * node_cost, zs)[0]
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
        # multipliers of each atom's rows from the stage's row multipliers (the row blocks of
        # rows_of), and the Hessian weights
        blk = D.RowBlocks()
        blk.add("boundary", int(rf.shape[0]) if rf is not None else 0)
        for name, n in ablocks:
            blk.add(name, n, 3 * d)
        lam_idx = [np.array([sum((blk.rows(name, 3 * j + i) for name, _ in ablocks), []) for j in range(d)]).T
                   for i in range(3)]                   # (nra, d) per finger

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
            return self._cost_scale(pk, lay) * float(self.h * sch.b[j])

        xs, us = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
        pm = ca.MX.sym("p", npk)
        fx = derivs(False, f"coll_{name}_f")["eval"]
        l_, F_, c_ = fx(ca.vertcat(xs, us), pm)
        fun_xu = ca.Function(f"coll_{name}", [xs, us, pm], [F_, c_, l_])
        return StageGroup(name, fun_xu, count, derivs)

    def terminal_fun(self):
        import casadi as ca

        x = ca.SX.sym("x", self.nx)
        rows = self._boundary(ca, {"rest_dq_end": lambda: x[3:]}, "terminal")
        rows = ca.SX(0, 1) if rows is None else rows
        return ca.Function("terminal", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [ca.SX(0, 1), rows, ca.SX(0)])

    def row_layout(self, first: bool, last: bool) -> list:
        lay = self.boundary_layout("start") if first else []
        lay += [("sticking", 9 * self.d, 0.0, 0.0)] + self.path_layout({"dynamics": self.d, "force": self.d})
        lay += margin.layout(self)
        if last:
            lay += self.boundary_layout("end")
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

    def boundary_size(self, name: str) -> int:
        return {"rest_q0": NQ, "rest_dq0": NQ, "rest_ddq0": 3, "start_x": self.nx, "rest_ddq_end": 3,
                "rest_dq_end": 3}[name]

    def _extra_fields(self) -> list:
        return [D.Field(f"rk{i}", D.RK.size) for i in range(2 * self.M + 1)]

    def _rk_params(self, st: PenStates, sl) -> np.ndarray:
        n = len(st.t[sl])
        return D.RK.pack(n, C=st.C[sl], Cd=st.Cd[sl], Cdd=st.Cdd[sl], f0=st.f0[sl], B=st.B[sl])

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

    def stage_fun(self, first: bool, last: bool):
        """The stage ``(x, u, p) -> (x_next, rows, l)``: RK4 on the substep grid; the declared
        cost integrand (finger terms by the trapezoid rule on the substep grid, node terms at
        the nodes), the declared path rows (dynamics rows at the substep starts and, in the
        last stage, the end; force rows at the nodes) and the declared boundary rows."""
        import casadi as ca

        pb, oc, d, h, sch, M = self.pb, self.pb.oc, self.d, self.h, self.sch, self.M
        lay = self.stage_layout(first)
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu())
        pk = ca.SX.sym("p", lay.size)
        q, dq = x[:NQ], x[NQ:]
        Un = [TAU_SCALE * u[3 * m:3 * (m + 1)] for m in range(d)]
        Zs = [u[3 * d + NZ * m:3 * d + NZ * (m + 1)] for m in range(d)]
        rk = [D.RK.view(ca, pk, base=lay.offset[f"rk{i}"]) for i in range(2 * M + 1)]
        nodes = [self._node(ca, pk, lay, j) for j in range(d)]

        def ode(xx, i_rk):
            P = rk[i_rk]
            f = P["f0"] + P["B"] @ _lagrange(sch, Zs, float(self.s_rk[i_rk]))
            ddq, tau = self.accel(ca, xx[:NQ], xx[NQ:], _lagrange(sch, Un, float(self.s_rk[i_rk])), f,
                                  P["C"], P["Cd"], P["Cdd"])
            return ca.vertcat(xx[NQ:], ddq), tau, f, ddq

        hs = h / M
        xs = x
        samples = []
        for m in range(M):
            i0 = 2 * m
            k1, tau, f, ddq = ode(xs, i0)
            samples.append((xs, tau, f, ddq))
            k2 = ode(xs + hs / 2 * k1, i0 + 1)[0]
            k3 = ode(xs + hs / 2 * k2, i0 + 1)[0]
            k4 = ode(xs + hs * k3, i0 + 2)[0]
            xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _, tau1, f1, ddq1 = ode(xs, 2 * M)
        samples.append((xs, tau1, f1, ddq1))
        # the cost integrand on the substep grid (trapezoid rule); posture reference and the
        # sphere centres' pen-fixed places (S − C rigid in the pen frame, interpolated between
        # the nodes: it rotates with the pen by at most a few mrad over an interval)
        qrefs = [P["qref"] for P in nodes]
        offs = [P["S"] - P["C"] for P in nodes]
        cost = 0
        vs = []
        for m, (xx, tau, f, ddq) in enumerate(samples):
            s_m = float(m) / M
            v = D.Vars(q=xx[:NQ], dq=xx[NQ:], ddq=ddq, tau=tau, f=f, qref=_lagrange(sch, qrefs, s_m),
                       tip=_tips(ca, pb, xx[:NQ]), S=rk[2 * m]["C"] + _lagrange(sch, offs, s_m))
            vs.append(v)
            cost = cost + hs * (0.5 if m in (0, M) else 1.0) * D.integrand(ca, oc, v, self.terms)
        for j, P in enumerate(nodes):
            cost = cost + h * float(sch.b[j]) * D.integrand(ca, oc, D.Vars(z=Zs[j], up=P["up"]), self.terms,
                                                            on="node")
        # rows: boundary (start), path rows, boundary (end)
        rows = []
        if first:
            x0 = pk[lay.slice("start")]
            nv0 = lambda: pb.f_null(q)                                                    # noqa: E731
            rows.append(self._boundary(ca, {
                "rest_q0": lambda: q - x0, "rest_dq0": lambda: dq, "start_x": lambda: x - x0,
                "rest_ddq0": lambda: ca.vertcat(*[ca.dot(nv0()[4 * i:4 * i + 4], samples[0][3][4 * i:4 * i + 4])
                                                  for i in range(3)])}, "start"))
        grid = vs[:M] + (vs[M:] if last else [])
        for r in D.PATH_ROWS:
            if r.on == "dynamics":
                rows.append(ca.vertcat(*[r.expr(ca, pb, v) for v in grid]))
            else:
                fv = []
                for j, P in enumerate(nodes):
                    fj = P["f0"] + P["B"] @ Zs[j]
                    for i in range(3):
                        s3 = slice(3 * i, 3 * i + 3)
                        fv.append(r.expr(ca, pb, D.Vars(f=fj[s3], ER=P["ER"][s3], ETH=P["ETH"][s3], EZ=P["EZ"][s3])))
                rows.append(ca.vertcat(*fv))
        if last:
            nv1 = lambda: pb.f_null(xs[:NQ])                                              # noqa: E731
            end = self._boundary(ca, {"rest_ddq_end": lambda: ca.vertcat(
                *[ca.dot(nv1()[4 * i:4 * i + 4], ddq1[4 * i:4 * i + 4]) for i in range(3)])}, "end")
            if end is not None:
                rows.append(end)
        name = "shoot_" + ("first" if first else "last" if last else "mid")
        return ca.Function(name, [x, u, pk], [xs, ca.vertcat(*rows), self._cost_scale(pk, lay) * cost])

    def terminal_fun(self):
        import casadi as ca

        x = ca.SX.sym("x", self.nx)
        nv = lambda: self.pb.f_null(x[:NQ])                                               # noqa: E731
        rows = self._boundary(ca, {"rest_dq_end": lambda: ca.vertcat(
            *[ca.dot(nv()[4 * i:4 * i + 4], x[NQ + 4 * i:NQ + 4 * i + 4]) for i in range(3)])}, "terminal")
        rows = ca.SX(0, 1) if rows is None else rows
        return ca.Function("terminal", [x, ca.SX.sym("u", 0), ca.SX.sym("p", 0)], [ca.SX(0, 1), rows, ca.SX(0)])

    def row_layout(self, first: bool, last: bool) -> list:
        lay = self.boundary_layout("start") if first else []
        lay += self.path_layout({"dynamics": self.M + (1 if last else 0), "force": self.d})
        if last:
            lay += self.boundary_layout("end")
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
        prs = ca.SX.sym("prs", D.RK.size * 3)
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
            P = D.RK.view(ca, prs, base=D.RK.size * i)
            C, Cd, Cdd, f0, B = (P[k] for k in ("C", "Cd", "Cdd", "f0", "B"))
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
        pr1 = ca.SX.sym("pr", D.RK.size)
        P = D.RK.view(ca, pr1)
        C, Cd, Cdd, f0, B = (P[k] for k in ("C", "Cd", "Cdd", "f0", "B"))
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
            prs = self._extra_params(kk).reshape(nrk, D.RK.size)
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


def check_transcription(pb: Problem) -> str:
    """``ocp.transcription``, checked against the rest of the ``ocp`` block (full horizon and window)."""
    kind = pb.oc.transcription
    if kind not in ("collocation", "multiple_shooting"):
        raise OCPError(f"ocp.transcription: {kind!r} is not one of ['collocation', 'multiple_shooting']")
    if kind == "multiple_shooting" and margin.active(pb):
        raise OCPError("ocp.min_friction_margin_N and ocp.min_normal_force_N need ocp.transcription: collocation "
                       "(multiple_shooting has no margin rows)")
    return kind


def make_transcription(pb: Problem, N: int | None = None) -> Transcription:
    return (Shooting if check_transcription(pb) == "multiple_shooting" else Collocation)(pb, N)
