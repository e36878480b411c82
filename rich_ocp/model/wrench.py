"""Pen kinematics from the pose map and the desired wrench (eqs. 2, 15–17); no I/O.

Conventions follow ``docs/conventions.md`` ("Desired wrench (eqs. 2, 15–17)"): world frame
= palm frame, every force is the force applied **to the pen**, wrenches are
``[force; moment about the pen's centre of mass p_o]``.

Pose map
--------
The pen (a rigid cylinder, COM on its axis at ``l_c`` from the tip ``p_e`` towards the back)
pivots about the fixed palm contact and slides along its axis through it. Its pose is a
function of the tip position ``p_e`` only:

* **pivot** ``point`` (default; ``docs/conventions.md``, "Pen registration"): the axis
  passes through the fixed point ``a = axis_point_r = p_r + r n_r``, so
  ``z(p_e) = (a − p_e)/‖a − p_e‖``.
* **pivot** ``sphere``: the axis is tangent to a sphere of radius ``ρ`` about ``c`` (the
  internal-link sphere grown by the pen radius, ``ρ = R_link + r``), i.e. the pen surface
  touches the internal-link geom exactly as the MuJoCo contact does. With
  ``u = (c − p_e)/D``, ``D = ‖c − p_e‖``, ``sin β = ρ/D`` and ``w`` the unit component of
  the registered ``n_r`` orthogonal to ``u``: ``z = cos β u + sin β w`` (the tangent line
  on the ``n_r`` side; ``ρ = 0`` gives the point pivot).

Orientation: ``R(p_e) = R_min(z_0 → z(p_e)) R_0`` where ``R_0`` is the registered pen
orientation (its third column ``z_0``) and ``R_min(z_0 → z) = I + [k]× + [k]×²/(1 + z_0·z)``,
``k = z_0 × z``, the minimal rotation (about ``z_0 × z``) taking ``z_0`` to ``z``: no spin
about the axis relative to the registered grasp. COM ``p_o = p_e + l_c z``.

Velocities and accelerations are exact derivatives of this map (CasADi AD, chain rule in
``(p_e, ṗ_e, p̈_e)``): ``ṗ_o``, ``p̈_o = a_obj``, ``[ω]× = Ṙ Rᵀ``,
``[α]× = R̈ Rᵀ + Ṙ Ṙᵀ``. ``model='paper15'`` replaces ``a_obj`` by eq. (15),
``a_obj ≈ ‖p_o − a‖/‖p_e − a‖ · p̈_e`` (small-angle lever), with ``ω``, ``α`` still from the
map (the paper: "ω obtained from kinematic constraints"); ``a`` = the pivot point.

Desired wrench
--------------
``w_obj = [M (a_obj − g); I α + ω × I ω]`` with the world inertia ``I = R I_body Rᵀ``
(gravity optional, on by default). Paper friction on the pen (eq. 17, regularised), only
while the pen is down: ``f_e = f_en n − (c_0 / sqrt(‖v‖² + ε²) + c_v) v``. ``w_d = w_obj −
G_e f_e`` (eq. 2), ``G_e = [I3; [p_e − p_o]×]``.

Object-level feedback (:class:`DesiredWrench`)
-----------------------------------------------
A computed-torque law on the free pen. From the desired tip state the pose map gives the
desired pose and motion; from the actual pose ``(p_o, R, v_o, ω)``:
``Δä = K_p e_p + D_p ė_p`` (tip), ``Δα = K_r e_R + D_r e_ω`` with
``e_R = vee(½(R* Rᵀ − R Rᵀ*))`` (≈ rotation vector for small errors) and
``e_ω = ω* − ω``; the commanded COM and angular accelerations are the feedforward of the
desired motion plus the feedback, ``a_c = a_obj* + Δä + Δα × (p_o − p_e)``,
``α_c = α* + Δα`` (the rigid-body relation for the correction). Gains are natural frequencies and
damping ratios (``K = ω_n²``, ``D = 2 ζ ω_n``), so the stiffness the pen feels is
``M ω_n²`` [N/m] (and ``I ω_n²``): scaled to the pen's mass. The feedback therefore enters as
an extra desired wrench ``w_fb = [M (a_c − a*); I (α_c − α*)]`` on top of the feedforward.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich_ocp.model.registration import Registration

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "WRENCH_MODELS",
    "PIVOTS",
    "PenModel",
    "Pivot",
    "PenMotion",
    "PoseMap",
    "minimal_rotation",
    "paper_friction",
    "object_wrench",
    "desired_wrench",
    "FeedbackGains",
    "DesiredWrench",
    "build_desired_wrench",
    "WrenchOut",
    "cross3",
]

WRENCH_MODELS = ("exact", "paper15")
PIVOTS = ("point", "sphere")


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (cheaper than ``np.cross`` for single vectors)."""
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def minimal_rotation(z0, z) -> np.ndarray:
    """``R_min(z0 → z) = I + [k]× + [k]×²/(1 + z0·z)``, ``k = z0 × z`` (unit z0, z)."""
    z0 = np.asarray(z0, float)
    z = np.asarray(z, float)
    k = np.cross(z0, z)
    c = float(z0 @ z)
    if c <= -1.0 + 1e-12:
        raise ValueError("minimal_rotation: z is opposite to z0 (rotation not unique)")
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


@dataclass(frozen=True)
class PenModel:
    """Rigid pen: ``mass`` [kg], principal inertia ``inertia`` (3,) about the COM in the pen
    body frame [kg m²] (body z = axis, tip -> back), ``l_c`` [m] distance tip -> COM along the
    axis, ``radius`` [m], registered orientation ``R0`` (3, 3) (third column = axis z_0)."""

    mass: float
    inertia: tuple
    l_c: float
    radius: float
    R0: np.ndarray

    @classmethod
    def from_registration(cls, reg: Registration, inertia=None) -> PenModel:
        """From ``registration.json``; inertia of a uniform cylinder unless given; ``R0`` as in
        ``hand.build_spec`` (``rotation_from_z(z_o)``)."""
        from rich_ocp.model.hand import cylinder_inertia, rotation_from_z

        m, r, L = float(reg.pen_mass), float(reg.pen_radius), float(reg.pen_length)
        I = cylinder_inertia(m, r, L) if inertia is None else inertia
        return cls(m, tuple(float(x) for x in np.asarray(I).reshape(3)), L / 2.0, r,
                   rotation_from_z(reg.z_o))


@dataclass(frozen=True)
class Pivot:
    """The palm pivot: ``center`` [m] and ``radius`` [m] of the sphere the axis is tangent to
    (``radius = 0``: the axis passes through ``center``), ``n_ref`` = registered ``n_r``
    (picks the tangent line), ``p_r`` the registered palm contact point."""

    center: np.ndarray
    radius: float
    n_ref: np.ndarray
    p_r: np.ndarray

    @classmethod
    def from_registration(cls, reg: Registration, kind: str = "point") -> Pivot:
        if kind not in PIVOTS:
            raise ValueError(f"wrench.pivot: {kind!r} is not one of {list(PIVOTS)}")
        n_r = np.asarray(reg.n_r, float)
        p_r = np.asarray(reg.p_r, float)
        if kind == "point":
            return cls(np.asarray(reg.axis_point_r, float), 0.0, n_r, p_r)
        c = np.asarray(reg.internal_link_center, float)
        rho = float(reg.internal_link_radius) + float(reg.pen_radius)
        return cls(c, rho, n_r, p_r)

    def axis_point(self, p_e, z) -> np.ndarray:
        """The point of the axis nearest the pivot centre (= ``a`` for a point pivot)."""
        d = self.center - p_e
        return p_e + float(d @ z) * z


@dataclass
class PenMotion:
    """Pen pose and motion from the pose map (world frame)."""

    R: np.ndarray        # (3,3) orientation, third column = axis z (tip -> back)
    z: np.ndarray        # (3,)
    p_e: np.ndarray      # tip
    p_o: np.ndarray      # COM
    v_o: np.ndarray      # COM velocity
    a_o: np.ndarray      # COM acceleration (a_obj)
    omega: np.ndarray    # angular velocity
    alpha: np.ndarray    # angular acceleration


class PoseMap:
    """The pose map ``p_e -> pen pose`` and its exact derivatives (CasADi, built once).

    ``pm(p_e, v_e, a_e) -> PenMotion``; ``pm.pose(p_e) -> (R, p_o)``. ``model`` =
    ``'exact'`` or ``'paper15'`` (only ``a_o`` differs, see the module docstring).
    """

    def __init__(self, pen: PenModel, pivot: Pivot, model: str = "exact"):
        import casadi as ca

        if model not in WRENCH_MODELS:
            raise ValueError(f"wrench.model: {model!r} is not one of {list(WRENCH_MODELS)}")
        self.pen, self.pivot, self.model = pen, pivot, model
        p = ca.SX.sym("p", 3)
        v = ca.SX.sym("v", 3)
        a = ca.SX.sym("a", 3)
        R, po, vo, ao, om, al = self.symbolic(p, v, a)
        out = ca.vertcat(ca.reshape(R, 9, 1), po, vo, ao, om, al)
        self._f = ca.Function("pose_map", [p, v, a], [out])
        self._fpose = ca.Function("pose", [p], [ca.vertcat(ca.reshape(R, 9, 1), po)])
        # fast evaluation through CasADi's buffer interface (the ordinary call costs
        # ~140 µs of Python conversion, the buffer ~10 µs)
        self._in = [np.zeros(3), np.zeros(3), np.zeros(3)]
        self._out = np.zeros(24)
        self._buf, self._trig = self._f.buffer()
        for i, x in enumerate(self._in):
            self._buf.set_arg(i, memoryview(x))
        self._buf.set_res(0, memoryview(self._out))

    def symbolic(self, p, v, a):
        """CasADi SX expressions ``(R, p_o, v_o, a_o, ω, α)`` of the map at the symbolic tip
        state ``(p, v, a)`` (for fusing into larger functions)."""
        import casadi as ca

        pen, pivot, model = self.pen, self.pivot, self.model
        R0 = np.asarray(pen.R0, float)
        z0 = R0[:, 2]
        c = ca.DM(pivot.center)
        d = c - p
        D = ca.sqrt(ca.dot(d, d))
        u = d / D
        if pivot.radius > 0.0:
            nr = ca.DM(pivot.n_ref)
            wv = nr - ca.dot(nr, u) * u
            w = wv / ca.sqrt(ca.dot(wv, wv))
            sb = pivot.radius / D
            z = ca.sqrt(1 - sb**2) * u + sb * w
        else:
            z = u
        k = ca.cross(ca.DM(z0), z)
        K = ca.skew(k)
        Rm = ca.DM.eye(3) + K + (K @ K) / (1 + ca.dot(ca.DM(z0), z))
        R = Rm @ ca.DM(R0)
        po = p + pen.l_c * z
        Rv = ca.reshape(R, 9, 1)
        Rd = ca.jtimes(Rv, p, v)
        Rdd = ca.jtimes(Rd, p, v) + ca.jtimes(Rd, v, a)
        vo = ca.jtimes(po, p, v)
        ao = ca.jtimes(vo, p, v) + ca.jtimes(vo, v, a)
        Rd_m = ca.reshape(Rd, 3, 3)
        Rdd_m = ca.reshape(Rdd, 3, 3)
        W = Rd_m @ R.T
        A = Rdd_m @ R.T + Rd_m @ Rd_m.T
        om = ca.vertcat(W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]) / 2
        al = ca.vertcat(A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1]) / 2
        if model == "paper15":
            # eq. (15): lever ratio about the pivot point on the axis
            pa = p + ca.dot(d, z) * z
            ratio = ca.norm_2(po - pa) / ca.norm_2(p - pa)
            ao = ratio * a
        return R, po, vo, ao, om, al

    def __call__(self, p_e, v_e, a_e) -> PenMotion:
        """Pose and motion at the tip state ``(p_e, ṗ_e, p̈_e)`` (each (3,))."""
        i0, i1, i2 = self._in
        i0[:] = p_e
        i1[:] = v_e
        i2[:] = a_e
        self._trig()
        o = self._out.copy()
        R = o[:9].reshape(3, 3, order="F")
        return PenMotion(R, R[:, 2].copy(), i0.copy(), o[9:12], o[12:15], o[15:18],
                         o[18:21], o[21:24])

    def pose(self, p_e):
        """``(R, p_o)`` at tip position ``p_e``."""
        o = np.asarray(self._fpose(p_e)).reshape(-1)
        return o[:9].reshape(3, 3, order="F"), o[9:12]

    def contact_point(self, p_o, z) -> np.ndarray:
        """Palm contact point for a pen axis through ``p_o`` along ``z``: the registered
        ``p_r`` (point pivot) or the point of the internal-link sphere nearest the axis
        (sphere pivot)."""
        pv = self.pivot
        if pv.radius == 0.0:
            return pv.p_r
        d = pv.center - p_o
        perp = d - float(d @ z) * z
        n = -perp / math.sqrt(float(perp @ perp))      # from the sphere centre to the axis
        return pv.center + (pv.radius - self.pen.radius) * n


def paper_friction(v, pen_down: bool, normal, f_en: float, c0: float, cv: float,
                   eps_v: float) -> np.ndarray:
    """Eq. (17), regularised: ``f_e = f_en n − (c_0/sqrt(‖v‖² + ε²) + c_v) v`` while the pen
    is down (``v`` the tip velocity), zero while it is up. Force on the pen [N]."""
    if not pen_down:
        return np.zeros(3)
    v = np.asarray(v, float)
    s = math.sqrt(float(v @ v) + eps_v * eps_v)
    return f_en * np.asarray(normal, float) - (c0 / s + cv) * v


def object_wrench(mass, I_world, a_o, omega, alpha, gravity) -> np.ndarray:
    """``w_obj = [M (a_obj − g); I α + ω × I ω]`` (world inertia ``I``)."""
    Iw = I_world @ omega
    return np.concatenate([mass * (a_o - gravity), I_world @ alpha + cross3(omega, Iw)])


def desired_wrench(w_obj, f_e, p_e, p_o) -> np.ndarray:
    """Eq. (2): ``w_d = w_obj − G_e f_e``, ``G_e = [I3; [p_e − p_o]×]``."""
    return w_obj - np.concatenate([f_e, cross3(p_e - p_o, f_e)])


@dataclass(frozen=True)
class FeedbackGains:
    """Object-level PD (computed torque): natural frequencies [Hz] and damping ratios of the
    tip-position and pen-orientation error dynamics; 0 Hz switches a loop off."""

    pos_hz: float = 15.0
    pos_zeta: float = 1.0
    rot_hz: float = 15.0
    rot_zeta: float = 1.0

    def gains(self):
        wp, wr = 2 * math.pi * self.pos_hz, 2 * math.pi * self.rot_hz
        return wp * wp, 2 * self.pos_zeta * wp, wr * wr, 2 * self.rot_zeta * wr


@dataclass
class WrenchOut:
    """One evaluation of :class:`DesiredWrench`."""

    w_d: np.ndarray        # (6,) desired wrench about the actual COM (fingers + palm)
    w_obj: np.ndarray      # (6,) inertial/gravity part (with feedback)
    w_fb: np.ndarray       # (6,) the feedback part of w_obj
    f_e: np.ndarray        # (3,) modelled paper force on the pen
    des: PenMotion         # desired pen motion (pose map at the desired tip)
    tip: np.ndarray        # actual tip position
    tip_vel: np.ndarray    # actual tip velocity


class DesiredWrench:
    """Desired wrench per control step from the desired tip state and the actual pen state.

    ``dw(p_des, v_des, a_des, pen_down, p_o, R, v_o, omega) -> WrenchOut``. ``gravity`` is
    the gravity vector [m/s²] (pass zeros for ``gravity: false``); paper parameters as in
    :func:`paper_friction`; the friction uses the desired tip velocity (the given
    trajectory, as in eq. 17).
    """

    def __init__(self, pose_map: PoseMap, gravity, paper_normal, f_en: float, c0: float,
                 cv: float, eps_v: float, gains: FeedbackGains = FeedbackGains()):
        self.pm = pose_map
        self.pen = pose_map.pen
        self.g = np.asarray(gravity, float)
        self.n = np.asarray(paper_normal, float) / np.linalg.norm(paper_normal)
        self.f_en, self.c0, self.cv, self.eps = float(f_en), float(c0), float(cv), float(eps_v)
        self.kp, self.dp, self.kr, self.dr = gains.gains()
        self.Ib_diag = np.asarray(self.pen.inertia, float)

    def __call__(self, p_des, v_des, a_des, pen_down, p_o, R, v_o, omega) -> WrenchOut:
        pen = self.pen
        des = self.pm(p_des, v_des, a_des)
        z = R[:, 2]
        r_oe = -pen.l_c * z                                 # p_e − p_o
        tip = p_o + r_oe
        tip_v = v_o + cross3(omega, r_oe)
        # computed-torque feedback on top of the feedforward (des.a_o, des.alpha)
        E = des.R @ R.T
        e_R = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        d_alpha = self.kr * e_R + self.dr * (des.omega - omega)
        d_tip = self.kp * (p_des - tip) + self.dp * (v_des - tip_v)
        d_com = d_tip + cross3(d_alpha, -r_oe)
        a_c = des.a_o + d_com
        alpha_c = des.alpha + d_alpha
        Iw = (R * self.Ib_diag) @ R.T
        Iom = Iw @ omega
        m = pen.mass
        w_obj = np.empty(6)
        w_obj[:3] = m * (a_c - self.g)
        w_obj[3:] = Iw @ alpha_c + cross3(omega, Iom)
        w_fb = np.empty(6)
        w_fb[:3] = m * d_com
        w_fb[3:] = Iw @ d_alpha
        if pen_down:
            v = v_des
            sv = math.sqrt(float(v @ v) + self.eps * self.eps)
            f_e = self.f_en * self.n - (self.c0 / sv + self.cv) * v
        else:
            f_e = np.zeros(3)
        w_d = w_obj.copy()
        w_d[:3] -= f_e
        w_d[3:] -= cross3(r_oe, f_e)
        return WrenchOut(w_d, w_obj, w_fb, f_e, des, tip, tip_v)


def build_desired_wrench(reg: Registration, cfg, inertia=None) -> DesiredWrench:
    """The desired wrench (:class:`rich_ocp.model.wrench.DesiredWrench`) of the registered pen from a
    :class:`rich_ocp.config.Config` (blocks ``paper``, ``wrench``): the pose map (pivot, model),
    gravity along ``−paper.normal``, the paper's force (eq. 17) and the object-level feedback.
    ``inertia`` (3,) overrides the pen's principal inertia (e.g. MuJoCo's)."""
    pen = PenModel.from_registration(reg, inertia)
    pm = PoseMap(pen, Pivot.from_registration(reg, cfg.wrench.pivot), cfg.wrench.model)
    n = np.array(reg.paper_normal, float)  # the workspace stage's paper plane
    n = n / np.linalg.norm(n)
    g = -cfg.paper.gravity * n if cfg.wrench.gravity else np.zeros(3)
    w = cfg.wrench
    gains = FeedbackGains(w.pos_hz, w.pos_zeta, w.rot_hz, w.rot_zeta)
    return DesiredWrench(pm, g, n, cfg.paper.normal_force, cfg.paper.c0, cfg.paper.cv, cfg.paper.eps_v, gains)
