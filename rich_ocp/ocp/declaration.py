"""The optimal control problem, declared once; the transcriptions read it from here.

What is declared (docs/design.md, "The OCP: one declaration, several transcriptions"):

States and controls
    The physical state is the fingers' ``(q, q̇)`` (12 + 12); the controls are the fingers'
    torques ``τ`` and the internal-force coordinates ``z = (λ_1..3, ξ, f_n)`` of
    :meth:`rich_ocp.ocp.problem.Problem.pen_states` (``f = f_0(t) + B(t) z``). A transcription
    chooses its coordinates of them: collocation the redundant joints and their accelerations
    (the torque follows by inverse dynamics), shooting ``(q, q̇)`` and the null-space force
    ``u_n`` (forward dynamics).
Dynamics and contact conditions
    :class:`rich_ocp.ocp.problem.Problem` (one recursive Newton–Euler for both directions:
    ``finger_node``, inverse dynamics with sticking at the position level; ``finger_fd``,
    forward dynamics with sticking at the acceleration level).
Cost integrand
    :data:`COST_TERMS`: ``Σ weight · ‖residual(v)‖²`` over the terms, ``v`` the quantities of
    :class:`Vars` at one time. ``on = "finger"`` terms are sums over the fingers of per-finger
    residuals, so a transcription may evaluate them one finger at a time (collocation's atoms)
    or for all fingers at once (shooting); ``on = "node"`` terms act on ``z`` at the
    collocation nodes. A new cost term is one entry here: both transcriptions and the receding
    horizon pick it up (tests/test_ocp_declaration.py adds one).
Path constraints
    :data:`PATH_ROWS`: per finger, an expression of :class:`Vars` and its bounds. ``on =
    "dynamics"`` rows need the torque (imposed where the transcription has it: collocation at
    the nodes, shooting at its RK4 substep starts), ``on = "force"`` rows only the forces
    (at the collocation nodes in both).
Boundary conditions
    :data:`BOUNDARY_ROWS`: the rows of the first and the last stage, by name, with what they
    fix; each transcription gives their expressions in its coordinates
    (``Transcription.boundary``).
Parameter layouts
    :class:`Layout`: named fields of the NLP parameter vector (:data:`HEAD`, :data:`NODE`,
    :data:`RK`, :data:`ATOM`, :func:`margin_point`); no transcription indexes a parameter
    vector by a number.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["Layout", "Field", "HEAD", "NODE", "RK", "ATOM", "margin_point", "Vars", "Term", "COST_TERMS",
           "contact_components", "cone_expr", "n_friction_rows",
           "Row", "PATH_ROWS", "Boundary", "BOUNDARY_ROWS", "boundary_rows", "integrand", "path_rows",
           "RowBlocks", "A_SCALE", "TAU_SCALE", "L_STICK", "W_FN_UP", "NZ"]

A_SCALE = 10.0        # rad/s^2: collocation's accelerations are optimised as A / A_SCALE
TAU_SCALE = 0.1       # N m: torque rows / shooting's null-space force controls as tau / TAU_SCALE
L_STICK = 0.01        # m: sticking rows in cm
NZ = 5                # internal-force coordinates per node: lambda (3), xi, fn
W_FN_UP = 1.0         # 1/N^2 s: regularisation of fn while the pen is up


# --------------------------------------------------------------------------------------
# Named parameter layouts
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Field:
    """A named field of a parameter vector: ``size`` numbers, read as a ``shape`` matrix
    (column-major, as CasADi's ``reshape``) when given."""

    name: str
    size: int
    shape: tuple | None = None


class Layout:
    """Named fields of a parameter vector in order: offsets, SX views, numpy packing."""

    def __init__(self, name: str, fields):
        self.name = name
        self.fields = tuple(f if isinstance(f, Field) else Field(*f) for f in fields)
        self.offset, off = {}, 0
        for f in self.fields:
            if f.name in self.offset:
                raise ValueError(f"layout {name}: field {f.name!r} twice")
            self.offset[f.name] = off
            off += int(f.size)
        self.size = off
        self._by_name = {f.name: f for f in self.fields}

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def names(self) -> list[str]:
        return [f.name for f in self.fields]

    def slice(self, name: str, base: int = 0) -> slice:
        a = base + self.offset[name]
        return slice(a, a + self._by_name[name].size)

    def index(self, name: str, base: int = 0) -> int:
        """The position of a one-number field."""
        if self._by_name[name].size != 1:
            raise ValueError(f"layout {self.name}: {name} has {self._by_name[name].size} numbers")
        return base + self.offset[name]

    def view(self, ca, vec, base: int = 0) -> dict:
        """``{name: SX}`` of the fields in ``vec[base:base + size]`` (matrices reshaped, one-number
        fields as scalars)."""
        out = {}
        for f in self.fields:
            a = base + self.offset[f.name]
            if f.size == 1:
                out[f.name] = vec[a]
            elif f.shape is not None:
                out[f.name] = ca.reshape(vec[a:a + f.size], *f.shape)
            else:
                out[f.name] = vec[a:a + f.size]
        return out

    def vertcat(self, ca, values: dict):
        """The SX vector of the fields from ``values`` (each of its field's size)."""
        return ca.vertcat(*[values[f.name] for f in self.fields])

    def pack(self, n: int, **arrays) -> np.ndarray:
        """(n, size) numpy rows from per-field arrays (n, ...) (matrices column-major)."""
        cols = []
        for f in self.fields:
            a = np.asarray(arrays[f.name], float)
            if f.shape is not None and a.ndim == 3:
                a = a.transpose(0, 2, 1)
            cols.append(a.reshape(n, f.size))
        return np.concatenate(cols, axis=1) if cols else np.zeros((n, 0))


HEAD = Layout("head", [("p_local", 9), ("cost_scale", 1)])
"""Every stage's first parameters: the weld points (unused by the SX, which holds them as
constants) and the objective's scale."""

NODE = Layout("node", [("C", 9), ("Cd", 9), ("Cdd", 9), ("S", 9), ("f0", 9), Field("B", 45, (9, 5)),
                       ("ER", 9), ("ETH", 9), ("EZ", 9), ("up", 1), ("qref", 12)])
"""Per collocation node: the contacts (pen material points) with their velocities and
accelerations, the sphere centres, the pen's Newton–Euler solution ``f = f0 + B z``, the
contact frames, the pen-up flag and the posture reference."""

RK = Layout("rk", [("C", 9), ("Cd", 9), ("Cdd", 9), ("f0", 9), Field("B", 45, (9, 5))])
"""Shooting: the pen at one RK4 time."""

ATOM = Layout("atom", [("C", 3), ("Cd", 3), ("Cdd", 3), ("S", 3), ("ER", 3), ("ETH", 3), ("EZ", 3),
                       ("qref", 4)])
"""Collocation: one finger at one node (the per-finger part of :data:`NODE`)."""


def margin_point(d: int) -> Layout:
    """The margin rows' parameters at one point (:mod:`rich_ocp.ocp.margin`): the pen's
    Newton–Euler solution and contact frames there, the weights of the ``d`` node values, the
    on/off flag and the margin."""
    return Layout("margin_point", [("f0", 9), Field("B", 45, (9, 5)), ("ER", 9), ("ETH", 9), ("EZ", 9),
                                   ("w", d), ("flag", 1), ("margin", 1)])


# --------------------------------------------------------------------------------------
# The cost integrand and the path rows
# --------------------------------------------------------------------------------------
@dataclass
class Vars:
    """The quantities at one time, of one finger or of all three (stacked): joints, their
    velocities and accelerations, torques, fingertip forces, the posture reference, the
    fingertip-sphere centre and its pen-fixed place, the contact frames; at a node also
    ``z`` and the pen-up flag."""

    q: object = None
    dq: object = None
    ddq: object = None
    tau: object = None
    f: object = None
    qref: object = None
    tip: object = None
    S: object = None
    ER: object = None
    ETH: object = None
    EZ: object = None
    z: object = None
    up: object = None


@dataclass(frozen=True)
class Term:
    """``weight · ‖residual(ca, v)‖²`` in the cost integrand; ``weight`` a key of the config's
    ``ocp`` block or a number [its unit makes the term's unit J/s-like: see docs/conventions.md]."""

    name: str
    weight: str | float
    residual: Callable
    on: str = "finger"

    def w(self, oc) -> float:
        return float(getattr(oc, self.weight)) if isinstance(self.weight, str) else float(self.weight)


COST_TERMS = (
    Term("torque", "w_tau", lambda ca, v: v.tau),
    Term("force", "w_force", lambda ca, v: v.f),
    Term("velocity", "w_dq", lambda ca, v: v.dq),
    Term("acceleration", "w_ddq", lambda ca, v: v.ddq),
    Term("centre", "w_centre", lambda ca, v: v.tip - v.S),
    Term("posture", "w_posture", lambda ca, v: v.q - v.qref),
    Term("fn_pen_up", W_FN_UP, lambda ca, v: v.up * v.z[4], on="node"),
)
"""The cost integrand (transcription.py's module docstring). ``fn_pen_up`` regularises the
paper force while the pen is up, where it does not act (``up`` is 0 or 1)."""


def integrand(ca, oc, v: Vars, terms, on: str = "finger"):
    """``Σ w ‖r(v)‖²`` over the ``terms`` acting ``on`` fingers or nodes (zero weights left out)."""
    out = 0
    for t in terms:
        if t.on == on and t.w(oc) != 0:
            out = out + t.w(oc) * ca.sumsqr(t.residual(ca, v))
    return out


def contact_components(ca, v: Vars):
    """``(c_r, c_θ, c_z)`` of one contact's force in its cylindrical frame."""
    return -ca.dot(v.ER, v.f), ca.dot(v.ETH, v.f), ca.dot(v.EZ, v.f)


def cone_expr(ca, pb, c_r, c_t, c_z):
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


def n_friction_rows(pb) -> int:
    return 4 if pb.friction_model == "pyramid" else 1


@dataclass(frozen=True)
class Row:
    """A path row per finger: ``size(pb)`` rows ``expr(ca, pb, v)`` with bounds ``bounds(pb)``."""

    name: str
    on: str                     # "dynamics" (needs τ) | "force" (needs f only)
    size: Callable
    expr: Callable
    bounds: Callable


PATH_ROWS = (
    Row("torque", "dynamics", lambda pb: 4, lambda ca, pb, v: v.tau / TAU_SCALE,
        lambda pb: (-pb.tau_max / TAU_SCALE, pb.tau_max / TAU_SCALE)),
    Row("c_r", "force", lambda pb: 1, lambda ca, pb, v: contact_components(ca, v)[0], lambda pb: (pb.c_r_min, pb.c_max)),
    Row("cone", "force", n_friction_rows, lambda ca, pb, v: cone_expr(ca, pb, *contact_components(ca, v)),
        lambda pb: (0.0, np.inf)),
)
"""The path rows: the torque limits (scaled by :data:`TAU_SCALE`), the normal force between
``ocp.c_r_min`` and ``friction.c_max``, the friction rows (:func:`cone_expr`)."""


def path_rows(on: str | None = None) -> tuple:
    return tuple(r for r in PATH_ROWS if on is None or r.on == on)


@dataclass(frozen=True)
class Boundary:
    """A boundary row group: ``where`` ``start`` (the first stage) or ``end`` (the last stage or
    the terminal one), for the start condition ``when`` (``rest`` | ``state``) or the end
    condition ``rest``; what it fixes, to zero, in the transcription's coordinates."""

    name: str
    where: str
    when: str
    fixes: str


BOUNDARY_ROWS = (
    Boundary("rest_q0", "start", "rest", "the joints (collocation: the free coordinates) at the start posture"),
    Boundary("rest_dq0", "start", "rest", "their velocities zero"),
    Boundary("rest_ddq0", "start", "rest", "the free coordinates' accelerations zero"),
    Boundary("start_x", "start", "state", "the state at the given (measured) state"),
    Boundary("rest_ddq_end", "end", "rest", "the free coordinates' accelerations zero at the end"),
    Boundary("rest_dq_end", "terminal", "rest", "the free coordinates' velocities zero at the end"),
)


def boundary_rows(where: str, when: str) -> tuple:
    return tuple(b for b in BOUNDARY_ROWS if b.where == where and b.when == when)


@dataclass
class RowBlocks:
    """A stage's rows made of blocks, each ``count`` items of ``size`` rows, in order: the
    offsets of item ``k`` of block ``name`` (for the multipliers of per-item rows)."""

    blocks: list = field(default_factory=list)      # (name, size, count)

    def add(self, name: str, size: int, count: int = 1) -> None:
        self.blocks.append((name, int(size), int(count)))

    def start(self, name: str) -> int:
        off = 0
        for b, s, c in self.blocks:
            if b == name:
                return off
            off += s * c
        raise KeyError(name)

    def rows(self, name: str, k: int) -> list[int]:
        """The row indices of item ``k`` of block ``name``."""
        size = next(s for b, s, _ in self.blocks if b == name)
        a = self.start(name) + size * k
        return list(range(a, a + size))

    @property
    def size(self) -> int:
        return sum(s * c for _, s, c in self.blocks)
