"""Hand mode of the writing simulation: the torque-controlled hand holds the pen (issue 4).

The pen is a free body held **only** by real MuJoCo contacts: the three fingertips, the
internal link on the palm (``p_r``) and the paper under the tip. There is no weld, equality
constraint or mocap body on the pen. Parameters: config block ``sim.hand``
(:class:`HandModeConfig` via :func:`config_from`), physics/control steps from ``sim``.
Per control step (``control_dt``, default 1 kHz; physics ``physics_dt``, default 0.5 ms):

1. Read the pen's pose and twist and its contacts (:class:`_ContactReader`, from the last
   physics step, so contact list and ``efc_force`` agree): for finger ``i`` every contact
   between a geom of its distal body and the pen; the contact point ``p_i`` is the
   force-weighted mean of their positions, the measured force ``fm_i`` (on the pen) their
   sum, and the sliding velocity ``v_i`` the force-weighted tangential velocity of the
   fingertip's material point relative to the pen's at the contact (``cvel``). A finger that
   touches nothing keeps its last contact point (carried with the pen). Forces on any other
   hand geom (distal capsule, proximal links) are reported as *link contacts*.
2. Desired wrench (:class:`rich_ocp.wrench.DesiredWrench`: pose map, gravity, paper
   friction, object-level PD) at the actual pose, RICH reduction (or not) and the per-step
   force LP on the actual contact points: the object mode's
   :class:`rich_ocp.controller.Controller`.
3. Joint torques of the 12 writing joints (thumb, index, middle):
   ``τ = J_c(q)ᵀ f + b(q, q̇) + M(q) q̈_ref + b_j q̇_ref + P τ_PD``,
   ``τ_PD = K_p (q_ref − q) + K_d (q̇_ref − q̇)``:
   ``J_cᵀ f`` at the actual contact point on the distal body (``mj_applyFT``), ``b`` the
   bias forces (``qfrc_bias``: gravity, Coriolis), ``M q̈_ref`` by ``mj_mulM``, ``b_j q̇_ref``
   the joints' own damping (``damping``). ``q_ref`` is the IK posture that follows the pen:
   the fingertip-sphere centres where they are on the pen (in the pen frame, low-passed at
   ``follow_grasp_hz``: rolling of the spheres, penetration and creep are followed; a grasp
   frozen at the start point makes the PD fight the fingertips' rolling, it then holds the
   pen ~0.3 mm off the paper and palm), carried with the pen's *desired* pose (the pose map
   at the desired tip; following the actual pose leaves the pen-finger system without
   stiffness and the squeeze runs away). ``P`` (``palm_free``, while RICH is active) removes
   the PD's generalised force on the palm-gap motion (:func:`_palm_push_torque`), so the
   push onto the palm is the LP's alone, as in object mode. One damped-least-squares step per control step from the
   previous ``q_ref`` (MuJoCo site Jacobians on a scratch ``MjData``, one batched 3x3 solve
   for the three fingers) plus a pull towards the grasp posture in each finger's null space
   (``null_gain``; 4 joints, 3 task coordinates), clipped to the joint limits; ``q̇_ref``,
   ``q̈_ref`` its low-passed finite differences. The ring finger is curled out of the way
   (``ring_q``) by a PD with bias compensation. Torques are clipped to the actuator range;
   clipped steps are counted.

Palm and paper are the controller's model, as in object mode (``sim.palm_friction``,
``sim.paper_friction``): a frictionless internal link (RICH's reaction is a pure normal
force) and a frictionless paper with eq. (17)'s friction applied at the tip while it
touches (explicit contact pairs with condim 1: MuJoCo combines two geoms' condim by max,
and the pen needs friction for the fingertips).

Contact fidelity (summary ``paper_contact_fraction``: pen-down steps with the tip within
±0.15 mm of the writing plane; ``palm_contact_fraction``: RICH-active steps with a palm
force > 1 mN; ``xi_corr``). Default triangle, rich: 0.40 / 0.15 / −0.15 with the grasp
frozen in the pen frame, an uncompensated joint damping and the PD acting on the palm
direction (the PD fought the fingertips' rolling and the damping torque, ~0.05 N at the
fingertips while the fingers move — as large as ξ* ≈ 0.06 N — lifted the pen off palm
and paper); 1.00 / 1.00 / 0.68 now (RMS tip error 0.75 → 0.17 mm); logo, rich: 1.00 /
0.99 / 0.54 (RMS 0.08 mm). Without RICH the fingers do not push onto the palm and the pen
touches it on ~4 % of the steps (object mode: 0 %).

Contact model (``sim.hand``): elliptic cones, fingertip friction ``μ`` = ``friction.mu``,
stiff contacts (``solref`` time constant 2 ms = 4 physics steps; with MuJoCo's default
20 ms a 6 N squeeze sinks a fingertip 2–3 mm into the pen and the distal capsule touches
too) and ``impratio`` 100. MuJoCo's friction is a soft constraint: under a steady
tangential load well inside the cone (``|f_t|/f_n`` ≈ 0.2–0.5 here, μ = 1) a contact
*creeps* at a rate proportional to its friction regulariser, i.e. ~1/impratio, independent
of μ — a numerical artefact, not Coulomb sliding (a real fingertip in stick does not slide).
Measured in a 3 s static hold with the grasp optimum (``benchmarks/hand_creep.py``; net
sliding rate of the three fingertips, mm/s): impratio 1: 5.7/2.9/2.7, 3: 1.6/0.8/0.7,
10: 0.35/0.20/0.13, 30: 0.11/0.08/0.06, 100: 0.03/0.03/0.02; at impratio 10, pyramidal
cones 0.86/0.47/0.37; ``solref`` 1/5/20 ms 0.19/0.55/0.85 (worst finger); noslip 3 or 10
iterations ~0.1/0.1/0 at extra physics time; μ 0.5/1.5 0.40/0.35 (μ does not matter:
stick, not Coulomb sliding). impratio 100 makes the creep over a 12 s text < 0.5 mm at no
extra cost per step; on the earlier vertical-paper registration, impratio 10 let the
nominal grasp's index fingertip creep during the 7 s logo until its distal capsule reached
the pen (210 steps of link contact, RMS tip error 2.3 mm), with 100 it stayed on the
fingertip (RMS 0.5 mm, 0.4 mm of sliding). The finger joints get an armature (reflected motor
inertia) and a little damping: without armature the 35 g distal links against the pen's
tiny axial inertia (2.5e-7 kg m²) make the contact solution ring — the pen spins up to
> 50 rad/s within 10 ms and is thrown out. The palm box does not collide with the pen: the
registered pen passes 1.9 mm through the box's corner next to the internal link (a
modelling artefact of the box; the palm's contact with the pen is the internal link).

Initial state: fingers at the IK posture of the grasp (``results/grasp/summary.json``
``optimal`` if given, else the registration's nominal contacts), the pen in the pose map's
pose at the plan's first point, tip on the paper. For ``settle_s`` the controller holds that
point while the LP's finger forces ramp up over ``grip_ramp_s``; then the plan runs.

Failure detection (the run stops at the first failure; ``summary['status']`` is not
``'ok'`` and ``summary['status_code']`` is non-zero, never a silent success):

* ``dropped`` (code 2): tip error above ``drop_mm``, or fewer than two fingertips in
  contact for longer than ``lost_contact_s``;
* ``slip`` (code 3): a fingertip slid more than ``slip_mm`` on the pen since the end of
  settling: the sliding velocity of step 1 integrated in the pen frame (net displacement,
  so creep accumulates and jitter does not). The contact point's drift on the pen surface
  (sliding *and* rolling) is reported separately (``drift1..3``, ``max_contact_drift_mm``);
* ``unstable`` (code 4): non-finite state, or a MuJoCo instability warning.

Speed: the loop avoids per-contact numpy calls (plain Python over the few pen contacts is
faster than numpy on arrays this small; ``np.cross`` alone costs ~40 µs), CasADi and scipy
in the loop; the summary's ``time_split_us`` gives CPU µs per control step by phase
(``benchmarks/sim_modes.py``).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np

from rich_ocp.hand import (
    HandDescription,
    PaperPlacement,
    paper_surface_origin,
    PenPlacement,
    SceneOptions,
    build_spec,
    ik_tip,
    joint_dof_adr,
    joint_qpos_adr,
)

__all__ = [
    "HandModeConfig",
    "HandScene",
    "HandRun",
    "STATUS_CODES",
    "csv_columns",
    "initial_grasp",
    "run_hand",
    "simulate_hand",
]

STATUS_CODES = {"ok": 0, "dropped": 2, "slip": 3, "unstable": 4}


@dataclass(frozen=True)
class HandModeConfig:
    """Parameters of the hand-mode simulation (SI units)."""

    physics_dt: float = 0.0005        # s, MuJoCo timestep
    control_dt: float = 0.001         # s, control period (a multiple of physics_dt)
    impratio: float = 100.0           # friction-to-normal impedance ratio (see the module docstring)
    cone: str = "elliptic"            # elliptic | pyramidal
    contact_timeconst: float = 0.002  # s, solref[0] of hand/pen/paper contacts (>= 2 physics steps)
    contact_dampratio: float = 1.0    # solref[1]
    solimp: tuple = (0.95, 0.99, 0.0005, 0.5, 2.0)
    armature: float = 1e-3            # kg m^2, finger-joint armature (reflected motor inertia)
    damping: float = 0.01             # N m s/rad, finger-joint damping
    kp: float = 2.0                   # N m/rad, joint PD towards the IK posture
    kd: float = 0.05                  # N m s/rad
    ring_q: tuple = (0.0, 1.3, 1.3, 1.2)  # rad, the curled ring finger
    settle_s: float = 0.3             # s, hold the start point before writing
    grip_ramp_s: float = 0.2          # s, ramp of the LP forces from 0 at the start
    drop_mm: float = 10.0             # tip error [mm] that counts as a dropped pen
    lost_contact_s: float = 0.05      # s, < 2 fingertips in contact this long = dropped
    slip_mm: float = 5.0              # contact-point drift on the pen [mm] that counts as slip
    ref_filter_hz: float = 30.0       # low-pass of the IK posture's finite differences
    null_gain: float = 0.01           # per-step pull of the IK posture towards the grasp posture (null space)
    noslip_iterations: int = 0        # MuJoCo noslip post-solver iterations (0: off)
    link_contact_N: float = 0.05      # force on a non-fingertip hand geom counted as a link contact
    record_hz: float = 50.0           # qpos snapshots per second for rendering (0: none)
    palm_friction: bool = False       # friction at the internal-link contact (sim.palm_friction)
    paper_friction: str = "model"     # model (frictionless + eq. 17 at the tip) | mujoco (sim.paper_friction)
    follow_grasp_hz: float = 2.0      # low-pass of the fingertip centres on the pen the posture holds (0: fixed grasp)
    paper_height_tol_mm: float = 0.15  # |tip height| counted as on the paper (summary paper_contact_fraction)
    palm_contact_N: float = 1e-3      # palm force counted as palm contact (summary palm_contact_fraction)
    palm_free: bool = True            # the joint PD exerts no generalised force on the palm-gap motion (RICH-active)

    def __post_init__(self) -> None:
        ratio = self.control_dt / self.physics_dt
        if self.physics_dt <= 0 or self.control_dt <= 0 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"sim_hand: control_dt {self.control_dt} must be a positive multiple of "
                f"physics_dt {self.physics_dt}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ValueError(f"sim_hand.cone: {self.cone!r} is not one of ['elliptic', 'pyramidal']")
        if self.contact_timeconst < 2 * self.physics_dt:
            raise ValueError("sim_hand.contact_timeconst: must be >= 2 physics steps")
        if self.paper_friction not in ("model", "mujoco"):
            raise ValueError(f"sim_hand.paper_friction: {self.paper_friction!r} is not one of ['model', 'mujoco']")


# --------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------
def _scene_options(reg: dict, gravity_vec, hc: HandModeConfig, mu: float) -> SceneOptions:
    n = np.asarray(reg.paper_normal, float)
    return SceneOptions(
        timestep=hc.physics_dt,
        gravity=tuple(float(x) for x in gravity_vec),
        cone=hc.cone,
        impratio=hc.impratio,
        finger_friction=mu,
        pen=PenPlacement(tip=tuple(reg.pen_tip), axis=tuple(reg.pen_axis),
                         radius=float(reg.pen_radius), length=float(reg.pen_length),
                         mass=float(reg.pen_mass)),
        paper=PaperPlacement(origin=tuple(paper_surface_origin(reg.paper_origin,
                                                              reg.pen_axis, n)),
                             normal=tuple(n / np.linalg.norm(n))),
    )


class HandScene:
    """The compiled hand + pen + paper model of hand mode and its index bookkeeping."""

    def __init__(self, desc: HandDescription, reg: dict, gravity_vec, mu: float,
                 hc: HandModeConfig = HandModeConfig()):
        import mujoco

        self.desc, self.reg, self.hc = desc, reg, hc
        self.fingers = tuple(reg.fingers)
        spec = build_spec(desc, _scene_options(reg, gravity_vec, hc, mu))
        spec.option.noslip_iterations = int(hc.noslip_iterations)
        for j in spec.joints:
            if j.name != "pen_free":
                j.armature = hc.armature
                j.damping = [hc.damping, 0.0, 0.0]
        contact_geoms = {"internal_link", "pen_body", "pen_tip_geom", "paper"}
        for g in spec.geoms:
            if g.name in contact_geoms or g.name.endswith("_tip") or g.name.endswith("_geom"):
                g.solref = [hc.contact_timeconst, hc.contact_dampratio]
                g.solimp = list(hc.solimp)
        palm_box = spec.geom("palm_box")
        palm_box.contype, palm_box.conaffinity = 0, 0
        # the palm and paper contacts of the controller's model (as in object mode): a
        # frictionless internal link (RICH's reaction is a pure normal force -ξ x_o) and a
        # frictionless paper with eq. (17) applied at the tip; explicit pairs, because MuJoCo
        # combines two geoms' condim by max and the pen body needs friction for the fingers
        for name, other, frictional in (("internal_link", "pen_body", hc.palm_friction),
                                        ("paper", "pen_tip_geom", hc.paper_friction == "mujoco")):
            if frictional:
                continue
            g = spec.geom(name)
            g.contype, g.conaffinity = 0, 0
            pair = spec.add_pair()
            pair.name, pair.geomname1, pair.geomname2 = f"{name}_{other}", name, other
            pair.condim = 1
            pair.solref = [hc.contact_timeconst, hc.contact_dampratio]
            pair.solimp = list(hc.solimp)
        self.spec = spec
        self.model = m = spec.compile()
        self.mj = mujoco
        self.qadr = joint_qpos_adr(m, desc, self.fingers)
        self.dadr = joint_dof_adr(m, desc, self.fingers)
        self.ring_qadr = joint_qpos_adr(m, desc, ["ring"])
        self.ring_dadr = joint_dof_adr(m, desc, ["ring"])
        self.act = np.array([m.actuator(n).id for f in self.fingers for n in desc.finger(f).joint_names])
        self.ring_act = np.array([m.actuator(n).id for n in desc.finger("ring").joint_names])
        self.tau_limit = float(m.actuator_ctrlrange[0, 1])
        self.pen_body = m.body("pen").id
        self.pen_geom = m.geom("pen_body").id
        self.pen_tip_geom = m.geom("pen_tip_geom").id
        self.paper_geom = m.geom("paper").id
        self.internal_geom = m.geom("internal_link").id
        self.pen_tip_site = m.site("pen_tip").id
        self.pen_qadr = int(m.jnt_qposadr[m.joint("pen_free").id])
        self.pen_dadr = int(m.jnt_dofadr[m.joint("pen_free").id])
        self.distal_body = np.array([m.body(f"{f}_link4").id for f in self.fingers])
        self.tip_site = np.array([m.site(f"{f}_tip_site").id for f in self.fingers])
        # geom -> finger index (-1: not a fingertip-distal geom)
        self.geom_finger = np.full(m.ngeom, -1, dtype=int)
        for i, b in enumerate(self.distal_body):
            self.geom_finger[m.geom_bodyid == b] = i
        self.tip_radius = float(desc.tip_radius)
        self.pen_radius = float(reg.pen_radius)


def initial_grasp(reg: dict, grasp: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Contact points (3, 3) and a joint-posture guess (3, 4) of the grasp: the grasp stage's
    optimum (``grasp['optimal']['contacts' | 'q']``) if given, else the registration's
    nominal contacts and posture."""
    if grasp is not None and "optimal" in grasp:
        opt = grasp["optimal"]
        return np.asarray(opt["contacts"], float).reshape(3, 3), np.asarray(opt["q"], float).reshape(3, 4)
    return (np.asarray(reg.nominal_contacts, float).reshape(3, 3),
            np.asarray(reg.nominal_q, float).reshape(3, 4))


def _sphere_centres(contacts: np.ndarray, tip: np.ndarray, z: np.ndarray, r_tip: float) -> np.ndarray:
    """Fingertip-sphere centres touching the pen at ``contacts``: ``p_i + r_tip e_r``."""
    v = contacts - tip
    v = v - np.outer(v @ z, z)
    e_r = v / np.linalg.norm(v, axis=1, keepdims=True)
    return contacts + r_tip * e_r


# --------------------------------------------------------------------------------------
# Controller (the object mode's, when available)
# --------------------------------------------------------------------------------------
def _make_controller(reg: dict, cfg, contacts_reg, rich: bool):
    """The object mode's per-step controller (:class:`rich_ocp.controller.Controller`:
    desired wrench with object-level feedback, RICH reduction, per-step LP), fed with the
    actual fingertip contact points of each step (its ``c_local`` is set per step)."""
    from rich_ocp.controller import Controller

    return Controller.from_registration(reg, contacts_reg, cfg, rich_on=rich,
                                        lp=getattr(getattr(cfg, "sim", None), "lp", "direct"))


# --------------------------------------------------------------------------------------
# Run
# --------------------------------------------------------------------------------------
def csv_columns() -> list[str]:
    """Object mode's columns (``rich_ocp.sim.csv_columns``) plus hand mode's extras."""
    from rich_ocp.sim import csv_columns as object_columns

    return object_columns() + ["slip1", "slip2", "slip3", "drift1", "drift2", "drift3", "n_contacts",
                               "link_force"]


@dataclass
class HandRun:
    """Result of :func:`simulate_hand`: per-step table, summary and qpos snapshots."""

    rows: Any                      # pandas DataFrame with :func:`csv_columns`
    summary: dict
    frames_t: np.ndarray           # (K,) snapshot times [s] (plan time)
    frames_qpos: np.ndarray        # (K, nq)
    scene: HandScene = field(repr=False, default=None)


class _ContactReader:
    """Vectorised reading of the pen's contacts after a MuJoCo step (no per-contact Python
    loop for elliptic cones): per writing finger the force-weighted contact point on the pen
    (all geoms of the distal body), the measured force on the pen, the relative sliding
    velocity (fingertip material point minus pen material point at the contact, tangential
    part, world frame), the palm (internal-link) force on the pen and the largest force on
    any other hand geom ("link contact": distal capsule, proximal links, palm box)."""

    def __init__(self, sc: HandScene):
        import mujoco

        m = sc.model
        self.mj, self.m, self.sc = mujoco, m, sc
        self.elliptic = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        self.pen = sc.pen_geom
        self.role = np.full(m.ngeom, -1, dtype=int)     # 0..2 finger (distal body), 3 palm, 4 link
        hand_bodies = {m.geom_bodyid[g] for g in range(m.ngeom)
                       if m.geom_bodyid[g] not in (0, sc.pen_body)}
        for g in range(m.ngeom):
            if m.geom_bodyid[g] in hand_bodies:
                self.role[g] = 4
        for i, b in enumerate(sc.distal_body):
            self.role[m.geom_bodyid == b] = i
        self.role[sc.internal_geom] = 3
        self.tip_geom = np.array([m.geom(f"{f}_tip").id for f in sc.fingers])
        self.is_tip = np.zeros(m.ngeom, bool)
        self.is_tip[self.tip_geom] = True
        self.rootid = m.body_rootid.copy()
        self.bodyid = m.geom_bodyid.copy()
        self._fc = np.zeros(6)
        self._ar3 = np.arange(3)
        self.palm_force = [0.0, 0.0, 0.0]
        self.paper = int(sc.paper_geom)
        self.paper_fn = 0.0               # normal force of the paper on the pen tip [N] (> 0: touching)
        self.role_l = self.role.tolist()
        self.is_tip_l = self.is_tip.tolist()
        self.bodyid_l = self.bodyid.tolist()
        self.rootid_l = self.rootid.tolist()
        self.pen_body = int(sc.pen_body)
        self.pen_root = int(self.rootid[sc.pen_body])

    def read(self, d, x, Rm, last_cont_pen):
        """-> pts (3,3), fm (3,3), have (3,) bool, palm (3,), v_slide (3,3), link_N.

        Plain Python over the few pen contacts: faster than numpy on arrays this small."""
        pts = [[0.0, 0.0, 0.0] for _ in range(3)]
        vs = [[0.0, 0.0, 0.0] for _ in range(3)]
        fm = [[0.0, 0.0, 0.0] for _ in range(3)]
        wsum = [0.0, 0.0, 0.0]
        palm = [0.0, 0.0, 0.0]
        paper_fn = 0.0
        paper = self.paper
        link_n = 0.0
        nc = d.ncon
        if nc:
            con = d.contact
            geom = con.geom.tolist()
            adr = con.efc_address.tolist()
            pen, role, is_tip, bodyid, rootid = self.pen, self.role_l, self.is_tip_l, self.bodyid_l, self.rootid_l
            efc = d.efc_force
            cvel, sub = d.cvel, d.subtree_com
            frames = pos_all = dims = None
            vp = None
            for c in range(nc):
                g1, g2 = geom[c]
                if g2 == pen:
                    other, sgn = g1, 1.0
                elif g1 == pen:
                    other, sgn = g2, -1.0
                else:
                    if (g1 == paper or g2 == paper) and adr[c] >= 0:
                        paper_fn += float(efc[adr[c]]) if self.elliptic else 1.0
                    continue
                ro = role[other]
                a = adr[c]
                if ro < 0 or a < 0:
                    continue
                if frames is None:
                    frames, pos_all, dims = con.frame.tolist(), con.pos.tolist(), con.dim.tolist()
                fr = frames[c]
                if self.elliptic:
                    fn = float(efc[a])
                    if dims[c] >= 3:
                        f1, f2 = float(efc[a + 1]), float(efc[a + 2])
                    else:
                        f1 = f2 = 0.0
                else:
                    self.mj.mj_contactForce(self.m, d, c, self._fc)
                    fn, f1, f2 = float(self._fc[0]), float(self._fc[1]), float(self._fc[2])
                # force on geom2 in world coordinates (frame rows: normal, tangent 1, tangent 2)
                s = sgn
                fpx = s * (fr[0] * fn + fr[3] * f1 + fr[6] * f2)
                fpy = s * (fr[1] * fn + fr[4] * f1 + fr[7] * f2)
                fpz = s * (fr[2] * fn + fr[5] * f1 + fr[8] * f2)
                if ro == 3:
                    palm[0] += fpx
                    palm[1] += fpy
                    palm[2] += fpz
                    continue
                if ro == 4 or not is_tip[other]:
                    if fn > link_n:
                        link_n = fn
                    if ro == 4:
                        continue
                px, py, pz = pos_all[c]
                # sliding velocity: the hand's material point minus the pen's at the contact
                bh = bodyid[other]
                w0, w1, w2, u0, u1, u2 = cvel[bh].tolist()
                o0, o1, o2 = sub[rootid[bh]].tolist()
                rx, ry, rz = px - o0, py - o1, pz - o2
                vx = u0 + w1 * rz - w2 * ry
                vy = u1 + w2 * rx - w0 * rz
                vz = u2 + w0 * ry - w1 * rx
                if vp is None:
                    vp = cvel[self.pen_body].tolist() + sub[self.pen_root].tolist()
                P0, P1, P2, U0, U1, U2, Q0, Q1, Q2 = vp
                rx, ry, rz = px - Q0, py - Q1, pz - Q2
                vx -= U0 + P1 * rz - P2 * ry
                vy -= U1 + P2 * rx - P0 * rz
                vz -= U2 + P0 * ry - P1 * rx
                vn = vx * fr[0] + vy * fr[1] + vz * fr[2]
                vx, vy, vz = vx - vn * fr[0], vy - vn * fr[1], vz - vn * fr[2]
                w = fn if fn > 1e-9 else 1e-9
                p_i, v_i, f_i = pts[ro], vs[ro], fm[ro]
                p_i[0] += w * px
                p_i[1] += w * py
                p_i[2] += w * pz
                v_i[0] += w * vx
                v_i[1] += w * vy
                v_i[2] += w * vz
                f_i[0] += fpx
                f_i[1] += fpy
                f_i[2] += fpz
                wsum[ro] += w
        have = np.array([w > 0 for w in wsum])
        self.paper_fn = paper_fn
        self.palm_force = palm
        P = np.array(pts)
        V = np.array(vs)
        for i in range(3):
            if wsum[i] > 0:
                P[i] /= wsum[i]
                V[i] /= wsum[i]
                last_cont_pen[i] = (P[i] - x) @ Rm
            else:
                P[i] = x + Rm @ last_cont_pen[i]
        return P, np.array(fm), have, np.array(palm), V, link_n


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs ~40 µs on tiny arrays)."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]


_I1, _I2 = [1, 2, 0], [2, 0, 1]


def _cross1(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~40 µs)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _palm_push_torque(tau_pd: np.ndarray, J: np.ndarray, pts: np.ndarray, x: np.ndarray, tip: np.ndarray,
                      p_r: np.ndarray, x_o: np.ndarray) -> np.ndarray:
    """The part (12,) of the joint-PD torques ``tau_pd`` that pushes the pen onto or off the
    palm. The PD's fingertip forces ``f_pd,i = (J_i J_iᵀ)⁻¹ J_i τ_pd,i`` (``J`` (3, 3, 4) the
    Jacobians of the contact points ``pts``; the joints' remaining torque rotates the distal
    link about its contact point and exerts no force there) give a wrench on the pen whose
    generalised force ``Q`` on the palm-gap motion — the rotation about the tip that moves
    the pen's point at ``p_r`` along ``x_o`` — is removed: the returned torques are
    ``J_iᵀ Δf_i`` with ``Δf = (Q / a) G_f⁺ w_r`` (least-norm finger forces of ``w_r``, a unit
    force at ``p_r`` along ``x_o``, whose own generalised force is ``a``). Subtracting them
    leaves the push onto the palm to the LP's forces (RICH's ``ξ*`` and the rest of
    ``w̃_d``), as in object mode, while the PD keeps every other direction of the pen."""
    JJ = J @ J.transpose(0, 2, 1)
    JJ[:, 0, 0] += 1e-9
    JJ[:, 1, 1] += 1e-9
    JJ[:, 2, 2] += 1e-9
    f_pd = np.linalg.solve(JJ, J @ tau_pd.reshape(3, 4, 1))[:, :, 0]          # (3, 3)
    u = p_r - tip
    om = _cross1(u, x_o) / float(u @ u)                                     # rotation about the tip
    r = pts - x
    v_com = _cross1(om, x - tip)
    Q = float(f_pd.sum(axis=0) @ v_com + _cross(r, f_pd).sum(axis=0) @ om)
    m_r = _cross1(p_r - x, x_o)
    a = float(x_o @ v_com + m_r @ om)
    # G_f G_fᵀ = [[3 I, -[s]x], [[s]x, Σ (|r_i|² I - r_i r_iᵀ)]], s = Σ r_i
    sx, sy, sz = r.sum(axis=0)
    A = np.zeros((6, 6))
    A[0, 0] = A[1, 1] = A[2, 2] = 3.0
    S = np.array([[0.0, -sz, sy], [sz, 0.0, -sx], [-sy, sx, 0.0]])
    A[:3, 3:] = -S
    A[3:, :3] = S
    A[3:, 3:] = (r * r).sum() * np.eye(3) - r.T @ r
    y = np.linalg.solve(A, np.concatenate((x_o, m_r)))
    df = (Q / a) * (y[:3] + _cross(np.broadcast_to(y[3:], r.shape), r))        # G_iᵀ y = y_F + y_M × r_i
    return (J.transpose(0, 2, 1) @ df.reshape(3, 3, 1))[:, :, 0].ravel()


def simulate_hand(desc: HandDescription, reg: dict, plan, cfg, *, rich: bool = True,
                  grasp: dict | None = None, hc: HandModeConfig = HandModeConfig(),
                  gravity_vec=None, progress: Callable[[float], None] | None = None,
                  zero_grip: bool = False) -> HandRun:
    """Simulate the hand writing ``plan`` (a :class:`rich_ocp.paths.PathPlan` sampled at
    ``hc.control_dt``). ``cfg`` provides ``friction`` (mu, c_max), ``paper`` (normal force,
    friction, gravity) and ``wrench``. ``zero_grip`` zeroes the LP's finger forces (a
    deliberate failure, for tests of the failure detection)."""
    import mujoco
    import pandas as pd

    if abs(plan.dt - hc.control_dt) > 1e-12:
        raise ValueError(f"sim_hand: plan dt {plan.dt} differs from control_dt {hc.control_dt}")
    n_paper = np.asarray(reg.paper_normal, float)
    n_paper = n_paper / np.linalg.norm(n_paper)
    if gravity_vec is None:
        gravity_vec = -float(cfg.paper.gravity) * n_paper
    mu = float(cfg.friction.mu)
    sc = HandScene(desc, reg, gravity_vec, mu, hc)
    m = sc.model
    d = mujoco.MjData(m)
    d_ik = mujoco.MjData(m)
    reader = _ContactReader(sc)

    # ---- initial state: the pen in the pose map's pose at the plan's first tip point (the
    # registered pose moved rigidly so that the tip is on the paper at the start point), the
    # fingers touching it at the grasp contacts carried along
    contacts_reg, q_guess = initial_grasp(reg, grasp)
    ctrl = _make_controller(reg, cfg, contacts_reg, rich)
    pm = ctrl.pm
    R_reg = pm.pen.R0
    com_reg = np.asarray(reg.pen_com, float)
    R_start, com_start = pm.pose(plan.pos[0])
    contacts0 = com_start + (contacts_reg - com_reg) @ (R_start @ R_reg.T).T
    tip0 = com_start - pm.pen.l_c * R_start[:, 2]
    centres0 = _sphere_centres(contacts0, tip0, R_start[:, 2], sc.tip_radius)
    q0 = np.zeros(12)
    for i, f in enumerate(sc.fingers):
        q, res = ik_tip(desc, f, centres0[i], q_guess[i])
        if res > 1e-5:
            raise ValueError(f"sim_hand: the grasp's {f} contact is out of reach at the start "
                             f"point (IK residual {res * 1e3:.2f} mm)")
        q0[4 * i:4 * i + 4] = q
    d.qpos[sc.qadr] = q0
    d.qpos[sc.ring_qadr] = np.asarray(hc.ring_q, float)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_start.reshape(-1))
    d.qpos[sc.pen_qadr:sc.pen_qadr + 3] = com_start
    d.qpos[sc.pen_qadr + 3:sc.pen_qadr + 7] = quat
    mujoco.mj_forward(m, d)
    d_ik.qpos[:] = d.qpos
    xpen, Rpen = d.xpos[sc.pen_body].copy(), d.xmat[sc.pen_body].reshape(3, 3).copy()
    # grasp points and sphere centres in the pen frame (the posture reference follows the pen)
    cont_pen = (contacts0 - xpen) @ Rpen
    cent_pen = (centres0 - xpen) @ Rpen
    last_cont_pen = cont_pen.copy()
    alpha_g = 1.0 - math.exp(-2 * math.pi * hc.follow_grasp_hz * hc.control_dt) if hc.follow_grasp_hz > 0 else 0.0

    n_sub = int(round(hc.control_dt / hc.physics_dt))
    dt = hc.control_dt
    lo = np.array([desc.finger(f).limits[:, 0] for f in sc.fingers]).ravel()
    hi = np.array([desc.finger(f).limits[:, 1] for f in sc.fingers]).ravel()
    ring_q = np.asarray(hc.ring_q, float)
    q_ref = q0.copy()
    dq_ref = np.zeros(12)
    ddq_ref = np.zeros(12)
    alpha_f = 1.0 - math.exp(-2 * math.pi * hc.ref_filter_hz * dt)
    jacp = np.zeros((3, m.nv))
    Jik = np.zeros((3, 3, 4))
    Jc = np.zeros((3, 3, 4))
    eye3 = 1e-6 * np.eye(3)
    rhs = np.zeros((3, 3, 5))
    acc_v, Macc, qfrc = np.zeros(m.nv), np.zeros(m.nv), np.zeros(m.nv)
    qadr, dadr = sc.qadr, sc.dadr
    dsl = [slice(int(sc.dadr[4 * i]), int(sc.dadr[4 * i]) + 4) for i in range(3)]
    assert all(np.array_equal(np.arange(s.start, s.stop), sc.dadr[4 * i:4 * i + 4]) for i, s in enumerate(dsl))
    kp, kd, null_gain, inv_dt = float(hc.kp), float(hc.kd), float(hc.null_gain), 1.0 / hc.control_dt
    model_friction = hc.paper_friction == "model"
    palm_free = bool(hc.palm_free)
    damp_ff = float(hc.damping)        # the joints' own damping, compensated at the reference velocity
    c0_f, cv_f, eps_f = float(cfg.paper.c0), float(cfg.paper.cv), float(cfg.paper.eps_v)
    tip_site = [int(s) for s in sc.tip_site]
    distal = [int(b) for b in sc.distal_body]
    l_c = pm.pen.l_c
    n_settle = int(round(hc.settle_s / dt))
    n_ramp = max(1, int(round(hc.grip_ramp_s / dt)))
    N = len(plan.t)
    cols = csv_columns()
    ci = {c: j for j, c in enumerate(cols)}
    out = np.full((N, len(cols)), np.nan)
    status_col = np.empty(N, dtype=object)
    rich_act = np.zeros(N, dtype=bool)
    ctrl_us = np.zeros(N)
    rec_every = max(1, int(round(1.0 / (hc.record_hz * dt)))) if hc.record_hz > 0 else 0
    frames_t, frames_q = [], []
    status, reason = "ok", ""
    n_clipped = 0
    lost_steps = 0
    lost_max = int(round(hc.lost_contact_s / dt))
    drift_ref = None
    slide = np.zeros((3, 3))          # net sliding displacement of each fingertip on the pen (pen frame)
    counts = {"optimal": 0, "relaxed": 0, "fallback": 0, "failed": 0}
    max_slip = max_drift = 0.0
    link_steps, link_max = 0, 0.0
    tsplit = np.zeros(5)              # contacts, controller, IK + torques, physics, log + checks
    pc = time.thread_time               # CPU time of this thread: robust to other load on a shared machine
    t_wall0, t_cpu0 = time.perf_counter(), time.process_time()
    k_done = 0
    tau_lim = sc.tau_limit
    warn_badqacc = mujoco.mjtWarning.mjWARN_BADQACC
    k = 0
    k_total = n_settle + N
    for k in range(k_total):
        t0 = pc()
        writing = k >= n_settle
        kp_ = k - n_settle
        if writing:
            p_des, v_des, a_des, pen_down = plan.pos[kp_], plan.vel[kp_], plan.acc[kp_], bool(plan.pen_down[kp_])
        else:
            p_des, v_des, a_des, pen_down = plan.pos[0], _Z3, _Z3, bool(plan.pen_down[0])
        x = d.xpos[sc.pen_body].copy()
        Rm = d.xmat[sc.pen_body].reshape(3, 3).copy()
        tip_now = d.site_xpos[sc.pen_tip_site]
        v_o = d.qvel[sc.pen_dadr:sc.pen_dadr + 3].copy()
        omega = Rm @ d.qvel[sc.pen_dadr + 3:sc.pen_dadr + 6]    # free joint: local angular velocity
        pts, fm, have, palm, vsl, link_n = reader.read(d, x, Rm, last_cont_pen)
        t1 = pc()
        ctrl.c_local = (pts - x) @ Rm
        sr = ctrl.step(plan.t[kp_] if writing else 0.0, p_des, v_des, a_des, pen_down, x, Rm, v_o, omega)
        t2 = pc()
        if writing:
            ctrl_us[kp_] = (t2 - t1) * 1e6
        ramp = min(1.0, (k + 1) / n_ramp)
        f = sr.f.reshape(3, 3) * (0.0 if zero_grip else ramp)
        # ---- posture reference: the sphere centres carried with the *desired* pen pose (pose
        # map at the desired tip; following the actual pose instead leaves the pen-finger system
        # without stiffness and the squeeze runs away): one damped least-squares step from the
        # previous reference, plus a pull towards the grasp posture in the finger's null space
        R_des = sr.tip_des_pose_R
        c_des = p_des + l_c * R_des[:, 2]
        if alpha_g > 0 and writing:
            # the fingertip-sphere centres where they are on the pen (rolling, penetration,
            # creep), low-passed: the posture holds the *current* grasp at the desired pose
            cent_act = (d.site_xpos[sc.tip_site] - x) @ Rm
            cent_pen += alpha_g * have[:, None] * (cent_act - cent_pen)
        targets = c_des + cent_pen @ R_des.T
        d_ik.qpos[sc.qadr] = q_ref
        mujoco.mj_kinematics(m, d_ik)
        mujoco.mj_comPos(m, d_ik)
        for i in range(3):
            mujoco.mj_jacSite(m, d_ik, jacp, None, tip_site[i])
            Jik[i] = jacp[:, dsl[i]]
        rhs[:, :, 0] = targets - d_ik.site_xpos[sc.tip_site]
        rhs[:, :, 1:] = Jik
        X = np.linalg.solve(Jik @ Jik.transpose(0, 2, 1) + eye3, rhs)   # (J Jᵀ + λI)⁻¹ [e | J]
        JtX = Jik.transpose(0, 2, 1) @ X                               # [J⁺e | J⁺J]
        dq = JtX[:, :, 0]
        if null_gain > 0:
            u = (null_gain * (q0 - q_ref)).reshape(3, 4, 1)
            dq += (u - JtX[:, :, 1:] @ u)[:, :, 0]                       # (I − J⁺J) u
        q_new = np.minimum(np.maximum(q_ref + dq.ravel(), lo), hi)
        dq_new = (q_new - q_ref) * inv_dt
        dq_f = dq_ref + alpha_f * (dq_new - dq_ref)
        ddq_ref += alpha_f * ((dq_f - dq_ref) * inv_dt - ddq_ref)
        dq_ref, q_ref = dq_f, q_new
        # ---- torques: J_cᵀ f at the actual contact points + bias + M q̈_ref + PD
        acc_v[dadr] = ddq_ref
        mujoco.mj_mulM(m, d, Macc, acc_v)
        qfrc[:] = d.qfrc_bias
        qfrc += Macc
        for i in range(3):
            mujoco.mj_applyFT(m, d, f[i], _Z3, pts[i], distal[i], qfrc)
        tau_pd = kp * (q_ref - d.qpos[qadr]) + kd * (dq_ref - d.qvel[dadr])
        if palm_free and sr.rich_active:
            for i in range(3):                     # Jacobians of the contact points (the PD's forces act there)
                mujoco.mj_jac(m, d, jacp, None, pts[i], distal[i])
                Jc[i] = jacp[:, dsl[i]]
            tau_pd = tau_pd - _palm_push_torque(tau_pd, Jc, pts, x, tip_now, sr.p_r, sr.x_o)
        tau = qfrc[dadr] + tau_pd + damp_ff * dq_ref
        tau_c = np.minimum(np.maximum(tau, -tau_lim), tau_lim)
        if writing and (tau_c != tau).any():
            n_clipped += 1
        d.ctrl[sc.act] = tau_c
        d.ctrl[sc.ring_act] = (d.qfrc_bias[sc.ring_dadr] + kp * (ring_q - d.qpos[sc.ring_qadr])
                               - kd * d.qvel[sc.ring_dadr])
        t3 = pc()
        # ---- slip: net sliding of each fingertip on the pen since the end of settling (pen frame)
        tip = d.site_xpos[sc.pen_tip_site].copy()
        if model_friction:
            # eq. (17)'s tangential friction at the tip while it touches the (frictionless) paper,
            # with the actual tip velocity, as in object mode
            if reader.paper_fn > 0.0:
                r_oe = tip - x
                vt = v_o + _cross(omega[None], r_oe[None])[0]
                vt = vt - float(vt @ n_paper) * n_paper
                ft = -(c0_f / math.sqrt(float(vt @ vt) + eps_f * eps_f) + cv_f) * vt
                d.xfrc_applied[sc.pen_body, :3] = ft
                d.xfrc_applied[sc.pen_body, 3:] = _cross(r_oe[None], ft[None])[0]
            else:
                d.xfrc_applied[sc.pen_body] = 0.0
        if drift_ref is not None:
            slide += (vsl @ Rm) * (dt * have[:, None])
            slip = np.sqrt((slide * slide).sum(axis=1)) * 1e3
            dr = ctrl.c_local - drift_ref
            drift = np.sqrt((dr * dr).sum(axis=1)) * 1e3
        else:
            slip = drift = _Z3
        # ---- log (state at the start of the step, commands of this step)
        if writing:
            o = out[kp_]
            o[0] = plan.t[kp_]
            o[1:4] = p_des
            o[4:7] = tip
            o[7] = pen_down
            o[8:17] = pts.ravel()
            o[17:20] = x
            o[20:26] = sr.w_d
            o[26] = sr.xi_pred
            o[27] = -(sr.x_o @ palm)
            o[28:37] = f.ravel()
            o[37:40] = np.sqrt((f * f).sum(axis=1))
            o[40:49] = fm.ravel()
            o[49:52] = np.sqrt((fm * fm).sum(axis=1))
            o[52] = sr.d
            o[54:66] = tau_c
            o[66:69] = slip
            o[69:72] = drift
            o[72] = have.sum()
            o[73] = link_n
            status_col[kp_] = sr.lp_status
            counts[sr.lp_status] = counts.get(sr.lp_status, 0) + 1
            rich_act[kp_] = sr.rich_active
            if rec_every and kp_ % rec_every == 0:
                frames_t.append(plan.t[kp_])
                frames_q.append(d.qpos.copy())
            if slip.max() > max_slip:
                max_slip = float(slip.max())
            if drift.max() > max_drift:
                max_drift = float(drift.max())
            if link_n > hc.link_contact_N:
                link_steps += 1
            if link_n > link_max:
                link_max = link_n
            k_done = kp_ + 1
        # ---- failure detection
        err_mm = math.sqrt(float(((tip - p_des) ** 2).sum())) * 1e3
        lost_steps = lost_steps + 1 if have.sum() < 2 else 0
        if not (np.isfinite(d.qpos).all() and np.isfinite(tau).all()):
            status, reason = "unstable", "non-finite state or torque"
        elif d.warning[warn_badqacc].number > 0:
            status, reason = "unstable", "MuJoCo reported an unstable acceleration (bad qacc)"
        elif err_mm > hc.drop_mm:
            status, reason = "dropped", f"tip error {err_mm:.1f} mm > drop_mm {hc.drop_mm:g}"
        elif lost_steps > lost_max:
            status, reason = "dropped", f"fewer than 2 fingertips on the pen for > {hc.lost_contact_s:g} s"
        elif writing and slip.max() > hc.slip_mm:
            status, reason = ("slip", f"fingertip {int(np.argmax(slip)) + 1} slid {slip.max():.1f} mm "
                                      f"on the pen > slip_mm {hc.slip_mm:g}")
        t4 = pc()
        tsplit[0] += t1 - t0
        tsplit[1] += t2 - t1
        tsplit[2] += t3 - t2
        tsplit[4] += t4 - t3
        if status != "ok":
            t_fail = (kp_ * dt) if writing else -(n_settle - k) * dt
            reason = f"{reason} at t = {t_fail:.3f} s"
            break
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        tsplit[3] += pc() - t4
        if k == n_settle - 1 or (n_settle == 0 and k == 0 and drift_ref is None):
            xs, Rs = d.xpos[sc.pen_body].copy(), d.xmat[sc.pen_body].reshape(3, 3).copy()
            reader.read(d, xs, Rs, last_cont_pen)
            drift_ref = last_cont_pen.copy()
        if progress is not None and writing and kp_ % 200 == 0:
            progress(kp_ / max(1, N - 1))
    wall = time.perf_counter() - t_wall0
    cpu = time.process_time() - t_cpu0
    df = pd.DataFrame(out[:k_done], columns=cols)
    df["lp_status"] = status_col[:k_done]
    n_steps = k + 1
    n_settle_done = min(n_steps, n_settle)
    sim_time = (k_done + n_settle_done) * dt
    summary = _summary(df, plan, status, reason, wall, cpu, sim_time, n_settle_done, dt, counts, n_clipped,
                       max_slip, rich, rich_act[:k_done], ctrl_us[:k_done], grasp is not None and "optimal" in grasp)
    summary.update(_contact_fidelity(df, rich_act[:k_done], reg, n_paper, hc))
    summary.update({
        "max_contact_drift_mm": float(max_drift),
        "link_contact_steps": int(link_steps),
        "link_contact_max_N": float(link_max),
        "time_split_us": {name: float(v / max(1, n_steps) * 1e6) for name, v in
                          zip(("contacts", "controller", "ik_torques", "physics", "log_checks"), tsplit)},
    })
    return HandRun(df, summary, np.asarray(frames_t), np.asarray(frames_q), sc)


_Z3 = np.zeros(3)


def _contact_fidelity(df, rich_active, reg: dict, n_paper: np.ndarray, hc: HandModeConfig) -> dict:
    """Whether hand mode keeps the contacts the paper's model assumes: the tip on the paper
    while the pen is down and the pen on the palm while RICH is active.

    ``paper_contact_fraction``: pen-down steps whose tip height ``(tip − paper_origin)·n``
    over the writing plane of the registration is within ±``paper_height_tol_mm``;
    ``palm_contact_fraction``: RICH-active steps (``x_oᵀ U w_d > 0``, also in the norich
    variant) with a measured palm force ``xi_meas`` > ``palm_contact_N`` (NaN without such
    steps); plus the pen-down tip heights' median, 5th/95th percentiles and largest magnitude."""
    out: dict[str, Any] = {}
    down = df["pen_down"].to_numpy() > 0.5
    origin = np.asarray(reg.paper_origin, float)
    h = (df[["tip_x", "tip_y", "tip_z"]].to_numpy() - origin) @ n_paper * 1e3
    hd = h[down]
    out["paper_contact_fraction"] = float(np.mean(np.abs(hd) <= hc.paper_height_tol_mm)) if hd.size else float("nan")
    for key, val in (("tip_height_median_mm", np.median), ("tip_height_p05_mm", lambda a: np.percentile(a, 5)),
                     ("tip_height_p95_mm", lambda a: np.percentile(a, 95)),
                     ("tip_height_max_abs_mm", lambda a: np.max(np.abs(a)))):
        out[key] = float(val(hd)) if hd.size else float("nan")
    ra = np.asarray(rich_active, bool)
    xm = df["xi_meas"].to_numpy()
    out["palm_contact_fraction"] = float(np.mean(xm[ra] > hc.palm_contact_N)) if ra.any() else float("nan")
    out["palm_contact_fraction_all"] = float(np.mean(xm > hc.palm_contact_N)) if len(xm) else float("nan")
    return out


def _summary(df, plan, status, reason, wall, cpu, sim_time, n_settle_done, dt, counts, n_clipped, max_slip,
             rich, rich_active, ctrl_us, grasp_used: bool) -> dict:
    """The object mode's run statistics (:func:`rich_ocp.sim.summarize`, docs/data.md) and
    keys, plus hand mode's own (slip, contact drift, link contacts, clipping, measured forces)."""
    from rich_ocp.sim import summarize

    out = summarize(df.assign(pen_down=df["pen_down"].to_numpy() > 0.5), rich_active, ctrl_us)
    fmtot = df[["fm1", "fm2", "fm3"]].sum(axis=1).to_numpy() if len(df) else np.zeros(0)
    out.update({
        "status": status, "status_code": STATUS_CODES[status], "failure_reason": reason,
        "mode": "hand", "variant": "rich" if rich else "norich", "path": plan.name,
        "completed": bool(status == "ok" and len(df) == len(plan.t)),
        "steps_planned": int(len(plan.t)), "steps_done": int(len(df)),
        "plan_duration_s": float(plan.duration), "settle_s": float(n_settle_done * dt),
        "wall_time_s": float(wall), "cpu_time_s": float(cpu), "simulated_time_s": float(sim_time),
        "real_time_factor": float(sim_time / wall) if wall > 0 else float("nan"),
        "real_time_factor_cpu": float(sim_time / cpu) if cpu > 0 else float("nan"),
        "slip_events": int(status == "slip"), "drop_events": int(status == "dropped"),
        "max_slip_mm": float(max_slip),
        "mean_total_measured_force_N": float(fmtot.mean()) if len(fmtot) else float("nan"),
        "lp_status_counts_writing": {k: int(v) for k, v in counts.items()},
        "torque_clipped_steps": int(n_clipped),
        "contacts_source": "grasp optimum" if grasp_used else "registration nominal",
    })
    return out


def config_from(cfg, **overrides) -> HandModeConfig:
    """:class:`HandModeConfig` from a :class:`rich_ocp.config.Config`: the physics/control
    steps of its ``sim`` block (``physics_dt``, ``control_hz``) and every field of its
    ``sim.hand`` block (same names), then ``overrides``."""
    from dataclasses import fields

    kw: dict[str, Any] = {}
    sim = getattr(cfg, "sim", None)
    if sim is not None:
        kw["physics_dt"] = float(sim.physics_dt)
        kw["control_dt"] = 1.0 / float(sim.control_hz)
        for name in ("palm_friction", "paper_friction"):
            if hasattr(sim, name):
                kw[name] = getattr(sim, name)
        hand = getattr(sim, "hand", None)
        if hand is not None:
            for f in fields(HandModeConfig):
                if hasattr(hand, f.name):
                    kw[f.name] = getattr(hand, f.name)
    kw.update(overrides)
    return HandModeConfig(**kw)


def run_hand(desc, reg, plan, cfg, *, rich: bool = True, grasp: dict | None = None,
             hc: HandModeConfig | None = None, **kw) -> HandRun:
    """Entry point for ``rich-ocp simulate --mode hand`` (see :func:`simulate_hand`)."""
    return simulate_hand(desc, reg, plan, cfg, rich=rich, grasp=grasp,
                         hc=hc if hc is not None else config_from(cfg), **kw)
