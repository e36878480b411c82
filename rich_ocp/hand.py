"""Hand model: one parametric description, two models (MuJoCo and CasADi).

The hand description is a YAML file under ``configs/hand/`` (see ``rich_hand.yaml`` for the
format and the frame conventions). :func:`load_hand_description` turns it into a frozen
:class:`HandDescription`; from that one object this module builds

* a MuJoCo model with :func:`build_spec` (``mujoco.MjSpec``; no XML strings are written by
  hand): a fixed palm body, four 4-joint finger chains, joint-torque actuators, capsule
  collision geoms for the links, sphere geoms for the fingertips, the internal-link sphere
  (the paper's ``p_r`` lies on its surface) and, optionally, a free pen and the paper;
* each finger's kinematic chain (:meth:`HandDescription.chain`, a :class:`rich_ocp.kinematics.Chain`),
  on which :mod:`rich_ocp.kinematics` evaluates frames, points, Jacobians, ``J̇ q̇`` and
  recursive Newton–Euler with numpy or CasADi;
* CasADi functions (:class:`HandKinematics`) for each finger's fingertip forward kinematics,
  any point fixed on the distal link, the 3x4 translational Jacobian, the joint-space mass
  matrix ``M(q)``, gravity ``g(q)`` and Coriolis/centrifugal terms ``C(q, dq) dq``, derived from
  that chain by differentiating the Lagrangian;
* vectorised numpy forward kinematics and Jacobians (:func:`fk_tip_batch`,
  :func:`jac_tip_np`) and bounded inverse kinematics (:func:`ik_tip`).

Kinematic chain of a finger (all quantities from the description): body 1 sits at
``base_pos`` with orientation ``base_euler_deg`` (intrinsic x-y-z) in the palm (= world)
frame; body ``k+1`` sits at ``(0, 0, length_k)`` in body ``k``; joint ``k`` is at the origin of
body ``k`` and turns about ``axis_k`` (body frame). The centre of mass of link ``k`` is at
``(0, 0, length_k / 2)``; its inertia is a uniform solid cylinder (radius ``link_radius``).
The fingertip sphere is centred at ``(0, 0, length_4)`` in body 4.

Equation of motion of a finger (fixed palm; fingers are independent chains, so the hand's
mass matrix is block-diagonal): ``M(q) q'' + C(q, q') q' + g(q) = tau - J(q)^T f`` where ``f``
is the force the fingertip applies to the pen.
"""

from __future__ import annotations

import dataclasses
import functools

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from rich_ocp import kinematics
from rich_ocp.errors import UserError
from rich_ocp.kinematics import link_inertia

FINGER_NAMES = ("thumb", "index", "middle", "ring")
N_JOINTS = 4

# Collision bits: hand geoms touch the pen only; the pen tip touches the paper.
COL_HAND, COL_PEN, COL_PAPER = 1, 2, 4


class HandDescriptionError(UserError):
    """A hand description file is missing, malformed or out of range."""


@dataclass(frozen=True)
class JointDesc:
    axis: tuple[float, float, float]  # unit axis in the body frame
    limits: tuple[float, float]  # rad
    length: float  # m, link length after this joint
    mass: float  # kg, link mass


@dataclass(frozen=True)
class FingerDesc:
    name: str
    base_pos: tuple[float, float, float]
    base_quat: tuple[float, float, float, float]  # (w, x, y, z)
    joints: tuple[JointDesc, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"{self.name}_j{k + 1}" for k in range(len(self.joints)))

    @property
    def limits(self) -> np.ndarray:
        """(4, 2) joint limits [rad]."""
        return np.array([j.limits for j in self.joints], dtype=float)

    @functools.cached_property
    def chain(self) -> kinematics.Chain:
        """The finger's kinematic chain (:mod:`rich_ocp.kinematics`; no link inertias: those
        need the hand's link radius, :meth:`HandDescription.chain`)."""
        return kinematics.Chain(
            name=self.name, base_R=quat_to_mat(self.base_quat), base_p=np.asarray(self.base_pos, dtype=float),
            axes=np.array([j.axis for j in self.joints], dtype=float),
            lengths=np.array([j.length for j in self.joints], dtype=float),
            masses=np.array([j.mass for j in self.joints], dtype=float))


@dataclass(frozen=True)
class HandDescription:
    name: str
    palm_center: tuple[float, float, float]
    palm_half_size: tuple[float, float, float]
    palm_mass: float
    internal_finger: str
    internal_radius: float
    armature: float
    damping: float
    torque_limit: float
    link_radius: float
    tip_radius: float
    fingers: tuple[FingerDesc, ...]
    source: str = ""

    def finger(self, name: str) -> FingerDesc:
        for f in self.fingers:
            if f.name == name:
                return f
        raise HandDescriptionError(
            f"unknown finger {name!r}; allowed: {', '.join(f.name for f in self.fingers)}"
        )

    @property
    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fingers)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All joint names in MuJoCo model order."""
        return tuple(n for f in self.fingers for n in f.joint_names)

    def chain(self, name: str) -> kinematics.Chain:
        """Finger ``name``'s chain with its links' inertias (solid cylinders of ``link_radius``)."""
        c = self.finger(name).chain
        inertias = np.array([link_inertia(m, L, self.link_radius) for m, L in zip(c.masses, c.lengths)])
        return dataclasses.replace(c, inertias=inertias)

    @property
    def internal_center(self) -> np.ndarray:
        """Centre of the internal-link sphere: the base joint of ``internal_finger``."""
        return np.array(self.finger(self.internal_finger).base_pos, dtype=float)


# --------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------


def euler_xyz_to_quat(euler_deg: Sequence[float]) -> tuple[float, float, float, float]:
    """Intrinsic x-y-z Euler angles [deg] -> unit quaternion (w, x, y, z)."""
    rx, ry, rz = np.deg2rad(np.asarray(euler_deg, dtype=float))

    def q_axis(ax: int, a: float) -> np.ndarray:
        q = np.zeros(4)
        q[0] = np.cos(a / 2)
        q[1 + ax] = np.sin(a / 2)
        return q

    q = quat_mul(quat_mul(q_axis(0, rx), q_axis(1, ry)), q_axis(2, rz))
    q = q / np.linalg.norm(q)
    return tuple(float(x) for x in q)  # type: ignore[return-value]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_to_mat(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _vec(d: dict, key: str, where: str, n: int = 3) -> tuple[float, ...]:
    v = d.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
    ):
        raise HandDescriptionError(f"{where}.{key}: expected a list of {n} numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _pos(d: dict, key: str, where: str, lo: float = 0.0, hi: float = np.inf) -> float:
    v = d.get(key)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not (lo < v <= hi):
        raise HandDescriptionError(f"{where}.{key}: expected a number in ({lo}, {hi}], got {v!r}")
    return float(v)


def _nonneg(d: dict, key: str, where: str) -> float:
    v = d.get(key, 0.0)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or v < 0:
        raise HandDescriptionError(f"{where}.{key}: expected a number >= 0, got {v!r}")
    return float(v)


def _check_keys(d: dict, allowed: Sequence[str], where: str) -> None:
    if not isinstance(d, dict):
        raise HandDescriptionError(f"{where}: expected a mapping, got {type(d).__name__}")
    for k in d:
        if k not in allowed:
            raise HandDescriptionError(
                f"{where}: unknown key {k!r}; allowed keys: {', '.join(allowed)}"
            )


def parse_hand_description(data: dict, source: str = "") -> HandDescription:
    """Validate a hand description dict (the YAML's content)."""
    top = ("name", "palm", "internal_link", "joint_defaults", "link_radius", "tip_radius", "fingers")
    _check_keys(data, top, "hand")
    for k in top:
        if k not in data:
            raise HandDescriptionError(f"hand: missing key {k!r}")
    palm = data["palm"]
    _check_keys(palm, ("center", "half_size", "mass"), "hand.palm")
    inter = data["internal_link"]
    _check_keys(inter, ("finger", "radius"), "hand.internal_link")
    jd = data.get("joint_defaults") or {}
    _check_keys(jd, ("armature", "damping", "torque_limit"), "hand.joint_defaults")
    fingers_raw = data["fingers"]
    if not isinstance(fingers_raw, list):
        raise HandDescriptionError("hand.fingers: expected a list")
    names = [f.get("name") for f in fingers_raw if isinstance(f, dict)]
    if tuple(names) != FINGER_NAMES:
        raise HandDescriptionError(
            f"hand.fingers: expected fingers {', '.join(FINGER_NAMES)} in this order, got {names}"
        )
    fingers = []
    for i, fr in enumerate(fingers_raw):
        where = f"hand.fingers[{fr['name']}]"
        _check_keys(fr, ("name", "base_pos", "base_euler_deg", "joints"), where)
        joints_raw = fr.get("joints")
        if not isinstance(joints_raw, list) or len(joints_raw) != N_JOINTS:
            raise HandDescriptionError(f"{where}.joints: expected {N_JOINTS} joints")
        joints = []
        for k, jr in enumerate(joints_raw):
            jw = f"{where}.joints[{k}]"
            _check_keys(jr, ("axis", "limits_deg", "length", "mass"), jw)
            axis = np.array(_vec(jr, "axis", jw))
            if np.linalg.norm(axis) < 1e-12:
                raise HandDescriptionError(f"{jw}.axis: must be non-zero")
            axis = axis / np.linalg.norm(axis)
            lo, hi = _vec(jr, "limits_deg", jw, 2)
            if not lo < hi:
                raise HandDescriptionError(f"{jw}.limits_deg: lower {lo} must be < upper {hi}")
            joints.append(
                JointDesc(
                    axis=tuple(float(x) for x in axis),  # type: ignore[arg-type]
                    limits=(float(np.deg2rad(lo)), float(np.deg2rad(hi))),
                    length=_pos(jr, "length", jw, 0.0, 0.5),
                    mass=_pos(jr, "mass", jw, 0.0, 10.0),
                )
            )
        fingers.append(
            FingerDesc(
                name=fr["name"],
                base_pos=_vec(fr, "base_pos", where),  # type: ignore[arg-type]
                base_quat=euler_xyz_to_quat(_vec(fr, "base_euler_deg", where)),
                joints=tuple(joints),
            )
        )
    if inter.get("finger") not in FINGER_NAMES:
        raise HandDescriptionError(
            f"hand.internal_link.finger: {inter.get('finger')!r} not one of {', '.join(FINGER_NAMES)}"
        )
    return HandDescription(
        name=str(data["name"]),
        palm_center=_vec(palm, "center", "hand.palm"),  # type: ignore[arg-type]
        palm_half_size=_vec(palm, "half_size", "hand.palm"),  # type: ignore[arg-type]
        palm_mass=_pos(palm, "mass", "hand.palm", 0.0, 100.0),
        internal_finger=inter["finger"],
        internal_radius=_pos(inter, "radius", "hand.internal_link", 0.0, 0.1),
        armature=_nonneg(jd, "armature", "hand.joint_defaults"),
        damping=_nonneg(jd, "damping", "hand.joint_defaults"),
        torque_limit=_pos(jd, "torque_limit", "hand.joint_defaults", 0.0, 1000.0),
        link_radius=_pos(data, "link_radius", "hand", 0.0, 0.1),
        tip_radius=_pos(data, "tip_radius", "hand", 0.0, 0.1),
        fingers=tuple(fingers),
        source=source,
    )


def hand_description(cfg) -> HandDescription:
    """The hand description of the config: ``hand.description``'s YAML, with its internal
    finger replaced by ``hand.internal_finger`` when that is set."""
    desc = load_hand_description(cfg.hand.description)
    finger = getattr(cfg.hand, "internal_finger", None)
    if finger is not None and finger != desc.internal_finger:
        desc = dataclasses.replace(desc, internal_finger=str(finger))
    return desc


def load_hand_description(path: str | Path) -> HandDescription:
    """Read and validate a hand description YAML file."""
    p = Path(path)
    if not p.is_file():
        raise HandDescriptionError(f"hand.description: file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:  # pragma: no cover - message path
        raise HandDescriptionError(f"hand.description: {p} is not valid YAML: {e}".splitlines()[0])
    return parse_hand_description(data, source=str(p))


# --------------------------------------------------------------------------------------
# Numpy kinematics (vectorised over a batch of configurations; rich_ocp.kinematics)
# --------------------------------------------------------------------------------------


def chain_frames_np(finger: FingerDesc, Q: np.ndarray):
    """World frames of the 4 bodies for configurations Q (N,4).

    Returns (R (N,4,3,3), p (N,4,3)) with body k's orientation and origin (= joint k)."""
    fr = kinematics.frames(kinematics.NUMPY, finger.chain, Q)
    return np.stack(fr.R, axis=1), np.stack(fr.o, axis=1)


def fk_point_batch(finger: FingerDesc, Q: np.ndarray, p_local: Sequence[float]) -> np.ndarray:
    """World position (N,3) of a point fixed in the distal link's (body 4) frame."""
    fr = kinematics.frames(kinematics.NUMPY, finger.chain, Q)
    return kinematics.point(kinematics.NUMPY, fr, np.asarray(p_local, dtype=float))


def fk_tip_batch(desc: HandDescription, finger: str, Q: np.ndarray) -> np.ndarray:
    """Fingertip sphere centres (N,3) for configurations Q (N,4)."""
    f = desc.finger(finger)
    return fk_point_batch(f, Q, f.chain.tip_local)


def jac_point_batch(finger: FingerDesc, Q: np.ndarray, p_local: Sequence[float]) -> np.ndarray:
    """Translational Jacobians (N,3,4) of a point fixed on the distal link."""
    K = kinematics
    fr = K.frames(K.NUMPY, finger.chain, Q)
    return K.point_jacobian(K.NUMPY, fr, K.point(K.NUMPY, fr, np.asarray(p_local, dtype=float)))


def jac_tip_np(desc: HandDescription, finger: str, q: np.ndarray) -> np.ndarray:
    """Translational Jacobian (3,4) of the fingertip centre (or (N,3,4) for a batch)."""
    f = desc.finger(finger)
    q = np.asarray(q, dtype=float)
    J = jac_point_batch(f, np.atleast_2d(q), f.chain.tip_local)
    return J[0] if q.ndim == 1 else J


def ik_tip(
    desc: HandDescription,
    finger: str,
    target: Sequence[float],
    q0: Sequence[float] | None = None,
    tol: float = 1e-9,
    restarts: int = 8,
    seed: int = 0,
    posture_weight: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Inverse kinematics of the fingertip centre within joint limits.

    Bounded least squares (scipy, trust-region reflective) from ``q0`` (default: mid-range),
    with deterministic restarts when the residual stays above ``tol``. ``posture_weight`` adds
    a small pull towards ``q0`` to pick one of the redundant (4-DOF for 3-D) solutions.
    Returns ``(q, residual_m)`` with the best solution found (``residual`` = ||p(q) - target||).
    """
    from scipy.optimize import least_squares

    f = desc.finger(finger)
    lim = f.limits
    target = np.asarray(target, dtype=float)
    q_ref = np.mean(lim, axis=1) if q0 is None else np.clip(np.asarray(q0, float), lim[:, 0], lim[:, 1])
    tip_local = (0.0, 0.0, f.joints[-1].length)
    w = float(posture_weight)

    def res(q):
        r = fk_point_batch(f, q[None], tip_local)[0] - target
        if w > 0:
            return np.concatenate([r, w * (q - q_ref)])
        return r

    def jac(q):
        J = jac_point_batch(f, q[None], tip_local)[0]
        if w > 0:
            return np.vstack([J, w * np.eye(N_JOINTS)])
        return J

    rng = np.random.default_rng(seed)
    best_q, best_r = q_ref.copy(), np.inf
    starts = [q_ref] + [rng.uniform(lim[:, 0], lim[:, 1]) for _ in range(restarts)]
    for s in starts:
        sol = least_squares(res, s, jac=jac, bounds=(lim[:, 0], lim[:, 1]), xtol=1e-14,
                            ftol=1e-15, gtol=1e-15, method="trf", max_nfev=200)
        q = np.clip(sol.x, lim[:, 0], lim[:, 1])
        r = float(np.linalg.norm(fk_point_batch(f, q[None], tip_local)[0] - target))
        if r < best_r - 1e-15:
            best_q, best_r = q, r
        if best_r < tol:
            break
    return best_q, best_r


# --------------------------------------------------------------------------------------
# CasADi kinematics and dynamics
# --------------------------------------------------------------------------------------


class HandKinematics:
    """CasADi functions per finger, built from a :class:`HandDescription`.

    Attributes are dicts keyed by finger name:

    * ``fk_tip[f]``: ``q (4) -> p (3)`` fingertip sphere centre (world);
    * ``fk_point[f]``: ``(q (4), p_local (3)) -> p (3)`` a point fixed in the distal link frame;
    * ``jac_tip[f]``: ``q -> J (3x4)``, ``jac_point[f]``: ``(q, p_local) -> J (3x4)``;
    * ``rot_distal[f]``: ``q -> R (3x3)`` orientation of the distal link;
    * ``mass[f]``: ``q -> M (4x4)`` (includes joint armature);
    * ``gravity[f]``: ``q -> g (4)``;  ``coriolis[f]``: ``(q, dq) -> C(q, dq) dq (4)``;
    * ``bias[f]``: ``(q, dq) -> C dq + g`` (MuJoCo's ``qfrc_bias``).

    ``gravity_vec`` is the world gravity acceleration (m/s^2).
    """

    def __init__(self, desc: HandDescription, gravity_vec: Sequence[float] = (0.0, 0.0, -9.81)):
        import casadi as ca

        self.desc = desc
        self.gravity_vec = np.asarray(gravity_vec, dtype=float)
        self.chain = {f.name: desc.chain(f.name) for f in desc.fingers}
        self.fk_tip, self.fk_point, self.jac_tip, self.jac_point = {}, {}, {}, {}
        self.rot_distal, self.mass, self.gravity, self.coriolis, self.bias = {}, {}, {}, {}, {}
        for f in desc.fingers:
            self._build(ca, self.chain[f.name])

    def _build(self, ca, chain: kinematics.Chain) -> None:
        K = kinematics
        n = chain.name
        q = ca.SX.sym("q", N_JOINTS)
        dq = ca.SX.sym("dq", N_JOINTS)
        pl = ca.SX.sym("p_local", 3)
        fr = K.frames(K.CASADI, chain, q)
        tip = K.point(K.CASADI, fr, chain.tip_local)
        pt = K.point(K.CASADI, fr, pl)
        self.fk_tip[n] = ca.Function(f"fk_tip_{n}", [q], [tip], ["q"], ["p"])
        self.fk_point[n] = ca.Function(f"fk_point_{n}", [q, pl], [pt], ["q", "p_local"], ["p"])
        self.jac_tip[n] = ca.Function(f"jac_tip_{n}", [q], [ca.jacobian(tip, q)], ["q"], ["J"])
        self.jac_point[n] = ca.Function(
            f"jac_point_{n}", [q, pl], [ca.jacobian(pt, q)], ["q", "p_local"], ["J"]
        )
        self.rot_distal[n] = ca.Function(f"rot_distal_{n}", [q], [fr.R[-1]], ["q"], ["R"])

        # Lagrangian dynamics: M = sum m Jv^T Jv + Jw^T R I R^T Jw, V = -sum m g^T p_com.
        M = ca.SX.zeros(N_JOINTS, N_JOINTS)
        V = ca.SX(0)
        gvec = ca.SX(self.gravity_vec)
        for k, (Rk, pk) in enumerate(zip(fr.R, fr.o)):
            mass, length = float(chain.masses[k]), float(chain.lengths[k])
            com = pk + Rk[:, 2] * (length / 2.0)
            Jv = ca.jacobian(com, q)
            # angular Jacobian: world axes of joints 1..k
            Jw = ca.horzcat(*[fr.u[i] if i <= k else ca.SX.zeros(3) for i in range(N_JOINTS)])
            I_body = ca.diag(ca.SX(chain.inertias[k]))
            M = M + mass * (Jv.T @ Jv) + Jw.T @ (Rk @ I_body @ Rk.T) @ Jw
            V = V - mass * ca.dot(gvec, com)
        M = M + self.desc.armature * ca.SX.eye(N_JOINTS)
        M = 0.5 * (M + M.T)
        g = ca.gradient(V, q)
        Mdq = M @ dq
        c = ca.jacobian(Mdq, q) @ dq - 0.5 * ca.gradient(ca.dot(dq, Mdq), q)
        self.mass[n] = ca.Function(f"mass_{n}", [q], [M], ["q"], ["M"])
        self.gravity[n] = ca.Function(f"gravity_{n}", [q], [g], ["q"], ["g"])
        self.coriolis[n] = ca.Function(f"coriolis_{n}", [q, dq], [c], ["q", "dq"], ["c"])
        self.bias[n] = ca.Function(f"bias_{n}", [q, dq], [c + g], ["q", "dq"], ["b"])


# --------------------------------------------------------------------------------------
# MuJoCo model (MjSpec)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PenPlacement:
    """A free pen: a cylinder of ``radius`` and ``length`` from ``tip`` along ``axis``."""

    tip: tuple[float, float, float]
    axis: tuple[float, float, float]  # unit, from the tip towards the back end
    radius: float
    length: float
    mass: float
    tip_radius: float = 0.001  # m, the small sphere at the tip that touches the paper


@dataclass(frozen=True)
class PaperPlacement:
    origin: tuple[float, float, float]
    normal: tuple[float, float, float]  # towards the pen
    half_size: float = 0.08
    friction: float = 0.3


@dataclass(frozen=True)
class SceneOptions:
    timestep: float = 0.001
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    cone: str = "elliptic"  # "elliptic" | "pyramidal"
    impratio: float = 10.0
    finger_friction: float = 1.0
    pen: PenPlacement | None = None
    paper: PaperPlacement | None = None
    extra: dict = field(default_factory=dict)


def rotation_from_z(z: Sequence[float]) -> np.ndarray:
    """A rotation matrix whose third column is the unit vector ``z``."""
    z = np.asarray(z, dtype=float)
    z = z / np.linalg.norm(z)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - z * np.dot(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).reshape(-1))
    return q


def cylinder_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    return link_inertia(mass, length, radius)


def build_spec(desc: HandDescription, options: SceneOptions | None = None):
    """Build the MuJoCo model of the hand (and optionally pen and paper) with MjSpec."""
    import mujoco

    opt = options or SceneOptions()
    spec = mujoco.MjSpec()
    spec.modelname = desc.name
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.degree = False
    spec.option.timestep = opt.timestep
    spec.option.gravity = np.asarray(opt.gravity, dtype=float)
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC if opt.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    spec.option.impratio = opt.impratio

    world = spec.worldbody
    light = world.add_light()
    light.pos = [0.4, 0.0, 0.5]
    light.dir = [-0.6, 0.0, -0.8]

    palm = world.add_body()
    palm.name = "palm"
    palm.mass = desc.palm_mass
    palm.ipos = np.asarray(desc.palm_center)
    hs = np.asarray(desc.palm_half_size)
    palm.inertia = desc.palm_mass / 3.0 * np.array(
        [hs[1] ** 2 + hs[2] ** 2, hs[0] ** 2 + hs[2] ** 2, hs[0] ** 2 + hs[1] ** 2]
    )
    g = palm.add_geom()
    g.name = "palm_box"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = hs
    g.pos = np.asarray(desc.palm_center)
    g.rgba = [0.25, 0.25, 0.3, 1.0]
    g.contype, g.conaffinity = COL_HAND, COL_PEN
    gi = palm.add_geom()
    gi.name = "internal_link"
    gi.type = mujoco.mjtGeom.mjGEOM_SPHERE
    gi.size = [desc.internal_radius, 0, 0]
    gi.pos = desc.internal_center
    gi.rgba = [0.8, 0.5, 0.2, 1.0]
    gi.contype, gi.conaffinity = COL_HAND, COL_PEN
    gi.friction = [opt.finger_friction, 0.005, 0.0001]

    colours = {"thumb": [0.85, 0.3, 0.3, 1], "index": [0.3, 0.7, 0.3, 1],
               "middle": [0.3, 0.4, 0.85, 1], "ring": [0.6, 0.6, 0.6, 1]}
    for f in desc.fingers:
        parent = palm
        for k, j in enumerate(f.joints):
            b = parent.add_body()
            b.name = f"{f.name}_link{k + 1}"
            if k == 0:
                b.pos = np.asarray(f.base_pos)
                b.quat = np.asarray(f.base_quat)
            else:
                b.pos = [0.0, 0.0, f.joints[k - 1].length]
            b.mass = j.mass
            b.ipos = [0.0, 0.0, j.length / 2.0]
            b.inertia = link_inertia(j.mass, j.length, desc.link_radius)
            jt = b.add_joint()
            jt.name = f.joint_names[k]
            jt.type = mujoco.mjtJoint.mjJNT_HINGE
            jt.axis = np.asarray(j.axis)
            jt.range = np.asarray(j.limits)
            jt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            jt.armature = desc.armature
            jt.damping = [desc.damping, 0.0, 0.0]
            cg = b.add_geom()
            cg.name = f"{f.name}_link{k + 1}_geom"
            cg.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            cg.fromto = [0, 0, 0, 0, 0, j.length]
            cg.size = [desc.link_radius, 0, 0]
            cg.rgba = colours.get(f.name, [0.6, 0.6, 0.6, 1])
            cg.contype, cg.conaffinity = COL_HAND, COL_PEN
            cg.friction = [opt.finger_friction, 0.005, 0.0001]
            parent = b
        tg = parent.add_geom()
        tg.name = f"{f.name}_tip"
        tg.type = mujoco.mjtGeom.mjGEOM_SPHERE
        tg.size = [desc.tip_radius, 0, 0]
        tg.pos = [0.0, 0.0, f.joints[-1].length]
        tg.rgba = [0.95, 0.85, 0.6, 1]
        tg.contype, tg.conaffinity = COL_HAND, COL_PEN
        tg.friction = [opt.finger_friction, 0.005, 0.0001]
        s = parent.add_site()
        s.name = f"{f.name}_tip_site"
        s.pos = [0.0, 0.0, f.joints[-1].length]

    for f in desc.fingers:
        for jn in f.joint_names:
            a = spec.add_actuator()
            a.name = jn
            a.target = jn
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.gainprm[0] = 1.0
            a.ctrlrange = [-desc.torque_limit, desc.torque_limit]
            a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE

    if opt.pen is not None:
        _add_pen(spec, opt.pen, opt.finger_friction)
    if opt.paper is not None:
        _add_paper(spec, opt.paper)
    return spec


def _add_pen(spec, pen: PenPlacement, friction: float) -> None:
    import mujoco

    R = rotation_from_z(pen.axis)
    tip = np.asarray(pen.tip, dtype=float)
    com = tip + R[:, 2] * pen.length / 2.0
    b = spec.worldbody.add_body()
    b.name = "pen"
    b.pos = com
    b.quat = mat_to_quat(R)
    b.mass = pen.mass
    b.ipos = [0, 0, 0]
    b.inertia = cylinder_inertia(pen.mass, pen.radius, pen.length)
    fj = b.add_freejoint()
    fj.name = "pen_free"
    g = b.add_geom()
    g.name = "pen_body"
    g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    # body frame: origin at the COM, z along the axis; the cone-free cylinder ends short of the
    # tip, where a small sphere touches the paper.
    body_start = -pen.length / 2.0 + 2 * pen.radius
    g.fromto = [0, 0, body_start, 0, 0, pen.length / 2.0]
    g.size = [pen.radius, 0, 0]
    g.rgba = [0.95, 0.7, 0.1, 1]
    g.contype, g.conaffinity = COL_PEN, COL_HAND
    g.friction = [friction, 0.005, 0.0001]
    cone = b.add_geom()
    cone.name = "pen_cone"
    cone.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    cone.fromto = [0, 0, -pen.length / 2.0 + pen.tip_radius, 0, 0, body_start]
    cone.size = [pen.radius * 0.5, 0, 0]
    cone.rgba = [0.85, 0.6, 0.35, 1]
    cone.contype, cone.conaffinity = 0, 0
    t = b.add_geom()
    t.name = "pen_tip_geom"
    t.type = mujoco.mjtGeom.mjGEOM_SPHERE
    t.size = [pen.tip_radius, 0, 0]
    t.pos = [0, 0, -pen.length / 2.0 + pen.tip_radius]
    t.rgba = [0.05, 0.05, 0.05, 1]
    t.contype, t.conaffinity = COL_PEN, COL_PAPER
    t.friction = [0.2, 0.005, 0.0001]
    s = b.add_site()
    s.name = "pen_tip"
    s.pos = [0, 0, -pen.length / 2.0]


def _add_paper(spec, paper: PaperPlacement) -> None:
    import mujoco

    n = np.asarray(paper.normal, dtype=float)
    n = n / np.linalg.norm(n)
    R = rotation_from_z(n)
    g = spec.worldbody.add_geom()
    g.name = "paper"
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    thick = 0.002
    g.size = [paper.half_size, paper.half_size, thick]
    g.pos = np.asarray(paper.origin, dtype=float) - n * thick
    g.quat = mat_to_quat(R)
    g.rgba = [0.97, 0.97, 0.93, 1]
    g.contype, g.conaffinity = COL_PAPER, 0
    g.friction = [paper.friction, 0.005, 0.0001]


def _joint_ids(model, desc: HandDescription, fingers: Sequence[str]) -> np.ndarray:
    import mujoco

    return np.asarray([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
                       for fn in fingers for jn in desc.finger(fn).joint_names], dtype=int)


def joint_qpos_adr(model, desc: HandDescription, fingers: Sequence[str]) -> np.ndarray:
    """qpos addresses of the joints of ``fingers`` (in the given finger order, chain order)."""
    return np.asarray(model.jnt_qposadr[_joint_ids(model, desc, fingers)], dtype=int)


def joint_dof_adr(model, desc: HandDescription, fingers: Sequence[str]) -> np.ndarray:
    """dof (qvel) addresses of the joints of ``fingers`` (in the given order, chain order)."""
    return np.asarray(model.jnt_dofadr[_joint_ids(model, desc, fingers)], dtype=int)


def paper_surface_origin(tip, axis, normal, tip_sphere_radius: float = PenPlacement.tip_radius) -> np.ndarray:
    """A point of the paper's surface such that the pen's tip sphere (radius ``r_t``, centred
    ``r_t`` from the tip along the axis) just touches it while the tip point (site
    ``pen_tip``) lies on the nominal paper plane through ``tip``: the surface is lowered by
    ``r_t (1 - axis . n)`` along the normal. Every scene places its paper with this."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.asarray(tip, float) - tip_sphere_radius * (1.0 - float(z @ n)) * n


def scene_options_from_registration(reg, gravity_mag: float = 9.81, **kw) -> SceneOptions:
    """Scene with the pen at its registered pose (tip on the paper) and the paper through the
    registered tip; gravity points along -paper_normal. Extra keywords go to SceneOptions."""
    n = np.asarray(reg.paper_normal, float)
    n = n / np.linalg.norm(n)
    return SceneOptions(
        gravity=tuple(-gravity_mag * n),
        pen=PenPlacement(
            tip=tuple(reg.pen_tip), axis=tuple(reg.pen_axis), radius=float(reg.pen_radius),
            length=float(reg.pen_length), mass=float(reg.pen_mass),
        ),
        paper=PaperPlacement(
            origin=tuple(paper_surface_origin(reg.paper_origin, reg.pen_axis, n)),
            normal=tuple(n),
        ),
        **kw,
    )


def export_models(cfg, out_dir: Path, workspace_dir: Path | None = None) -> dict:
    """Write ``hand.xml`` (the hand alone) and, given the workspace stage's registration,
    ``scene.xml`` (hand + registered pen + paper), both built with MjSpec."""
    from rich_ocp.io import atomic_outputs
    from rich_ocp.registration import Registration

    desc = hand_description(cfg)
    out = {}
    with atomic_outputs(out_dir) as tmp:
        spec = build_spec(desc)
        spec.compile()
        (tmp / "hand.xml").write_text(spec.to_xml())
        out["hand_xml"] = str(Path(out_dir) / "hand.xml")
        if workspace_dir is not None:
            reg = Registration.load(Path(workspace_dir) / "registration.json")
            sspec = build_spec(desc, scene_options_from_registration(reg, cfg.paper.gravity))
            sspec.compile()
            (tmp / "scene.xml").write_text(sspec.to_xml())
            out["scene_xml"] = str(Path(out_dir) / "scene.xml")
    return out
