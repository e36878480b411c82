"""One scene builder for every mode: the MuJoCo model (MjSpec, from ``rich_ocp.model.hand.build_spec``)
of the registered pen, the palm's internal link, the paper and, in hand mode, the hand, with
the contact parameters of the mode and the sensors the per-step laws read.

Contacts made consistent with the model the controller uses (both modes):

* palm: the internal link is frictionless by default (``sim.palm_friction: false``), because
  RICH models the palm's force as a pure normal reaction ``−ξ x_o``; the palm *box* does not
  collide (the registered pen passes ~2 mm through its corner next to the internal link — a
  modelling artefact of the box; the palm's contact is the internal link, as in the paper);
* paper: ``sim.paper_friction: model`` (default) makes the MuJoCo paper contact frictionless
  (it supplies the normal force); eq. (17)'s tangential friction is applied at the tip by the
  mode's law while the tip touches (:mod:`rich_ocp.sim.env`); ``mujoco`` keeps MuJoCo's
  Coulomb friction instead;
* stiff pen contacts (``solref`` time constant ``sim.contact_timeconst`` / ``sim.hand.*``);
* ``palm=False`` removes the palm contact (the internal link collides with nothing; its sensor
  reads zero): the grip of the fingertips alone (:mod:`rich_ocp.study.hypothesis`).

Object mode: the fingers do not collide (and, unless ``sim.object_hand``, are removed: palm,
pen and paper only); elliptic cones, ``impratio`` 10. Hand mode: every hand geom collides with
the pen; ``sim.hand`` sets the cone, ``impratio`` (friction creep ~ 1/impratio, see the
config's doc), ``noslip_iterations``, the joints' armature and damping; the palm and paper
contacts are explicit pairs with ``condim`` 1 (MuJoCo combines two geoms' condim by max and
the pen needs friction for the fingertips).

Sensors (``Scene.sensor(name)`` -> (address, dim) in ``sensordata``, ``Scene.read(sensordata,
name, field)`` a sensor's entries by name: a contact sensor's fields are its ``data`` in
MuJoCo's order, :data:`CONTACT_FIELDS`; MuJoCo's contact sensors, ``data`` and ``reduce`` as
named; forces on the pen, world frame):

* both modes: ``palm`` (internal link on the pen body: net force), ``paper`` (paper on the pen's
  tip sphere: net force), ``pen_acc`` (the pen's centre-of-mass acceleration minus gravity,
  ``a − g``: MuJoCo's ``framelinacc`` of the pen's inertial frame);
* hand mode, per writing finger ``i``: ``tip{i}`` (distal body on the pen body: ``found``, net
  force, torque, force-weighted contact point — MuJoCo reports the origin there when the net
  force is zero), ``slip{i}`` (its largest-force contact: ``found``, position, normal, tangent,
  velocity of the pen relative to the finger in the contact frame),
  ``link_<geom>`` (each finger capsule on the pen body: ``found``, the largest contact force in
  the contact frame), ``pen_all`` (every contact on the pen body, with anything: net force),
  ``pen_pos``, ``pen_quat``, ``pen_linvel``, ``pen_angvel`` (the pen body
  frame), ``site_<finger>`` (fingertip sphere centres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rich_ocp.model.registration import Registration
from rich_ocp.sim.schema import FREE_QPOS, FREE_QVEL, Layout, LayoutError, LayoutView

__all__ = ["Scene", "build_scene", "contact_sensor", "sensor_layout", "CONTACT_DATA", "CONTACT_FIELDS", "SOLIMP"]

SOLIMP = (0.95, 0.99, 0.0005, 0.5, 2.0)
CONTACT_DATA = {"found": 1, "force": 2, "torque": 4, "dist": 8, "pos": 16, "normal": 32, "tangent": 64,
                "linvel": 128, "angvel": 256}
"""The bits of a contact sensor's ``data`` (``intprm[0]``)."""
CONTACT_FIELDS = {"found": (), "force": 3, "torque": 3, "dist": (), "pos": 3, "normal": 3, "tangent": 3,
                  "linvel": 3, "angvel": 3}
"""The entries of each ``data`` field of a contact sensor, in MuJoCo's order (that of the bits):
per contact, the fields that are on, one after the other."""
_REDUCE = {"none": 0, "mindist": 1, "maxforce": 2, "netforce": 3}


@dataclass
class Scene:
    """A compiled scene and its indices."""

    mode: str
    model: Any
    spec: Any
    fingers: tuple[str, ...]
    pen_body: int
    pen_qadr: int
    pen_dadr: int
    pen_geom: int
    pen_tip_geom: int
    pen_tip_site: int
    internal_geom: int
    paper_geom: int
    paper_origin: np.ndarray          # a point of the paper's surface
    paper_normal: np.ndarray          # unit, towards the pen
    tip_radius: float                 # the pen's tip sphere
    qadr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))       # 12 writing joints
    dadr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    ring_qadr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    ring_dadr: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    act: np.ndarray = field(default_factory=lambda: np.zeros(0, int))        # 12 writing actuators
    ring_act: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    tip_site: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    distal_body: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    tau_limit: float = 0.0
    link_sensors: tuple[str, ...] = ()
    sensors: dict = field(default_factory=dict)
    sensor_layouts: dict = field(default_factory=dict)

    def sensor(self, name: str) -> tuple[int, int]:
        """``(address, dim)`` of sensor ``name`` in ``sensordata``."""
        try:
            return self.sensors[name]
        except KeyError:
            raise LayoutError(f"scene ({self.mode} mode) has no sensor {name!r}; its sensors: "
                              f"{', '.join(self.sensors)}") from None

    def read(self, sensordata, name: str, field: str | None = None):
        """Sensor ``name``'s entries of ``sensordata`` (numpy or CasADi): all of them, or its
        field ``field`` (a contact sensor's ``data``, :data:`CONTACT_FIELDS`)."""
        adr, dim = self.sensor(name)
        if field is None:
            return sensordata[adr:adr + dim]
        return self.sensor_layouts[name].get(sensordata, field, offset=adr)

    def pen_qpos(self, qpos) -> LayoutView:
        """The pen's free joint in ``qpos`` by name (:data:`rich_ocp.sim.schema.FREE_QPOS`)."""
        return FREE_QPOS.view(qpos, self.pen_qadr)

    def pen_qvel(self, qvel) -> LayoutView:
        """The pen's free joint in ``qvel`` by name (:data:`rich_ocp.sim.schema.FREE_QVEL`)."""
        return FREE_QVEL.view(qvel, self.pen_dadr)


def sensor_layout(model, i: int) -> Layout:
    """The layout of sensor ``i``'s entries of ``sensordata``: a contact sensor's ``data`` fields
    (per contact, suffixed with the contact's number when there are several), else one field
    ``value``; raises :class:`rich_ocp.sim.schema.LayoutError` when it does not fill the sensor."""
    import mujoco

    name, dim = model.sensor(i).name, int(model.sensor_dim[i])
    if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_CONTACT:
        bits, _, num = (int(v) for v in model.sensor_intprm[i][:3])
        fields = [(f, CONTACT_FIELDS[f]) for f, bit in CONTACT_DATA.items() if bits & bit]
        lay = Layout(f"sensor {name}", fields if num == 1 else
                     [(f"{f}{j + 1}", shape) for j in range(num) for f, shape in fields])
    else:
        lay = Layout(f"sensor {name}", [("value", dim)])
    if lay.size != dim:
        raise LayoutError(f"sensor {name!r}: MuJoCo gives it {dim} entries, its layout {lay.size} "
                          f"({', '.join(lay.names)})")
    return lay


def contact_sensor(spec, name: str, obj: tuple[str, str] | None, target: tuple[str, str], data: str, reduce: str,
                   num: int = 1) -> None:
    """A contact sensor of the contacts between ``obj`` (None: anything) and ``target`` (each a
    ``(kind, name)``, kind ``body`` or ``geom``; MuJoCo's ``obj`` and ``ref``); its forces are those
    on ``target``; ``data``: the :data:`CONTACT_DATA` fields it reports, space-separated."""
    import mujoco

    kinds = {"body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM}
    s = spec.add_sensor()
    s.name = name
    s.type = mujoco.mjtSensor.mjSENS_CONTACT
    if obj is not None:
        obj_kind, obj_name = obj
        s.objtype, s.objname = kinds[obj_kind], obj_name
    target_kind, target_name = target
    s.reftype, s.refname = kinds[target_kind], target_name
    s.intprm = [sum(CONTACT_DATA[w] for w in data.split()), _REDUCE[reduce], num]


def _frame_sensor(spec, name: str, kind, objtype, objname: str) -> None:
    s = spec.add_sensor()
    s.name = name
    s.type = kind
    s.objtype, s.objname = objtype, objname


def build_scene(desc, reg: Registration, cfg, mode: str, palm: bool = True, plant=None) -> Scene:
    """The MuJoCo scene of ``mode`` (``object`` or ``hand``) for the registered pen; ``palm``
    false: the internal link does not collide with the pen (no palm contact; its sensor reads 0);
    ``plant`` (a :class:`rich_ocp.sim.plant.Plant`) makes the scene differ from the model of
    ``desc``, ``reg`` and ``cfg`` that the controllers keep (pen mass and radius, fingertip
    friction, fingertip geometry)."""
    import mujoco

    from rich_ocp.model.hand import (
        FINGER_NAMES,
        PaperPlacement,
        PenPlacement,
        SceneOptions,
        build_spec,
        joint_dof_adr,
        joint_qpos_adr,
        paper_surface_origin,
    )

    if mode not in ("object", "hand"):
        raise ValueError(f"scene mode {mode!r} is not one of: object, hand")
    s = cfg.sim
    hc = s.hand
    n = np.array(reg.paper_normal, float)
    n /= np.linalg.norm(n)
    z0 = np.array(reg.z_o, float)
    pen = PenPlacement(tip=tuple(reg.pen_tip), axis=tuple(z0), radius=float(reg.pen_radius),
                       length=float(reg.pen_length), mass=float(reg.pen_mass))
    origin = paper_surface_origin(reg.paper_origin, z0, n, pen.tip_radius)
    hand = mode == "hand"
    mu = float(cfg.friction.mu)
    if plant is not None:
        pen, mu = plant.pen(pen), plant.friction(mu)
    opts = SceneOptions(timestep=s.physics_dt, gravity=tuple(-cfg.paper.gravity * n),
                        cone=hc.cone if hand else "elliptic", impratio=hc.impratio if hand else 10.0,
                        finger_friction=mu, pen=pen,
                        paper=PaperPlacement(origin=tuple(origin), normal=tuple(n)))
    spec = build_spec(desc, opts)
    if plant is not None:
        plant.apply(spec, reg.fingers)
    timeconst = hc.contact_timeconst if hand else s.contact_timeconst
    dampratio = hc.contact_dampratio if hand else 1.0
    pen_contacts = {"internal_link", "pen_body", "pen_tip_geom", "paper"}
    for g in spec.geoms:
        finger_geom = g.name.split("_")[0] in FINGER_NAMES and g.name.endswith(("_tip", "_geom"))
        if g.name == "palm_box" or (finger_geom and not hand):
            g.contype, g.conaffinity = 0, 0
        if g.name in pen_contacts or (hand and finger_geom):
            g.solref = [timeconst, dampratio]
            g.solimp = list(SOLIMP)
    if hand:
        spec.option.noslip_iterations = int(hc.noslip_iterations)
        for j in spec.joints:
            if j.name != "pen_free":
                j.armature = hc.armature
                j.damping = [hc.damping, 0.0, 0.0]
        for name, other, frictional in (("internal_link", "pen_body", s.palm_friction),
                                        ("paper", "pen_tip_geom", s.paper_friction == "mujoco")):
            if name == "internal_link" and not palm:
                spec.geom(name).contype, spec.geom(name).conaffinity = 0, 0
                continue
            if frictional:
                continue
            g = spec.geom(name)
            g.contype, g.conaffinity = 0, 0
            pair = spec.add_pair()
            pair.name, pair.geomname1, pair.geomname2 = f"{name}_{other}", name, other
            pair.condim = 1
            pair.solref = [timeconst, dampratio]
            pair.solimp = list(SOLIMP)
    else:
        if s.object_hand:
            for b in spec.bodies:
                if b.name.split("_link")[0] in FINGER_NAMES:
                    b.gravcomp = 1.0                  # the (non-colliding) fingers do not sag
        else:                                         # pen, palm and paper only (faster)
            for a in list(spec.actuators):
                spec.delete(a)
            for f in FINGER_NAMES:
                spec.delete(spec.body(f"{f}_link1"))
        if not s.palm_friction:
            spec.geom("internal_link").condim = 1
            spec.geom("pen_body").condim = 1
        if s.paper_friction == "model":
            spec.geom("paper").condim = 1
            spec.geom("pen_tip_geom").condim = 1
        if not palm:
            spec.geom("internal_link").contype, spec.geom("internal_link").conaffinity = 0, 0
    # sensors
    contact_sensor(spec, "palm", ("geom", "internal_link"), ("geom", "pen_body"), "force", "netforce")
    contact_sensor(spec, "paper", ("geom", "paper"), ("geom", "pen_tip_geom"), "force", "netforce")
    # the pen's COM acceleration minus gravity (MuJoCo's, at the physics step of the contact sensors)
    _frame_sensor(spec, "pen_acc", mujoco.mjtSensor.mjSENS_FRAMELINACC, mujoco.mjtObj.mjOBJ_BODY, "pen")
    fingers = tuple(reg.fingers)
    links: list[str] = []
    if hand:
        # every contact on the pen body (its cylinder and its tip sphere) with anything
        contact_sensor(spec, "pen_all", None, ("body", "pen"), "force", "netforce")
        for i, f in enumerate(fingers):
            contact_sensor(spec, f"tip{i}", ("body", f"{f}_link4"), ("geom", "pen_body"),
                            "found force torque pos", "netforce")
            contact_sensor(spec, f"slip{i}", ("body", f"{f}_link4"), ("geom", "pen_body"),
                            "found pos normal tangent linvel", "maxforce")
        for f in FINGER_NAMES:
            for k in range(1, 5):
                gname = f"{f}_link{k}_geom"
                contact_sensor(spec, f"link_{gname}", ("geom", gname), ("geom", "pen_body"), "found force",
                                "maxforce")
                links.append(f"link_{gname}")
        T, O = mujoco.mjtSensor, mujoco.mjtObj
        _frame_sensor(spec, "pen_pos", T.mjSENS_FRAMEPOS, O.mjOBJ_XBODY, "pen")
        _frame_sensor(spec, "pen_quat", T.mjSENS_FRAMEQUAT, O.mjOBJ_XBODY, "pen")
        _frame_sensor(spec, "pen_linvel", T.mjSENS_FRAMELINVEL, O.mjOBJ_XBODY, "pen")
        _frame_sensor(spec, "pen_angvel", T.mjSENS_FRAMEANGVEL, O.mjOBJ_XBODY, "pen")
        for f in fingers:
            _frame_sensor(spec, f"site_{f}", T.mjSENS_FRAMEPOS, O.mjOBJ_SITE, f"{f}_tip_site")
    m = spec.compile()
    sensors = {m.sensor(i).name: (int(m.sensor_adr[i]), int(m.sensor_dim[i])) for i in range(m.nsensor)}
    layouts = {m.sensor(i).name: sensor_layout(m, i) for i in range(m.nsensor)}
    sc = Scene(
        mode=mode, model=m, spec=spec, fingers=fingers, pen_body=m.body("pen").id,
        pen_qadr=int(m.jnt_qposadr[m.joint("pen_free").id]), pen_dadr=int(m.jnt_dofadr[m.joint("pen_free").id]),
        pen_geom=m.geom("pen_body").id, pen_tip_geom=m.geom("pen_tip_geom").id, pen_tip_site=m.site("pen_tip").id,
        internal_geom=m.geom("internal_link").id, paper_geom=m.geom("paper").id,
        paper_origin=origin, paper_normal=n, tip_radius=pen.tip_radius, link_sensors=tuple(links),
        sensors=sensors, sensor_layouts=layouts)
    if hand or s.object_hand:
        sc.qadr = joint_qpos_adr(m, desc, fingers)
        sc.dadr = joint_dof_adr(m, desc, fingers)
    if hand:
        sc.ring_qadr = joint_qpos_adr(m, desc, ["ring"])
        sc.ring_dadr = joint_dof_adr(m, desc, ["ring"])
        sc.act = np.array([m.actuator(jn).id for f in fingers for jn in desc.finger(f).joint_names])
        sc.ring_act = np.array([m.actuator(jn).id for jn in desc.finger("ring").joint_names])
        sc.tip_site = np.array([m.site(f"{f}_tip_site").id for f in fingers])
        sc.distal_body = np.array([m.body(f"{f}_link4").id for f in fingers])
        sc.tau_limit = float(m.actuator_ctrlrange[0, 1])
    return sc
