"""The simulation's data layout by name: log columns per mode, the layouts of the vectors an
actuation passes across its boundary, statuses, and the summary.

Every mode logs one row per control step into a preallocated structured array whose fields
are these names (:func:`log_dtype`); the per-step laws write their rows field by field by
name (``rich_ocp/sim/actuation.py`` assembles a row from a dict of expressions keyed by
these names), so a column is never addressed by position. The CSV
(``results/sim/<path>/<mode>_<variant>.csv``, ``docs/data.md``) holds the plan's rows
(``t ≥ 0``) and the :func:`csv_columns`; the internal columns (``INTERNAL``) are kept for the
monitors and the summary only.

The other vectors of an actuation (its state, reference rows, parameters and auxiliaries, the
LP's rows and solution, the sums of sensordata over the physics steps; ``sim/actuation.py``)
are flat float vectors too, and are read and written by field name through a :class:`Layout`
(each mode declares its own: ``hand_mode.STATE`` etc.); a wrong length or an unknown name
raises. The sizes of the layouts the C glue shares (:data:`LP_ROWS`, :data:`LP_SOLUTION`) are
also macros of ``native/lp.h``; a test checks they agree.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "Layout",
    "LayoutView",
    "LayoutError",
    "LP_ROWS",
    "LP_SOLUTION",
    "N_LP_ROWS",
    "WRENCH",
    "FREE_QPOS",
    "FREE_QVEL",
    "CONTACT_FRAME",
    "FINGER_JOINTS",
    "finger_joints",
    "finger_force",
    "TIP_REF",
    "PLAN_REF",
    "CONTROLLER_AUX",
    "xyz",
    "STATUS_CODES",
    "LP_STATUSES",
    "BASE_COLUMNS",
    "HAND_COLUMNS",
    "REPLAY_COLUMNS",
    "INTERNAL",
    "csv_columns",
    "log_columns",
    "log_dtype",
    "to_frame",
    "summarize",
]

# --------------------------------------------------------------------------------------
# Named layouts of flat vectors
# --------------------------------------------------------------------------------------
class LayoutError(ValueError):
    """A vector does not fit its layout (wrong length), or a field name is not in it."""


def _is_casadi(v) -> bool:
    return type(v).__module__.startswith("casadi")


class Layout:
    """The named fields of a flat float vector, in order, like a log row's columns.

    ``fields``: ``(name, shape)`` or ``(name, shape, order)`` with ``shape`` ``()`` (a scalar),
    ``n`` (a vector) or ``(rows, cols)`` (a matrix stored row by row, ``order`` ``"C"``, or
    column by column, ``"F"``). A field is read and written by name only (:meth:`get`,
    :meth:`set`, :meth:`view`, :meth:`pack`), on a numpy vector or table (the fields are
    along the last axis) or a CasADi column vector; a vector of another length and an unknown
    name raise :class:`LayoutError`."""

    def __init__(self, name: str, fields):
        self.name = str(name)
        self._fields: dict[str, tuple[int, tuple[int, ...], str]] = {}
        off = 0
        for spec in fields:
            fname, shape = spec[0], spec[1]
            order = spec[2] if len(spec) > 2 else "C"
            shape = (int(shape),) if isinstance(shape, int) else tuple(int(n) for n in shape)
            if fname in self._fields:
                raise LayoutError(f"layout {self.name!r}: field {fname!r} given twice")
            if order not in ("C", "F") or len(shape) > 2:
                raise LayoutError(f"layout {self.name!r}: field {fname!r}: shape {shape} / order {order!r} not "
                                  "supported (scalar, vector or matrix; order C or F)")
            self._fields[fname] = (off, shape, order)
            off += int(np.prod(shape, dtype=int))
        self.size = off

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, {self.size} entries: {', '.join(self._fields)})"

    def __len__(self) -> int:
        return self.size

    def __contains__(self, name: str) -> bool:
        return name in self._fields

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._fields)

    def extend(self, name: str, fields) -> Layout:
        """This layout followed by more fields."""
        return Layout(name, [(n, shape, order) for n, (_, shape, order) in self._fields.items()] + list(fields))

    def _field(self, name: str):
        if not isinstance(name, str):
            raise LayoutError(f"layout {self.name!r} is read by field name, not by position: {name!r}")
        try:
            return self._fields[name]
        except KeyError:
            raise LayoutError(f"layout {self.name!r} has no field {name!r}; its fields: "
                              f"{', '.join(self._fields)}") from None

    def offset(self, name: str) -> int:
        return self._field(name)[0]

    def shape(self, name: str) -> tuple[int, ...]:
        return self._field(name)[1]

    def width(self, name: str) -> int:
        """The number of entries of field ``name``."""
        return int(np.prod(self._field(name)[1], dtype=int))

    def __getitem__(self, name: str) -> slice:
        """The entries of field ``name`` (for the columns of a numpy table: ``table[:, L[name]]``)."""
        off = self._field(name)[0]
        return slice(off, off + self.width(name))

    def check(self, vec, what: str = "") -> None:
        """Raise :class:`LayoutError` unless ``vec`` (numpy: its last axis) has the layout's length."""
        n = int(vec.numel()) if _is_casadi(vec) else int(np.shape(vec)[-1]) if np.ndim(vec) else 1
        if n != self.size:
            raise LayoutError(f"{what or 'a vector'} has {n} entries, layout {self.name!r} has {self.size}: "
                              f"{', '.join(self._fields)}")

    def get(self, vec, name: str, offset: int = 0):
        """Field ``name`` of ``vec`` (numpy: a view; scalars as such, matrices in their shape)."""
        off, shape, order = self._field(name)
        lo, hi = offset + off, offset + off + self.width(name)
        if _is_casadi(vec):
            v = vec[lo:hi]
            if len(shape) == 2:
                import casadi as ca

                r, c = shape
                return ca.reshape(v, r, c) if order == "F" else ca.reshape(v, c, r).T
            return v[0] if shape == () else v
        vec = np.asarray(vec)
        v = vec[..., lo:hi]
        if shape == ():
            return v[..., 0]
        if len(shape) == 2:
            return v.reshape(vec.shape[:-1] + shape, order=order)
        return v

    def rows(self, vec, name: str) -> list:
        """The rows of the row-major matrix field ``name`` (CasADi: as column vectors)."""
        off, shape, order = self._field(name)
        if len(shape) != 2 or order != "C":
            raise LayoutError(f"layout {self.name!r}: field {name!r} is not a row-major matrix")
        r, c = shape
        return [vec[off + i * c:off + (i + 1) * c] if _is_casadi(vec) else np.asarray(vec)[..., off + i * c:off + (i + 1) * c]
                for i in range(r)]

    def set(self, vec: np.ndarray, name: str, value, offset: int = 0) -> None:
        """Write field ``name`` of the numpy vector or table ``vec`` (matrices in their shape or flat)."""
        off, shape, order = self._field(name)
        n = self.width(name)
        value = np.asarray(value, dtype=float)
        if len(shape) == 2 and value.shape[-2:] == shape:
            value = value.reshape(value.shape[:-2] + (n,), order=order)
        elif value.ndim and value.shape[-1] != n and shape != ():
            raise LayoutError(f"layout {self.name!r}: field {name!r} takes {n} entries, got shape {value.shape}")
        if shape == ():
            vec[..., offset + off] = value
        else:
            vec[..., offset + off:offset + off + n] = value

    def replace(self, vec, values: dict):
        """``vec`` with the fields in ``values`` replaced (CasADi: a new vector; numpy: a copy)."""
        self.check(vec, f"the {self.name} vector")
        return self.pack({n: values[n] if n in values else vec[self[n]] for n in self._fields} | values)

    def view(self, vec, offset: int = 0) -> LayoutView:
        """``vec`` read (and, numpy, written) by field name: ``view["q_ref"]``; ``offset``: where the
        layout starts in ``vec`` (then ``vec`` may be longer)."""
        if offset == 0:
            self.check(vec, f"the {self.name} vector")
        return LayoutView(self, vec, offset)

    def zeros(self, *lead: int) -> np.ndarray:
        """A zero vector (or a table with leading dimensions ``lead``) of this layout."""
        return np.zeros(tuple(lead) + (self.size,))

    def pack(self, values: dict):
        """The vector of all fields from ``values`` keyed by field name (CasADi if any value is;
        a list of pieces is stacked; matrices in their storage order). A missing, unknown or
        wrongly sized field raises."""
        missing = [n for n in self._fields if n not in values]
        unknown = [n for n in values if n not in self._fields]
        if missing or unknown:
            raise LayoutError(f"layout {self.name!r}: " + "; ".join(
                ([f"missing fields {', '.join(missing)}"] if missing else [])
                + ([f"unknown fields {', '.join(unknown)}"] if unknown else [])))
        symbolic = any(_is_casadi(v) or (isinstance(v, (list, tuple)) and any(_is_casadi(x) for x in v))
                       for v in values.values())
        parts = []
        for name, (_, shape, order) in self._fields.items():
            v, n = values[name], self.width(name)
            if symbolic:
                import casadi as ca

                if isinstance(v, (list, tuple)):
                    v = ca.vertcat(*v)
                v = ca.SX(v) if not _is_casadi(v) else v
                if len(shape) == 2 and (v.size1(), v.size2()) == shape:
                    v = ca.reshape(v, n, 1) if order == "F" else ca.reshape(v.T, n, 1)
                got = int(v.numel())
            else:
                v = np.asarray(v, dtype=float)
                v = v.reshape(-1, order=order) if len(shape) == 2 else v.reshape(-1)
                got = v.size
            if got != n:
                raise LayoutError(f"layout {self.name!r}: field {name!r} takes {n} entries, got {got}")
            parts.append(v)
        if symbolic:
            import casadi as ca

            return ca.vertcat(*parts)
        return np.concatenate(parts) if parts else np.zeros(0)


class LayoutView:
    """A vector (or numpy table) read and written by its layout's field names (:meth:`Layout.view`)."""

    def __init__(self, layout: Layout, vec, offset: int = 0):
        self.layout, self.vec, self.offset = layout, vec, int(offset)

    def __getitem__(self, name: str):
        return self.layout.get(self.vec, name, self.offset)

    def __setitem__(self, name: str, value) -> None:
        if _is_casadi(self.vec):
            raise LayoutError(f"layout {self.layout.name!r}: a CasADi vector is built with Layout.pack, not written")
        self.layout.set(self.vec, name, value, self.offset)

    def rows(self, name: str) -> list:
        if self.offset:
            raise LayoutError(f"layout {self.layout.name!r}: rows() of a view at an offset")
        return self.layout.rows(self.vec, name)


N_LP_ROWS = 18
"""Rows of the per-step force LP (6 per contact: the normal-force bounds and the friction pyramid)."""
LP_ROWS = Layout("LP rows", [("M", (N_LP_ROWS, 3)), ("b", N_LP_ROWS)])
"""``lp_rows``'s first output: the LP ``M λ − W d ≥ b`` as ``M`` (row-major) then ``b``
(``native/lp.h``: ``RICH_LP_NLAM`` columns of ``M``)."""
LP_SOLUTION = Layout("LP solution", [("lam", 3), ("d", ())])
"""The LP's solution ``x = (λ, d)`` (``command``'s ``lp`` input; ``native/lp.h``: ``RICH_LP_NX``,
``RICH_LP_D``)."""
WRENCH = Layout("wrench", [("force", 3), ("torque", 3)])
"""A wrench ``[f; τ]`` (MuJoCo's ``xfrc_applied`` of a body: ``command``'s ``xfrc`` output)."""
FREE_QPOS = Layout("free joint qpos", [("pos", 3), ("quat", 4)])
"""A free joint's entries of ``qpos`` (from its ``jnt_qposadr``): position and quaternion ``(w, x, y, z)``."""
FREE_QVEL = Layout("free joint qvel", [("linvel", 3), ("angvel", 3)])
"""A free joint's entries of ``qvel`` (from its ``jnt_dofadr``): linear velocity (world) and
angular velocity (body frame)."""
CONTACT_FRAME = Layout("contact frame", [("normal", ()), ("tangent1", ()), ("tangent2", ())])
"""A vector in MuJoCo's contact frame ``[n, t1, t2]`` (a contact sensor's force or velocity with ``maxforce``)."""
FINGER_JOINTS = 4
"""Joints per writing finger: a vector of the 12 writing joints is the fingers' blocks, in order."""


def finger_joints(i: int) -> slice:
    """Finger ``i``'s block of a vector of the writing joints (:data:`FINGER_JOINTS` each)."""
    return slice(FINGER_JOINTS * i, FINGER_JOINTS * (i + 1))


def finger_force(i: int) -> slice:
    """Finger ``i``'s force in a vector of the three fingertip forces (``f1x .. f3z``)."""
    return slice(3 * i, 3 * (i + 1))


TIP_REF = Layout("tip reference", [("p", 3), ("v", 3), ("a", 3), ("pen_down", ()), ("t", ()), ("writing", ())])
"""The first fields of every mode's reference row: the desired tip position, velocity and
acceleration, the pen-down flag, plan time (negative while settling) and the writing flag (1
from the plan's first step)."""
PLAN_REF = TIP_REF.extend("plan reference", [("w_add", 6), ("f_ext", 6)])
"""The reference row of the LP modes (object, hand) before their own fields: :data:`TIP_REF`, an
extra demand added to ``w_d`` (tests) and an external wrench on the pen about its COM
(disturbances)."""
CONTROLLER_AUX = Layout("controller aux", [
    ("f0", 9), ("Nf", (9, 3), "F"), ("w_d", 6), ("xi", ()), ("tip", 3), ("C", (3, 3)), ("p_r", 3), ("x_o", 3),
    ("rich_sign", ()),
])
"""What the LP modes' ``lp_rows`` hand to their ``command`` from the controller's graph
(:func:`rich_ocp.sim.controller.fused_graph`): the least-norm forces ``f0`` and the internal-force
basis ``Nf`` (``f = f0 + Nf λ``), the desired wrench, the predicted palm force, the tip, the
contact points (rows), the palm point and direction and the sign of ``x_oᵀ F_d`` (RICH active
when positive)."""


STATUS_CODES = {"ok": 0, "dropped": 2, "slip": 3, "unstable": 4}
"""Run status -> exit/status code (``summary['status_code']``; the CLI exits 3 when not 0)."""

LP_STATUSES = ("optimal", "relaxed", "fallback", "failed", "tie_break_failed")
"""Per-step LP status by code 0..4 (``lp_status`` column; see :mod:`rich_ocp.sim.lp`): 4 = the
tie-break (``sim.lp_tie_break``) failed and the LP's own optimum was kept."""


def xyz(prefix: str, suffix: str = "") -> list[str]:
    """The three column names ``<prefix>x<suffix>``, ``..y..``, ``..z..`` of a 3-vector."""
    return [f"{prefix}{a}{suffix}" for a in "xyz"]


BASE_COLUMNS: tuple[str, ...] = tuple(
    ["t"] + xyz("tip_des_") + xyz("tip_") + ["pen_down"]
    + [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"] + xyz("com_")
    + [f"wd{k}" for k in range(6)] + ["xi_pred", "xi_meas"]
    + [f"f{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["f1", "f2", "f3"]
    + [f"fm{i}{a}" for i in (1, 2, 3) for a in "xyz"] + ["fm1", "fm2", "fm3"]
    + ["d", "lp_status"] + [f"tau{k}" for k in range(12)]
    + xyz("pr_") + xyz("xo_")
    + xyz("paper_model_") + xyz("paper_") + xyz("other_") + xyz("inertial_")
)
"""Columns of every mode (object mode's CSV): the controller's geometry of the row included
(``pr_*``: the palm contact point ``p_r``, ``xo_*``: the object frame's ``x_o``), so that a row's
``xi_pred`` and ``G_f f = w̃`` can be recomputed from the row alone; then the pen's force
balance over the physics step(s) of ``xi_meas`` (``paper_model_*``: the paper force ``f_e`` that
``w_d`` assumes; ``paper_*``, ``other_*``: the measured forces of the paper and of the hand's
other contacts; ``inertial_*``: ``m (a − g)`` from the pen's measured acceleration), so that
``xi_meas − xi_pred`` can be taken apart from the row alone (:mod:`rich_ocp.study.xi_balance`)."""

HAND_COLUMNS: tuple[str, ...] = ("slip1", "slip2", "slip3", "drift1", "drift2", "drift3", "n_contacts",
                                 "link_force")
"""Hand mode's extra columns (after :data:`BASE_COLUMNS`)."""

REPLAY_COLUMNS: tuple[str, ...] = ("n_contacts", "link_force", "tau_ff_norm", "tau_fb_norm", "squeeze_N")
"""The OCP replay's extra columns."""

INTERNAL: tuple[str, ...] = ("writing", "rich_active", "clipped", "flags", "axis_err", "palm_gap",
                             "ik_residual", "ctrl_us", "cmd_us", "phys_us")
"""Columns for the monitors and the summary, not written to the CSV: ``writing`` (1 from the
plan's first step, 0 while settling; settling rows have ``t < 0``), ``rich_active`` (``x_oᵀ F_d > 0``),
``clipped`` (a torque hit the actuator range), ``flags`` (the physics step's instability bits),
``axis_err`` and ``palm_gap`` [m] (object mode's drop criteria), ``ik_residual`` [m] (object
mode's IK posture on its update steps), and the step's timing [µs, wall]:
``ctrl_us`` the controller (desired wrench, RICH, LP), ``cmd_us`` the whole command (controller,
IK, torques, log row), ``phys_us`` the physics steps."""


def csv_columns(mode: str) -> list[str]:
    """Columns of ``<mode>_<variant>.csv`` (docs/data.md)."""
    if mode == "object":
        return list(BASE_COLUMNS)
    if mode == "hand":
        return list(BASE_COLUMNS + HAND_COLUMNS)
    if mode == "replay":
        return list(BASE_COLUMNS + REPLAY_COLUMNS)
    raise ValueError(f"mode {mode!r} is not one of: object, hand, replay")


def log_columns(mode: str) -> list[str]:
    return csv_columns(mode) + list(INTERNAL)


def log_dtype(mode: str) -> np.dtype:
    """Structured dtype of the log: one float64 field per :func:`log_columns` name."""
    return np.dtype([(c, np.float64) for c in log_columns(mode)])


def to_frame(log: np.ndarray, mode: str, rows: slice | np.ndarray | None = None):
    """The CSV table (pandas) of a structured log: ``lp_status`` as names, ``pen_down`` bool."""
    import pandas as pd

    sel = log if rows is None else log[rows]
    cols = csv_columns(mode)
    flat = sel.view(np.float64).reshape(len(sel), -1)[:, :len(cols)] if len(sel) else np.zeros((0, len(cols)))
    df = pd.DataFrame(flat, columns=cols)
    codes = df["lp_status"].to_numpy()
    df["lp_status"] = np.array([LP_STATUSES[int(c)] if np.isfinite(c) else "failed" for c in codes], dtype=object)
    df["pen_down"] = df["pen_down"].to_numpy() > 0.5
    return df


def summarize(df, rich_active=None, ctrl_us=None) -> dict[str, Any]:
    """Run statistics of a CSV table (docs/data.md ``<mode>_<variant>_summary.json``)."""
    out: dict[str, Any] = {}
    pen = df["pen_down"].to_numpy(bool)
    des = df[["tip_des_x", "tip_des_y", "tip_des_z"]].to_numpy()
    act = df[["tip_x", "tip_y", "tip_z"]].to_numpy()
    err = np.linalg.norm(act - des, axis=1) * 1e3
    e = err[pen]
    out["rms_tip_error_mm"] = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
    out["max_tip_error_mm"] = float(np.max(e)) if e.size else float("nan")
    out["rms_tip_error_all_mm"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    ftot = df[["f1", "f2", "f3"]].to_numpy().sum(axis=1)
    out["mean_total_force_N"] = float(np.mean(ftot)) if ftot.size else float("nan")
    out["peak_total_force_N"] = float(np.max(ftot)) if ftot.size else float("nan")
    if rich_active is None:
        rich_active = df["xi_pred"].to_numpy() > 0
    ra = np.asarray(rich_active, bool)
    out["rich_active_fraction"] = float(np.mean(ra)) if ra.size else float("nan")
    out["mean_total_force_rich_active_N"] = float(np.mean(ftot[ra])) if ra.any() else float("nan")
    st = df["lp_status"].astype(str).to_numpy()
    counts = {k: int(np.sum(st == k)) for k in LP_STATUSES}
    out["lp_status_counts"] = counts
    out["lp_fallbacks"] = int(len(st) - counts["optimal"])
    xp, xm = df["xi_pred"].to_numpy(), df["xi_meas"].to_numpy()
    sel = ra & np.isfinite(xm)
    out["xi_pred_mean_N"] = float(np.mean(xp[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_N"] = float(np.mean(xm[sel])) if sel.any() else float("nan")
    out["xi_meas_mean_all_N"] = float(np.nanmean(xm)) if xm.size else float("nan")
    if sel.sum() > 2 and np.std(xp[sel]) > 0 and np.std(xm[sel]) > 0:
        out["xi_corr"] = float(np.corrcoef(xp[sel], xm[sel])[0, 1])
        out["xi_rms_diff_N"] = float(np.sqrt(np.mean((xp[sel] - xm[sel]) ** 2)))
    else:
        out["xi_corr"] = float("nan")
        out["xi_rms_diff_N"] = float("nan")
    dd = df["d"].to_numpy()
    out["d_min"] = float(np.nanmin(dd)) if np.isfinite(dd).any() else float("nan")
    if ctrl_us is not None and len(ctrl_us):
        out["control_us_median"] = float(np.median(ctrl_us))
        out["control_us_p95"] = float(np.percentile(ctrl_us, 95))
    out["steps"] = int(len(df))
    return out
