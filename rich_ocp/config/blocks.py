"""The config blocks: one frozen dataclass per block of the configuration, and `Config`.

Every field is declared with `param(...)` or `sub(...)` (`rich_ocp/config/framework.py`);
the `writing` and `paths` blocks are generated from `rich_ocp.paths.WritingConfig` and
`PathSpec`. A block may define ``check(self) -> None`` for cross-field checks.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Literal

from rich_ocp.config.framework import FrozenMap, Scalar, block, build, param, sub, to_dict
from rich_ocp.core.errors import ConfigError

FINGERS = ("thumb", "index", "middle", "ring")
Finger = Literal["thumb", "index", "middle", "ring"]


# --------------------------------------------------------------------------------------
# The blocks
# --------------------------------------------------------------------------------------
@block
class HandConfig:
    """The hand model and the roles of its fingers."""

    description: Path = param(
        Path("configs/hand/rich_hand.yaml"),
        "hand description YAML (joint limits, link lengths); relative to the working "
        "directory (the repository root) or absolute; its existence is checked by the stage",
    )
    writing_fingers: tuple[Finger, ...] = param(
        ("thumb", "index", "middle"),
        "the three fingers whose fingertips hold the pen, in registration order",
        length=3,
        distinct=True,
    )
    internal_finger: Finger | None = param(
        None, "finger whose base link (knuckle) carries the internal (palm) contact; null: the hand "
        "description's internal_link.finger"
    )
    internal_normal_hint: tuple[float, ...] = param(
        (0.0, 1.0, 0.0),
        "approximate outward normal of the internal link at the contact (palm frame)",
        length=3,
        nonzero=True,
    )


@block
class PenConfig:
    """The pen: a uniform cylinder."""

    length: float = param(0.18, "pen length", unit="m", range="(0.02, 0.5]")
    radius: float = param(0.005, "pen radius", unit="m", range="(0.001, 0.03]")
    mass: float = param(0.02, "pen mass", unit="kg", range="(0, 1]")
    tip_offset: float = param(
        0.045,
        "distance of the pen tip beyond the workspace centre along the pen axis",
        unit="m",
        range="(0, 0.3]",
    )


@block
class PaperConfig:
    """The writing surface and its friction on the pen tip (eq. 17)."""

    normal: tuple[float, ...] | None = param(
        None,
        "paper normal pointing towards the pen, world (palm) frame; null: derived by the "
        "workspace stage from the registered pen, n = cos(tilt) z_o + sin(tilt) n_r (the paper "
        "under the pen on the side of the palm contact, as when a person writes)",
        length=3,
        nonzero=True,
    )
    tilt_deg: float = param(
        45.0,
        "angle between the pen axis and the paper normal when paper.normal is null",
        unit="deg",
        range="[0, 80]",
    )
    c0: float = param(0.05, "Coulomb friction of the paper on the tip", unit="N", range="[0, 10]")
    cv: float = param(0.5, "viscous friction of the paper on the tip", unit="N s/m", range="[0, 100]")
    normal_force: float = param(0.5, "desired normal force of the tip on the paper", unit="N", range="[0, 50]")
    eps_v: float = param(
        0.01, "regularisation of v/|v| in the friction law. The simulation applies the law once per control "
        "period: its slope at rest, c0/eps_v + cv, must stay below about m_tip/dt (the pen's effective mass at the "
        "tip over the control period), or the tip chatters where it comes to rest (corners) and the run depends "
        "on rounding; 0.001 m/s did (docs/conventions.md)", unit="m/s", range="(0, 1]"
    )
    gravity: float = param(
        9.81, "gravitational acceleration; gravity points along -normal", unit="m/s^2", range="[0, 20]"
    )


@block
class FrictionConfig:
    """Fingertip friction constraints (Appendix A)."""

    mu: float = param(1.0, "fingertip friction coefficient", range="(0, 5]")
    c_max: float = param(10.0, "maximum normal force per fingertip", unit="N", range="(0, 1000]")
    model: Literal["pyramid", "cone"] = param(
        "pyramid", "friction model: linearised pyramid (A.8, the paper's) or exact cone"
    )


@block
class WorkspaceConfig:
    """Common-workspace search (Sec. III-A, Fig. 4)."""

    step_deg: float = param(10.0, "joint-angle sampling step", unit="deg", range="(0.5, 90]")
    cell_mm: float = param(5.0, "edge of the voxel cells of the common workspace", unit="mm", range="(0.5, 50]")


def _identity(n: int) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(1.0 if i == j else 0.0 for j in range(n)) for i in range(n))


@block
class GraspConfig:
    """Grasp-quality search (Sec. III-B, Fig. 5): contact samples, collision filter, Q_g."""

    n_theta: int = param(8, "contact angles per finger about the pen axis, centred on the nominal angle", range="[1, 64]")
    n_axial: int = param(5, "axial contact positions per finger, centred on the nominal one", range="[1, 64]")
    span_deg: float = param(
        105.0, "total angular span of each finger's angles (first to last)", unit="deg", range="[0, 360)"
    )
    span_axial_mm: float = param(
        20.0, "total axial span of each finger's positions (first to last)", unit="mm", range="[0, 200]"
    )
    W_w: tuple[tuple[float, ...], ...] = param(
        _identity(6),
        "wrench weight of R_j (eq. 13): 6x6 symmetric positive semi-definite matrix, list of rows",
        length=6,
    )
    W_f: tuple[tuple[float, ...], ...] = param(
        _identity(3),
        "per-finger force weight of the min-norm QP and R_j: 3x3 symmetric positive definite matrix, list of rows",
        length=3,
    )
    rich: bool = param(
        True,
        "select the optimal configuration by Q_g with RICH (false: without); both are always computed",
    )
    filter: bool = param(
        True, "apply the collision filter; false evaluates every sample ((n_theta*n_axial)^3, 64,000 by default)"
    )
    processes: int = param(2, "worker processes for the grasp-quality QPs", range="[1, 64]")
    collision_margin_mm: float = param(
        1.0, "minimum clearance between finger links and the pen, and between fingers", unit="mm", range="[0, 20]"
    )
    ik_starts: int = param(
        16, "IK starts per candidate (the nominal posture, then seeded random ones)", range="[1, 256]"
    )
    min_hold_margin_N: float = param(
        2.0, "holdability filter: the writing controller's per-step LP (eq. 22), holding the pen still on the "
        "paper at its registered pose, must keep this margin d; hand mode realises the commanded fingertip "
        "forces only to within ~1.4 N while the grip settles (the 10 best grasps), and a grasp with less "
        "margin is pushed out of its friction pyramids and drops or chatters; 0 keeps every non-degenerate "
        "sample", unit="N", range="[0, 100]")
    solver: Literal["auto", "fast", "cvxpy", "daqp"] = param(
        "auto",
        "QP path: auto (fast for pyramid, cvxpy for cone), fast (batched active set, pyramid only), "
        "cvxpy (DPP + Clarabel, the reference), daqp (DAQP per problem, pyramid only)",
    )

    def check(self) -> None:
        for key, W, n in (("W_w", self.W_w, 6), ("W_f", self.W_f, 3)):
            for i, row in enumerate(W):
                if len(row) != n:
                    raise ConfigError(
                        f"{key}[{i}] has {len(row)} elements; must be a {n}x{n} matrix (list of {n} rows of {n} numbers)"
                    )
        import numpy as np

        for key, W, definite in (("W_w", self.W_w, False), ("W_f", self.W_f, True)):
            M = np.array(W, dtype=float)
            if not np.all(np.isfinite(M)):
                raise ConfigError(f"{key} has non-finite entries; must be a finite matrix")
            if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(M).max()))):
                raise ConfigError(f"{key} is not symmetric; must be a symmetric matrix")
            ev = float(np.linalg.eigvalsh(M).min())
            tol = 1e-12 * max(1.0, float(np.abs(M).max()))
            if definite and ev <= tol:
                raise ConfigError(f"{key} is not positive definite (smallest eigenvalue {ev:.3g}); must be positive definite")
            if not definite and ev < -tol:
                raise ConfigError(f"{key} is not positive semi-definite (smallest eigenvalue {ev:.3g})")


@block
class WrenchConfig:
    """Desired wrench for writing (eqs. 2, 15-17) and the object-level feedback (rich_ocp/model/wrench.py)."""

    model: Literal["exact", "paper15"] = param(
        "exact", "pen kinematics: exact derivatives of the pose map, or the paper's eq. (15) lever approximation of a_obj"
    )
    gravity: bool = param(True, "include the pen's weight in w_obj (the paper omits it)")
    pivot: Literal["point", "sphere"] = param(
        "point",
        "pose map: the pen axis passes through the fixed point axis_point_r (point, docs/conventions.md), "
        "or is tangent to the internal-link sphere grown by the pen radius (sphere: the MuJoCo contact geometry)",
    )
    pos_hz: float = param(15.0, "natural frequency of the tip-position feedback (0: off)", unit="Hz", range="[0, 200]")
    pos_zeta: float = param(1.0, "damping ratio of the tip-position feedback", range="[0, 10]")
    rot_hz: float = param(15.0, "natural frequency of the pen-orientation feedback (0: off)", unit="Hz", range="[0, 200]")
    rot_zeta: float = param(1.0, "damping ratio of the pen-orientation feedback", range="[0, 10]")


@block
class SimHandConfig:
    """Hand mode of the writing simulation (rich_ocp/sim/hand_mode.py): contact model, finger joints, posture
    control, failure detection."""

    impratio: float = param(
        100.0, "friction-to-normal impedance ratio of the contacts: MuJoCo's soft friction lets a squeezed pen "
        "creep along the fingertips at a rate ~1/impratio (worst finger 0.35 mm/s at 10, 0.03 mm/s at 100, "
        "static hold)",
        range="[1, 1000]")
    cone: Literal["elliptic", "pyramidal"] = param("elliptic", "MuJoCo friction cone of the contacts")
    contact_timeconst: float = param(
        0.002, "solref time constant of the fingertip, palm and paper contacts (>= 2 physics_dt)", unit="s",
        range="(0, 0.1]")
    contact_dampratio: float = param(1.0, "solref damping ratio of those contacts", range="(0, 10]")
    noslip_iterations: int = param(0, "MuJoCo noslip post-solver iterations (0: off)", range="[0, 100]")
    initial_gap_mm: float = param(
        0.001, "the fingertip spheres start this far outside the pen surface (hand mode and the OCP replay); the "
        "grip closes the gap in the first steps, at a step no rounding decides. Placed exactly on the surface (0), "
        "whether MuJoCo detects a fingertip contact at the first step is decided by the sign of a rounding error, "
        "and the run depends on the CPU; pressed in (< 0), the overlap pushes the pen with forces the LP never "
        "planned (0.3 N at 1 um) and dropped a quick grasp (docs/conventions.md)", unit="mm", range="[-0.5, 0.5]")
    armature: float = param(
        0.001, "finger-joint armature (reflected motor inertia); 0 lets the contacts ring and throw the pen",
        unit="kg m^2", range="[0, 1]")
    damping: float = param(0.01, "finger-joint viscous damping", unit="N m s/rad", range="[0, 10]")
    kp: float = param(2.0, "joint PD stiffness towards the IK posture that follows the pen", unit="N m/rad",
                      range="[0, 1000]")
    kd: float = param(0.05, "joint PD damping", unit="N m s/rad", range="[0, 100]")
    null_gain: float = param(
        0.01, "per-step pull of the IK posture towards the grasp posture in the finger's null space",
        range="[0, 1]")
    ring_q: tuple[float, ...] = param((0.0, 1.3, 1.3, 1.2), "posture of the curled ring finger", unit="rad",
                                      length=4)
    settle_s: float = param(0.3, "hold the first tip position this long before the plan starts", unit="s",
                            range="[0, 5]")
    grip_ramp_s: float = param(0.2, "ramp of the LP's finger forces from 0 at the start", unit="s",
                               range="[0, 5]")
    drop_mm: float = param(10.0, "tip error that counts as a dropped pen", unit="mm", range="(0, 100]")
    lost_contact_s: float = param(0.05, "fewer than 2 fingertips on the pen this long counts as dropped",
                                  unit="s", range="(0, 10]")
    slip_mm: float = param(5.0, "net sliding of a fingertip on the pen that counts as slip", unit="mm",
                           range="(0, 100]")
    link_contact_N: float = param(0.05, "force on a non-fingertip hand geom counted as a link contact",
                                  unit="N", range="(0, 100]")
    ref_filter_hz: float = param(30.0, "low-pass of the IK posture's velocity and acceleration", unit="Hz",
                                 range="(0, 1000]")
    record_hz: float = param(50.0, "qpos snapshots per second for rendering (0: none)", unit="Hz",
                             range="[0, 1000]")
    follow_grasp_hz: float = param(2.0, "low-pass of the fingertip centres on the pen that the posture "
                                   "holds (lets the fingertips roll; 0: the grasp stays fixed)", unit="Hz",
                                   range="[0, 1000]")
    palm_free: bool = param(True, "while RICH is active the joint PD exerts no generalised force on the "
                            "pen's palm-gap motion (the LP's push keeps the palm contact)")
    paper_height_tol_mm: float = param(0.15, "tip height counted as on the paper (summary "
                                       "paper_contact_fraction)", unit="mm", range="(0, 10]")
    palm_contact_N: float = param(1e-3, "palm force counted as palm contact (summary "
                                  "palm_contact_fraction)", unit="N", range="(0, 10]")


@block
class SimConfig:
    """Writing simulation in MuJoCo (rich_ocp/sim/: object and hand mode)."""

    control_hz: float = param(1000.0, "control rate of the per-step LP", unit="Hz", range="[50, 20000]")
    physics_dt: float = param(0.0005, "MuJoCo physics step; 1/control_hz must be a multiple of it", unit="s",
                              range="(0, 0.01]")
    modes: tuple[Literal["object", "hand"], ...] = param(
        ("object",), "simulation modes of the default workflow targets (rule all)", min_length=1, distinct=True
    )
    variants: tuple[Literal["rich", "norich"], ...] = param(
        ("rich", "norich"), "controller variants of the default workflow targets", min_length=1, distinct=True
    )
    lp: Literal["simplex", "direct", "cvxpy"] = param(
        "simplex", "per-step LP solver: simplex (the exact simplex method of the compiled control step; its Python "
        "mirror without a C compiler), direct (DAQP, stepping in Python), cvxpy (HiGHS through cvxpy, a reference)")
    force_objective: Literal["margin", "margin_then_min_force"] = param(
        "margin", "per-step LP: margin = the paper's LP (22), maximise the margin d; margin_then_min_force = then, "
        "among the forces that keep d >= d* - min_force_eps |d*|, the least total normal force (a second LP)")
    min_force_eps: float = param(0.05, "margin_then_min_force: the fraction of the optimal margin d* the second "
                                 "LP may give up", range="[0, 1)")
    lp_tie_break: Literal["least_norm", "none"] = param(
        "least_norm", "a unique per-step force where the LP's optimum is a face (without RICH it usually is): "
        "least_norm = the least-norm force among those within lp_tie_break_delta_N of the optimum (of the last "
        "stage: the margin d*, or the second LP's total normal force); none = whichever vertex of the face the "
        "LP solver returns (depends on rounding, so on the CPU; kept for the record). docs/conventions.md")
    lp_tie_break_delta_N: float = param(
        1e-6, "least_norm: how far below the optimum the tie-break may go (the margin d, or the second LP's total "
        "normal force); the paper's objective changes by at most this", unit="N", range="[1e-9, 1e-3]")
    paper_x_hint: tuple[float, ...] = param(
        (0.0, 0.0, 1.0),
        "direction of the paper's x axis (projected onto the paper; must not be parallel to paper.normal); "
        "paper y = normal x paper x",
        length=3,
        nonzero=True,
    )
    paper_friction: Literal["model", "mujoco"] = param(
        "model",
        "object mode paper friction: model = frictionless MuJoCo contact plus eq. (17) applied at the tip while "
        "touching (consistent with f_e); mujoco = MuJoCo's Coulomb friction",
    )
    palm_friction: bool = param(
        False, "object mode: friction at the internal-link contact (false: a pure normal reaction, as RICH assumes)"
    )
    contact_timeconst: float = param(
        0.002, "solref time constant of the pen's contacts (palm, paper)", unit="s", range="(0, 0.1]"
    )
    settle_s: float = param(0.1, "hold the first tip position this long before the plan starts", unit="s",
                            range="[0, 5]")
    drop_tip_mm: float = param(5.0, "tip error that counts as a dropped pen", unit="mm", range="(0, 100]")
    drop_axis_mm: float = param(3.0, "pen axis farther than this from the pivot counts as dropped", unit="mm",
                                range="(0, 100]")
    palm_gap_mm: float = param(0.5, "pen surface this far from the internal link = no palm contact", unit="mm",
                               range="(0, 50]")
    palm_loss_s: float = param(0.2, "palm contact lost this long counts as a drop", unit="s", range="(0, 60]")
    object_hand: bool = param(
        False, "object mode: keep the (non-colliding) hand in the MuJoCo model, posed at the IK posture, for "
        "renders (false: palm, pen and paper only, faster)"
    )
    object_torques: Literal["ik", "zero"] = param(
        "ik", "object mode tau: J^T f at an IK posture that follows the pen (one Gauss-Newton step per control "
        "step), or zeros"
    )
    hand: SimHandConfig = sub(SimHandConfig)

    def check(self) -> None:
        ratio = 1.0 / (self.control_hz * self.physics_dt)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(
                f"physics_dt = {self.physics_dt} must divide the control period 1/control_hz = {1.0 / self.control_hz}"
            )
        if self.contact_timeconst < 2 * self.physics_dt:
            raise ConfigError(f"contact_timeconst = {self.contact_timeconst} must be at least 2 physics_dt")
        if self.hand.contact_timeconst < 2 * self.physics_dt:
            raise ConfigError(
                f"hand.contact_timeconst = {self.hand.contact_timeconst} must be at least 2 physics_dt"
            )
        if self.force_objective != "margin" and self.lp != "simplex":
            raise ConfigError(f"sim.force_objective = {self.force_objective} needs sim.lp = simplex (the second LP "
                              f"is implemented in the compiled simplex only); got sim.lp = {self.lp}")


def _path_blocks():
    """`writing` and `paths` blocks generated from `rich_ocp.paths.WritingConfig` / `PathSpec`
    (one source of truth: names, defaults, docs, units and ranges come from their field
    metadata)."""
    from rich_ocp import paths as writing_paths

    def tp_of(name: str, f: dataclasses.Field) -> Any:
        t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        t = t.replace("typing.", "").replace(" ", "")
        table = {"float": float, "str": str, "int": int, "bool": bool,
                 "Optional[float]": float | None, "Optional[str]": str | None,
                 "float|None": float | None, "str|None": str | None,
                 "Optional[bool]": bool | None, "bool|None": bool | None}
        if t.startswith("tuple[float"):
            return tuple[float, ...]
        if name == "kind":
            return Literal[tuple(writing_paths.KINDS)]  # type: ignore[misc]
        return table[t]

    def make(dc: type, cls_name: str, doc: str, defaults: bool) -> type:
        fields = []
        for f in dataclasses.fields(dc):
            meta = dict(f.metadata)
            default = f.default if f.default is not dataclasses.MISSING else dataclasses.MISSING
            kw: dict[str, Any] = {"unit": meta.get("unit", "")}
            if meta.get("range"):
                kw["range"] = meta["range"]
            if meta.get("length"):
                kw["length"] = meta["length"]
            text = meta.get("doc", f.name)
            if meta.get("kinds"):
                text += f" (kinds: {', '.join(meta['kinds'])}; default per kind if omitted)"
            fields.append((f.name, tp_of(f.name, f), param(default, text, **kw)))
        cls = dataclasses.make_dataclass(cls_name, fields, frozen=True, kw_only=True,
                                         namespace={"__doc__": doc, "__module__": __name__})
        return cls

    writing = make(writing_paths.WritingConfig, "WritingBlock",
                   "Timing and limits of all writing paths (rich_ocp/paths/ WritingConfig).", True)
    entry = make(writing_paths.PathSpec, "PathEntry",
                 "One writing path (rich_ocp/paths/ PathSpec): name, kind and the kind's keys.", False)

    def check(self) -> None:
        # the structural rules of paths.PathSpec, without importing vpype (~1 s) for the font
        # names: the simulate stage checks the whole entry, font included, before simulating
        # (rich_ocp.sim.make_plan -> paths.parse_path_spec)
        name, kind = self.name, self.kind
        if not writing_paths.NAME_RE.match(name):
            raise ConfigError(f"path {name!r}: invalid name (use letters, digits, '_' and '-' only)")
        allowed = set(writing_paths.COMMON_KEYS) | set(writing_paths.KIND_KEYS[kind])
        for key in ("side_mm", "height_mm", "text", "font", "file", "width_mm", "wrap", "line_spacing"):
            if getattr(self, key) is not None and key not in allowed:
                raise ConfigError(f"path {name!r}: key {key!r} does not apply to kind {kind!r}; "
                                  f"allowed keys: {', '.join(sorted(allowed))}")
        for key in writing_paths.REQUIRED_KEYS[kind]:
            if getattr(self, key) is None:
                raise ConfigError(f"path {name!r}: missing required key {key!r} for kind {kind!r}")
        if self.duration_s is not None and self.speed_mm_s is not None:
            raise ConfigError(f"path {name!r}: give duration_s or speed_mm_s, not both")
        if self.text is not None:
            if not self.text.strip():
                raise ConfigError(f"path {name!r}: text must be a non-empty string")
            bad = sorted({c for c in self.text if not (32 <= ord(c) < 127)})
            if bad:
                raise ConfigError(f"path {name!r}: text has characters the Hershey fonts cannot draw: "
                                  f"{''.join(bad)!r} (printable ASCII only)")

    entry.check = check  # type: ignore[attr-defined]
    return writing, entry


@block
class MpcConfig:
    """Receding-horizon re-planning in MuJoCo hand mode (rich_ocp/ocp/mpc.py, `rich-ocp mpc`)."""

    horizon_s: float = param(0.1, "length of each window of the plan", unit="s", range="(0, 10]")
    knots: int = param(5, "knot intervals per window (collocation as ocp.collocation, ocp.mpc.degree nodes each)",
                       range="[2, 200]")
    degree: int | None = param(2, "collocation nodes per knot interval of a window (null: ocp.degree); 2 against "
                               "ocp.degree's 3 takes ~0.75x the time per solve, same tracking and robustness here; a "
                               "plan's margin between nodes is worse where the pen lands inside an interval "
                               "(docs/fatrop.md, \"The MPC's solve time\")", range="[1, 9]")
    rate_hz: float = param(50.0, "re-planning rate; its period must be a whole number of knot intervals "
                           "(horizon_s / knots)", unit="1/s", range="(0, 1000]")
    solver: Literal["ipopt", "fatrop"] = param(
        "ipopt", "NLP solver of every window (FATROP takes the shifted primal only: it has no dual warm start)")
    warm_start: bool = param(True, "start each solve from the previous solution shifted by the period "
                             "(primal; IPOPT also the multipliers), else from the contact-tracking guess")
    max_iter: int = param(10, "iteration cap per solve (the first window: ocp.max_iter)", range="[1, 10000]")
    tol: float = param(1e-6, "solver tolerance per solve", range="(0, 1]")
    mu_strategy: Literal["monotone", "adaptive"] = param(
        "monotone", "IPOPT's barrier update in a warm solve: monotone = the barrier parameter starts at mu_init and "
        "only decreases (from 1e-8, about the warm start's complementarity, a Newton method on one barrier "
        "problem), and a solve that ends unusable (it stalls where the pen lifts or lands) is solved again from "
        "the same start with the adaptive update (counted: solves.csv's fallback); adaptive = IPOPT's "
        "quality-function oracle each iteration, no second try (docs/fatrop.md, \"The MPC's solve time\")")
    mu_init: float = param(1e-8, "IPOPT's barrier parameter in a warm solve's first iteration (the fallback's and "
                           "FATROP's: 1e-4)", range="(0, 1]")
    accept_violation: float = param(
        1e-6, "a solve stopped by the iteration cap is used when its largest constraint violation is at most "
        "this (rows in their scaled units), else it counts as failed", range="(0, 1]")
    optimize: Literal["O0", "O1", "O2"] = param(
        "O1", "C optimisation level of the window's compiled NLP (cached on disk by its flags): O1 evaluates the "
        "Hessian ~2.4x faster but compiles ~60 s instead of ~15 s, once (docs/fatrop.md, \"The MPC's solve time\")")
    deadline: Literal["count", "enforce"] = param(
        "count", "late solves (wall time > period): count = counted and logged, their plan used (the run is "
        "deterministic); enforce = counted, logged and discarded like a failed solve (the run then depends on "
        "the machine)")

    def check(self) -> None:
        h = self.horizon_s / self.knots
        n = 1.0 / (self.rate_hz * h)
        if abs(n - round(n)) > 1e-9 or round(n) < 1 or round(n) > self.knots:
            raise ConfigError(f"rate_hz: the period 1/rate_hz = {1e3 / self.rate_hz:g} ms must be a whole number "
                              f"(1..knots) of knot intervals horizon_s / knots = {h * 1e3:g} ms")


@block
class OcpConfig:
    """CasADi trajectory optimisation with finger and pen dynamics (rich_ocp/ocp/)."""

    transcription: Literal["collocation", "multiple_shooting"] = param(
        "collocation", "transcription: direct collocation in minimal coordinates (inverse dynamics, sticking "
        "exact at every node and along the dense trajectory) or multiple shooting of the forward dynamics by RK4 "
        "(full coordinates, sticking kept at the acceleration level with Baumgarte stabilisation; its symbolic "
        "Hessians are large: meant for small problems)")
    collocation: Literal["legendre", "radau"] = param(
        "legendre", "node family per interval (collocation nodes; shooting's control nodes)")
    degree: int = param(3, "nodes per interval: collocation degree; shooting's control polynomials have "
                        "degree - 1", range="[1, 9]")
    n_intervals: int | None = param(None, "knot intervals over the path (uniform); null: ocp.knots_per_s times the "
                                    "path's duration", range="[2, 4000]")
    knots_per_s: float = param(52.0, "knot intervals per second of the path when n_intervals is null (52: the "
                               "default triangle's 200 over its 3.85 s)", unit="1/s", range="(0, 1000]")
    rk4_steps: int = param(4, "multiple shooting: RK4 substeps per interval", range="[1, 50]")
    solver: Literal["ipopt", "fatrop"] = param(
        "ipopt", "NLP solver: ipopt (MUMPS; the reference, the default: fewer iterations here) or fatrop "
        "(structure-exploiting Riccati; see rich_ocp/ocp/solver.py for its measured behaviour)")
    w_tau: float = param(1.0, "weight of the integrated squared joint torques", unit="1/(N m)^2 s",
                         range="[0, inf)")
    w_force: float = param(0.01, "weight of the integrated squared fingertip forces", unit="1/N^2 s",
                           range="[0, inf)")
    w_dq: float = param(1e-4, "regularisation of joint velocities (the redundant joint of each finger)",
                        unit="s/rad^2", range="[0, inf)")
    w_ddq: float = param(1e-5, "regularisation of joint accelerations (smooth null-space motion)",
                         unit="s^3/rad^2", range="[0, inf)")
    w_centre: float = param(
        1000.0, "weight of the fingertip-sphere centres' squared distance from their pen-fixed places (the "
        "sphere pivots about its sticking contact otherwise)", unit="1/(m^2 s)", range="[0, inf)")
    w_posture: float = param(
        0.01, "weight of the joints' squared distance from the contact-tracking posture (the grasp posture "
        "carried along the path by minimum-norm steps): keeps the redundant joints in the grasp's posture family",
        unit="1/(rad^2 s)", range="[0, inf)")
    hessian: Literal["exact", "limited-memory"] = param(
        "exact", "solver Hessian: exact (the stage functions' exact second derivatives) or limited-memory "
        "(L-BFGS; IPOPT only)")
    max_iter: int = param(1000, "solver iteration limit", range="[1, 100000]")
    tol: float = param(1e-8, "solver tolerance (IPOPT tol, FATROP tol)", range="(0, 1]")
    constr_viol_tol: float = param(1e-9, "IPOPT constr_viol_tol", range="(0, 1]")
    mu_scale: float = param(
        0.5, "design friction coefficient of the OCP's cones = mu_scale * friction.mu: a margin against slip "
        "(minimising force puts every contact on its cone's boundary, where the replay slips)", range="(0, 1]")
    c_r_min: float = param(0.0, "minimum normal force per fingertip", unit="N", range="[0, 100]")
    min_friction_margin_N: float = param(
        0.0, "safety margin of the plan's friction rows: every fingertip's pyramid rows mu_d c_r - |c_theta|, "
        "mu_d c_r - |c_z| (cone: mu_d c_r - |c_t|) at least this, imposed at the nodes and at ocp.margin_points "
        "points of every interval (docs/conventions.md, 'The plan's safety margin'); 0 adds no rows",
        unit="N", range="[0, 10]")
    min_normal_force_N: float = param(
        0.0, "floor of every fingertip's normal force c_r, imposed at the same points as the friction margin "
        "(c_r_min bounds it at the nodes only); 0 adds no rows", unit="N", range="[0, 100]")
    margin_points: int = param(
        8, "points per interval, evenly spaced from its start to its end, at which the margin and the floor are "
        "imposed besides the nodes", range="[2, 100]")
    fn_max: float = param(5.0, "upper bound of the paper's normal force while pen-down (lower bound: "
                          "paper.normal_force)", unit="N", range="(0, 100]")
    refine: int = param(10, "verification: fine re-integration steps per node interval", range="[1, 1000]")
    guess: Literal["lp_run", "ik_lp"] = param(
        "lp_run", "initial guess: lp_run = fingertip forces and xi_pred of the RICH-LP run "
        "(results/sim/<path>/object_rich.csv) sampled at the node times, joint angles by contact-tracking IK "
        "(falls back to ik_lp, logged and recorded in summary.json guess.source, when that CSV is missing or does "
        "not cover the path); ik_lp = IK along the path and the RICH force LP per node")
    replay: bool = param(True, "replay the optimum in the MuJoCo hand mode")
    replay_law: Literal["object_fb", "pd"] = param(
        "object_fb", "replay feedback around the optimum's torques: object_fb = joint PD towards the optimal joints "
        "plus the LP controller's object-level PD wrench (wrench.pos_hz, rot_hz) on the pen's pose error as "
        "least-norm fingertip forces through the contact Jacobians; pd = the joint PD only (open loop in the pen)")
    replay_squeeze_N: float = param(
        0.5, "replay (object_fb): internal squeeze added along the inward contact normals, projected onto the null "
        "space of G_f (it moves no wrench): keeps every fingertip pressed where the optimum's normal force is near zero",
        unit="N", range="[0, 10]")
    replay_grip_margin_N: float = param(
        1.0, "replay and MPC (object_fb): the squeeze rises above replay_squeeze_N until the commanded fingertip "
        "forces (plan, object-level feedback, squeeze) keep this margin on every row of each touching fingertip's "
        "inner friction pyramid mu f_n +- f_theta +- f_z (mu = friction.mu, capped at friction.c_max; "
        "rich_ocp.sim.replay.Grip); 0: off", unit="N", range="[0, 10]")
    replay_slip_margin_N: float = param(
        0.25, "replay and MPC (object_fb): slip reflex: the squeeze also rises by half of what the measured fingertip "
        "forces lack for this margin on the same rows, every control step, and decays with replay_grip_decay_s once "
        "they have it; 0: off", unit="N", range="[0, 10]")
    replay_grip_decay_s: float = param(
        0.1, "replay and MPC (object_fb): time constant of the slip reflex's decay", unit="s", range="(0, 10]")
    replay_kp: float = param(0.5, "replay: joint PD stiffness towards the optimal joint trajectory",
                             unit="N m/rad", range="[0, 1000]")
    replay_kd: float = param(0.02, "replay: joint PD damping", unit="N m s/rad", range="[0, 100]")
    replay_settle_s: float = param(0.1, "replay: hold the first knot this long before the plan starts", unit="s",
                                   range="[0, 5]")
    print_level: int = param(0, "solver print level (IPOPT print_level, FATROP print_level); progress is "
                             "logged at INFO either way", range="[0, 12]")
    mpc: MpcConfig = sub(MpcConfig)


@block
class RenderConfig:
    """Offscreen MuJoCo renders (rich_ocp/sim/render.py): the videos and Fig. 6's panels."""

    fps: float = param(20.0, "video frame rate", unit="1/s", range="[1, 120]")
    width: int = param(640, "video width (a multiple of 16 keeps H.264 happy)", unit="px", range="[64, 3840]")
    height: int = param(480, "video height", unit="px", range="[64, 2160]")
    shadows: bool = param(False, "shadows in the videos (slow in software rendering: about 3x the frame time)")
    reflections: bool = param(False, "reflections in the videos (slow in software rendering)")
    geom_slices: int = param(12, "slices of round geoms (capsules, spheres: the ink and the fingers); MuJoCo's "
                             "default 28 costs about 2x", range="[4, 64]")
    figure_shadows: bool = param(True, "shadows and reflections in Fig. 6's still panels (few frames: quality "
                                 "over speed)")


PULSE_DIRECTIONS = ("into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper")
"""The named pulse directions (rich_ocp/study/disturbance.py ``directions``), the default of
``disturbance.directions`` and ``robustness.directions``."""


@block
class DisturbanceConfig:
    """The hypothesis under disturbance (rich_ocp/study/disturbance.py): external force pulses on the writing pen."""

    path: str = param("triangle", "name of the paths: entry written while the pulses are applied")
    modes: tuple[Literal["object", "hand"], ...] = param(("object", "hand"), "simulation modes", min_length=1,
                                                         distinct=True)
    directions: tuple[Literal["into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper"],
                      ...] = param(
        PULSE_DIRECTIONS,
        "pulse directions in the object frame at the registered pose: +-x_o (towards/away from the palm contact), "
        "+-y_o, -+ the paper normal", min_length=1, distinct=True)
    t_pulse_s: float = param(0.5, "plan time at which the pulse starts", unit="s", range="[0, 600]")
    duration_s: float = param(0.02, "duration of the pulse", unit="s", range="(0, 10]")
    point: Literal["tip", "com"] = param("tip", "where the pulse acts on the pen")
    window_s: float = param(0.5, "simulated time after the pulse (recovery)", unit="s", range="(0, 60]")
    max_N: float = param(10.0, "largest pulse tried (the search's upper end)", unit="N", range="(0, 1000]")
    resolution_N: float = param(0.05, "bisection resolution of the largest survivable pulse", unit="N",
                                range="(0, 100]")
    recovery_mm: float = param(0.3, "tip error within which the pen counts as recovered", unit="mm",
                               range="(0, 100]")


@block
class MinimalFig2Config:
    """The paper's Fig. 2 in MuJoCo (rich_ocp/study/minimal_fig2.py): one body, one constant active force and a reaction
    against two constant active forces."""

    force_N: float = param(1.0, "|f_f|: the constant active force (both forces in the two-force case)", unit="N",
                           range="(0, 1000]")
    mass: float = param(0.02, "mass of the body (the pen's by default)", unit="kg", range="(0, 100]")
    radius: float = param(0.005, "radius of the spherical body (its point contact with the wall)", unit="m",
                          range="(0, 1]")
    mu: float = param(0.5, "friction coefficient at the contact (below 1, so that the across-the-line limit "
                      "mu |f_f| differs from the along-the-line one |f_f|)", range="(0, 5]")
    cone: Literal["elliptic", "pyramidal"] = param(
        "elliptic", "MuJoCo friction cone (the stage's minimal_cones.csv measures both: pyramidal creeps at "
        "0.8-3 mm/s below the friction limit, elliptic at ~1/impratio of that)")
    impratio: float = param(100.0, "friction-to-normal impedance ratio (elliptic cones): creep ~ 1/impratio",
                            range="[1, 1000]")
    timestep: float = param(0.0005, "MuJoCo step", unit="s", range="(0, 0.01]")
    contact_timeconst: float = param(0.002, "solref time constant of the contact (>= 2 timestep)", unit="s",
                                     range="(0, 0.1]")
    settle_s: float = param(0.1, "the active force(s) alone before the disturbance starts", unit="s",
                            range="[0, 10]")
    ramp_to: float = param(3.0, "the slow ramp's last value of |f_e| / |f_f|", range="(0, 100]")
    ramp_s: float = param(3.0, "duration of the slow ramp from 0 to ramp_to", unit="s", range="(0, 100]")
    pulse_s: float = param(0.02, "duration of each pulse", unit="s", range="(0, 10]")
    pulse_to: float = param(3.0, "largest pulse |f_e| / |f_f| (pulses from 0 in equal steps)", range="(0, 100]")
    pulse_points: int = param(31, "number of pulse magnitudes from 0 to pulse_to", range="[2, 10000]")
    window_s: float = param(0.2, "simulated time from the pulse's start (its peak displacement is taken over it)",
                            unit="s", range="(0, 100]")
    hold_mm: float = param(0.1, "displacement up to which the body counts as held (equilibrium)", unit="mm",
                           range="(0, 100]")
    record_hz: float = param(100.0, "rows per second of the ramp written to minimal_ramp.csv", unit="Hz",
                             range="(0, 100000]")

    def check(self) -> None:
        if self.contact_timeconst < 2 * self.timestep:
            raise ConfigError(f"contact_timeconst = {self.contact_timeconst} must be at least 2 timestep "
                              f"({2 * self.timestep})")
        if self.pulse_s > self.window_s:
            raise ConfigError(f"pulse_s = {self.pulse_s} must not exceed window_s = {self.window_s}")


HypothesisVariant = Literal["frozen_palm", "frozen_nopalm", "closed_rich", "closed_norich", "closed_nopalm"]
HYPOTHESIS_VARIANTS = ("frozen_palm", "frozen_nopalm", "closed_rich", "closed_norich", "closed_nopalm")
Direction = Literal["into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper"]


ROBUSTNESS_CONTROLLERS = ("lp_rich", "ocp_replay", "mpc")
ROBUSTNESS_CASES = ("nominal", "pen_mass_x0.5", "pen_mass_x1.5", "mu_x0.7", "pen_radius_+0.5mm", "contact_offset_1mm",
                    "torque_noise_2pct")


@block
class RobustnessConfig:
    """Every controller under model error and pushes (rich_ocp/study/robustness.py, `rich-ocp robustness`)."""

    controllers: tuple[Literal["lp_rich", "ocp_replay", "mpc"], ...] = param(
        ROBUSTNESS_CONTROLLERS, "controllers: the hand-mode RICH LP, the OCP's plan replayed, the MPC", min_length=1,
        distinct=True)
    cases: tuple[Literal["nominal", "pen_mass_x0.5", "pen_mass_x1.5", "mu_x0.7", "pen_radius_+0.5mm",
                         "contact_offset_1mm", "torque_noise_2pct"], ...] = param(
        ROBUSTNESS_CASES, "model-error cases: the plant differs from the model in one way each", min_length=1,
        distinct=True)
    pulses: Literal["from_lp", "full", "none"] = param(
        "from_lp", "the disturbance block's pulse on every controller: from_lp (the others tried at the LP's largest "
        "pulse first: a lower bound when survived), full (every controller bisected on [0, disturbance.max_N]), none")
    directions: tuple[Literal["into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper"],
                      ...] = param(PULSE_DIRECTIONS, "pulse directions (as disturbance.directions)", min_length=1,
                                   distinct=True)


@block
class HypothesisConfig:
    """The hypothesis as the paper states it (Sec. I, Fig. 2; rich_ocp/study/hypothesis.py): constant active forces with
    and without the palm's reaction, in a minimal model and in the writing hand."""

    minimal: MinimalFig2Config = sub(MinimalFig2Config)
    path: str = param("triangle", "name of the paths: entry whose first point the pen is held at")
    modes: tuple[Literal["object", "hand"], ...] = param(("object", "hand"), "simulation modes", min_length=1,
                                                         distinct=True)
    variants: tuple[HypothesisVariant, ...] = param(  # type: ignore[valid-type]
        HYPOTHESIS_VARIANTS,
        "frozen_palm: the RICH LP's fingertip forces frozen, pen on the palm; frozen_nopalm: palm contact removed, "
        "the LP without a reaction, frozen; closed_rich, closed_norich: the per-step LP with and without RICH, pen "
        "on the palm; closed_nopalm: the LP without RICH and no palm contact", min_length=1, distinct=True)
    directions: tuple[Direction, ...] = param(  # type: ignore[valid-type]
        ("into_palm", "off_palm", "lateral_pos", "lateral_neg", "into_paper", "off_paper"),
        "disturbance directions (those of the disturbance stage: +-x_o, +-y_o, -+ the paper normal)", min_length=1,
        distinct=True)
    t_s: float = param(0.0, "plan time at which the forces are frozen and the disturbance starts; from then the "
                       "reference holds that point at rest (freezing mid-stroke would leave the pen its writing "
                       "speed and nothing to stop it)", unit="s", range="[0, 600]")
    duration_s: float = param(0.02, "duration of a pulse", unit="s", range="(0, 10]")
    point: Literal["tip", "com"] = param("tip", "where the disturbance acts on the pen")
    window_s: float = param(0.3, "simulated time from the disturbance's start", unit="s", range="(0, 60]")
    max_N: float = param(10.0, "largest pulse tried (the bisection's upper end)", unit="N", range="(0, 1000]")
    resolution_N: float = param(0.2, "bisection resolution of the largest survived pulse", unit="N",
                                range="(0, 100]")
    recovery_mm: float = param(0.3, "tip error within which the pen counts as recovered (trials.csv)", unit="mm",
                               range="(0, 100]")
    sweep_window_s: float = param(
        0.1, "the sweep's displacement is read this long after the constant disturbance starts, against the "
        "undisturbed run of the same variant (a frozen grip drifts by itself)", unit="s", range="(0, 60]")
    hold_mm: float = param(
        0.05, "sweep: displacement from the undisturbed run after sweep_window_s up to which the pen counts as held "
        "(an unbalanced 0.03 N moves it 0.1 mm in 0.1 s; a loaded contact's compliance and the paper's viscous "
        "creep stay below 0.05 mm)", unit="mm", range="(0, 100]")
    sweep_to: float = param(1.5, "the constant-disturbance sweep's last magnitude, in units of the active force "
                            "|f_f| (the frozen palm grip's resultant fingertip force)", range="(0, 100]")
    sweep_points: int = param(13, "magnitudes of the sweep from 0 to sweep_to", range="[2, 1000]")
    sweep_point: Literal["tip", "com", "palm"] = param(
        "palm", "where the sweep's constant disturbance acts: palm = on the line of the palm's reaction (Fig. 2's "
        "geometry): at MuJoCo's palm contact at the freeze, into_palm/off_palm along its normal; tip, com")
    sweep_directions: tuple[Direction, ...] = param(  # type: ignore[valid-type]
        ("into_palm", "off_palm"), "directions of the constant-disturbance sweep", min_length=1, distinct=True)
    sweep_variants: tuple[HypothesisVariant, ...] = param(  # type: ignore[valid-type]
        ("frozen_palm", "frozen_nopalm"), "variants of the constant-disturbance sweep (each must be in variants)",
        min_length=1, distinct=True)

    def check(self) -> None:
        missing = [v for v in self.sweep_variants if v not in self.variants]
        if missing:
            raise ConfigError(f"sweep_variants {', '.join(missing)} not in variants; allowed: "
                              f"{', '.join(self.variants)}")
        if self.duration_s > self.window_s:
            raise ConfigError(f"duration_s = {self.duration_s} must not exceed window_s = {self.window_s}")
        if self.sweep_window_s > self.window_s:
            raise ConfigError(f"sweep_window_s = {self.sweep_window_s} must not exceed window_s = {self.window_s}")


@block
class ClaimsConfig:
    """The paper's claims tested one by one (rich_ocp/study/claims.py): the force decomposition and its sensitivity."""

    path: str = param("triangle", "name of the paths: entry of the sensitivity runs")
    modes: tuple[Literal["object", "hand"], ...] = param(("object",), "simulation modes of the sensitivity runs",
                                                         min_length=1, distinct=True)
    sensitivity: dict[str, tuple[Scalar, ...]] = param(
        FrozenMap({"friction.c_max": (2.0, 5.0, 10.0), "paper.normal_force": (0.5, 2.0), "pen.mass": (0.02, 0.1),
                   "writing.max_speed_mm_s": (20.0, 60.0)}),
        "one-at-a-time sensitivity: dotted key -> values, each run with and without RICH (the other keys at "
        "their configured values); keys of friction, paper, wrench, writing, sim, and pen.mass (the registered "
        "pen's mass); a config file merges into this map: an empty list drops a key", distinct=True)
    min_force_eps: tuple[float, ...] = param(
        (0.05, 0.5), "every setting is also run with sim.force_objective margin_then_min_force at each of these "
        "sim.min_force_eps (the second LP); empty: only the configured objective", distinct=True)
    much_smaller_pct: float = param(25.0, "a force saving of at least this much counts as \"much smaller\"",
                                    unit="%", range="(0, 100]")
    max_plan_s: float | None = param(None, "cut the sensitivity runs' plan at this time (null: the whole path)",
                                     unit="s", range="(0, 600]")


@block
class GraspTaskConfig:
    """The grasp chosen for the writing task (rich_ocp/study/grasp_task.py): the OCP and the hand-mode LP for the
    holdable grasps with the largest Q_g and for random holdable ones, one job per grasp (docs/sweep.md)."""

    k_top: int = param(3, "the holdable grasps with the largest Q_g (ties: lowest sample_id); the first is the "
                       "grasp stage's optimum", range="[1, 1000]")
    k_random: int = param(3, "random holdable grasps among the others, drawn with the config's seed (a larger "
                          "k_random keeps the earlier draws)", range="[0, 1000]")
    paths: tuple[str, ...] = param(("triangle", "logo"), "entries of paths: that every grasp writes", min_length=1,
                                   distinct=True)
    ocp: dict[str, Scalar] = param(
        FrozenMap({"n_intervals": 16, "replay": False}),
        "overrides of the ocp block for the study's OCP (keys of ocp): a coarser OCP than the main one, for "
        "speed; with replay: true its MuJoCo replay gives the OCP's tip error; a config file merges into this map")
    compile: bool = param(False, "compile the study's OCP to C (one library per grasp and path, 15-100 s each; "
                          "interpreted is faster for the small study OCP, same numbers)")
    dense_dt_s: float = param(
        0.002, "sampling period of the OCP's dense trajectory for the metrics (the OCP stage samples at the control "
        "period; 2 ms changes the effort by about 1e-4 and the peak force by about 1 %)", unit="s", range="(0, 0.1]")
    min_margin_N: float = param(
        0.5, "the task optimum is the grasp of least OCP torque effort among those whose smallest friction margin "
        "is at least this on every path (and whose runs succeeded)", unit="N", range="[0, 100]")
    margin_from: Literal["hand_lp", "ocp"] = param(
        "hand_lp", "whose smallest friction margin the task optimum's constraint reads: the hand-mode RICH-LP run "
        "(the margin the grasp keeps under the per-step LP) or the OCP's plan (near 0 by design: least force puts "
        "the contacts near their cones, and negative between the collocation nodes of a coarse OCP)")

    def check(self) -> None:
        names = [f.name for f in dataclasses.fields(OcpConfig)]
        for key, value in self.ocp.items():
            if key not in names:
                raise ConfigError(f"ocp: unknown key '{key}'; allowed: keys of the ocp block: {', '.join(names)}")
            build(OcpConfig, {key: value}, "ocp")  # the value, through the ocp block's own checks


WritingBlock, PathEntry = _path_blocks()
DEFAULT_PATHS = (
    PathEntry(name="triangle", kind="triangle", side_mm=20.0),
    PathEntry(name="logo", kind="logo"),
)


@block
class SweepConfig:
    """Parameter sweep (rich_ocp/study/sweep.py, `snakemake sweep`): one grasp-quality job per grid point."""

    grid: dict[str, tuple[Scalar, ...]] = param(
        FrozenMap(),
        "the sweep's axes: dotted config key -> list of values; the points are every combination "
        "(the first key varies slowest), e.g. {friction.mu: [0.5, 1.0], pen.radius: [0.004, 0.005]}; "
        "keys of the blocks that the workspace and grasp stages read (with simulate, also the simulate "
        "stage's, paths excepted); empty: no sweep",
        min_length=1,
        distinct=True,
    )
    simulate: bool = param(
        False, "also run one writing simulation of `path` in `mode` per point and controller variant (rich, norich)"
    )
    path: str = param("triangle", "the entry of paths: that the sweep's simulations write")
    mode: Literal["object", "hand"] = param("object", "simulation mode of the sweep's simulations")
    max_points: int = param(1000, "largest number of grid points accepted", range="[1, 100000]")


@block
class Config:
    """rich_ocp configuration (all blocks)."""

    seed: int = param(0, "random seed of every stage", range="[0, inf)")
    hand: HandConfig = sub(HandConfig)
    pen: PenConfig = sub(PenConfig)
    paper: PaperConfig = sub(PaperConfig)
    friction: FrictionConfig = sub(FrictionConfig)
    workspace: WorkspaceConfig = sub(WorkspaceConfig)
    grasp: GraspConfig = sub(GraspConfig)
    wrench: WrenchConfig = sub(WrenchConfig)
    sim: SimConfig = sub(SimConfig)
    writing: WritingBlock = sub(WritingBlock)  # type: ignore[valid-type]
    ocp: OcpConfig = sub(OcpConfig)
    render: RenderConfig = sub(RenderConfig)
    disturbance: DisturbanceConfig = sub(DisturbanceConfig)
    robustness: RobustnessConfig = sub(RobustnessConfig)
    hypothesis: HypothesisConfig = sub(HypothesisConfig)
    claims: ClaimsConfig = sub(ClaimsConfig)
    grasp_task: GraspTaskConfig = sub(GraspTaskConfig)
    paths: tuple[PathEntry, ...] = param(  # type: ignore[valid-type]
        DEFAULT_PATHS,
        "writing paths: list of {name, kind, ...}; kinds triangle (side_mm), logo (height_mm, font), "
        "text (text, font, height_mm), svg (file, width_mm); all take duration_s or speed_mm_s, and fit "
        "(true: scale down into the writing area)",
        min_length=1,
    )
    sweep: SweepConfig = sub(SweepConfig)

    def check(self) -> None:
        names = [p.name for p in self.paths]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"paths: duplicate path name(s) {', '.join(dup)}; names must be distinct")
        # sweep.grid's keys and values are checked against the other blocks by
        # rich_ocp.study.sweep.plan (the Snakefile and `rich-ocp sweep-summary` call it)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists, str paths); blocks hidden by `restrict` are left out."""
        return to_dict(self)
