"""Common-workspace search and pen registration (paper Sec. III-A, Fig. 4).

Steps (all in the world = palm frame, SI units):

1. **Uniform joint-space samples** of the writing fingers: a full grid over each joint's
   Table-I range with step ``workspace.step_deg`` (both ends included), fingertip sphere
   centres by vectorised forward kinematics.
2. **Voxel tessellation**: cubic cells of edge ``workspace.cell_mm`` aligned with the world
   origin (a fingertip within ``VOXEL_BAND`` below a boundary counts in the cell above: many
   lie on a boundary exactly); the *common workspace* is the set of cells that hold at least
   one sample of every writing finger; its *centre* is the centroid of those cells' centres.
3. **Pen registration** (``docs/conventions.md``, "Pen registration"): the internal link is
   a sphere (radius ``R``) on the palm, centred at the internal finger's base joint ``k``.
   The pen axis passes through the workspace centre ``c`` and touches that sphere
   tangentially, i.e. it passes through
   ``p_r + r n_r`` where ``p_r = k + R n_r`` lies on the sphere and ``n_r`` (its outward
   normal) is perpendicular to the axis; so ``p_r`` lies exactly on the pen surface. Of the
   circle of such tangent lines, the one whose ``n_r`` is closest to
   ``hand.internal_normal_hint`` is taken. ``z_o`` (``pen_axis``) points from the tip
   towards ``p_r``; ``x_o = -n_r``. The tip lies ``pen.tip_offset`` beyond ``c`` (on the far
   side of the fingertips from ``p_r``); the pen is a uniform cylinder, so its centre of mass
   is half its length from the tip.
4. **Nominal contacts** (Fig. 4(d)): for each writing finger a point on the pen surface, at
   angle ``theta`` about ``z_o`` (from ``x_o`` towards ``y_o``) and axial offset ``s`` from
   the workspace centre, chosen closest to the side of the pen that the finger's workspace
   faces, such that the fingertip sphere (centre ``axis + (r + r_tip) e_r``) is reachable by
   inverse kinematics within the joint limits (residual < ``IK_TOL`` = 1e-9 m) and the three
   fingertip spheres do not overlap (:func:`nominal_contacts`).

Every accept/reject test above (grid end, voxel, nearness, overlap, reachability, the order
of equally cheap candidates) is decided with a stated band on the accepting side
(:mod:`rich_ocp.core.decide`; ``docs/conventions.md``, "Decisions and tolerances"); the
registration's ``decisions`` records the bands and how many values fell inside each.

Outputs (``run``), schema in ``docs/data.md``:
``samples.csv`` (finger, q1..q4 [rad], x, y, z [m]), ``common_cells.csv`` (x, y, z [m] cell
centres, and per-finger sample counts), ``registration.json``.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from rich_ocp.core.decide import at_least, below, floor_div
from rich_ocp.core.errors import UserError
from rich_ocp.model.hand import (
    HandDescription,
    fk_tip_batch,
    ik_tip,
    hand_description,
)
from rich_ocp.core.io import to_jsonable
from rich_ocp.model.registration import Registration

log = logging.getLogger(__name__)

IK_TOL = 1e-9  # m, accepted IK residual of a nominal contact (the acceptance bound is 1e-6)
# Bands of the accept/reject tests (rich_ocp.core.decide; docs/conventions.md, "Decisions and
# tolerances"). A regular joint grid puts many fingertips exactly on cell boundaries (a
# finger whose base lies on a coordinate plane, at zero abduction) and others within 1e-13 m
# of one; 1 nm is 10^4 times that, and 10^5 times below the smallest allowed cell (0.5 mm).
GRID_BAND = 1e-9     # joint steps: a range within this of a whole number of steps ends exactly on its upper limit
VOXEL_BAND = 1e-9    # m: a fingertip within this below a cell boundary belongs to the cell above
LENGTH_BAND = 1e-9   # m: the nominal-contact distance tests (fingertip overlap, nearness) accept within this
IK_BAND = 1e-11      # m: IK residual < IK_TOL + IK_BAND is reachable (1 % of IK_TOL; 100 times the 1e-13 m a 1e-12 relative change moves a target)
COST_BAND = 1e-9     # m: nominal-contact candidates whose costs differ by less than this are tried in grid order


def decision_bands() -> dict[str, float]:
    """The bands of the stage's accept/reject tests (``registration.json`` ``decisions.bands``)."""
    return {"grid_steps": GRID_BAND, "voxel_m": VOXEL_BAND, "length_m": LENGTH_BAND, "ik_residual_m": IK_BAND,
            "cost_m": COST_BAND}


class WorkspaceError(UserError):
    """The workspace search or the registration cannot be carried out for this input."""


# --------------------------------------------------------------------------------------
# 1-2. Samples and the common workspace
# --------------------------------------------------------------------------------------


def joint_grid(limits: np.ndarray, step: float) -> np.ndarray:
    """All grid configurations (N,4) over the joint ranges, lower ends included.

    Each axis runs from its lower limit in whole steps, ``n = floor(range/step)`` of them;
    a range within ``GRID_BAND`` steps of a whole number of steps ends exactly on its upper
    limit (``linspace(lo, hi, n + 1)``), so that the limit is sampled whatever the rounding
    of ``range/step``. A range shorter than one step gets its two ends."""
    axes = []
    for lo, hi in limits:
        u = (hi - lo) / step
        n = max(1, int(np.floor(u + GRID_BAND)))
        on_limit = abs(u - n) <= GRID_BAND or u < 1.0
        axes.append(np.linspace(lo, hi, n + 1) if on_limit else np.linspace(lo, lo + n * step, n + 1))
    return np.array(list(itertools.product(*axes)), dtype=float)


def sample_workspace(desc: HandDescription, fingers: Sequence[str], step: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Joint grid samples and fingertip positions per finger: {finger: (Q (N,4), P (N,3))}."""
    out = {}
    for f in fingers:
        Q = joint_grid(desc.finger(f).limits, step)
        out[f] = (Q, fk_tip_batch(desc, f, Q))
    return out


def voxel_keys(P: np.ndarray, cell: float) -> np.ndarray:
    """Integer cell indices (N,3) of points P (N,3): ``floor(P / cell)``, a point within
    ``VOXEL_BAND`` below a boundary counted in the cell above."""
    return floor_div(P, cell, VOXEL_BAND)[0]


def voxel_band(P: np.ndarray, cell: float) -> np.ndarray:
    """(N,) True where a point lies within ``VOXEL_BAND`` of a cell boundary in any coordinate."""
    return floor_div(P, cell, VOXEL_BAND)[1].any(axis=-1)


def common_workspace(points: dict[str, np.ndarray], cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells holding samples of every finger (cells by :func:`voxel_keys`).

    Returns (centres (M,3), counts (M, n_fingers)) sorted by cell index (deterministic)."""
    names = list(points)
    per = []
    for f in names:
        keys, cnt = np.unique(voxel_keys(points[f], cell), axis=0, return_counts=True)
        per.append({tuple(k): int(c) for k, c in zip(keys, cnt)})
    common = set(per[0])
    for d in per[1:]:
        common &= set(d)
    keys = np.array(sorted(common), dtype=np.int64).reshape(-1, 3)
    counts = np.array([[d[tuple(k)] for d in per] for k in keys], dtype=int).reshape(-1, len(names))
    return (keys + 0.5) * cell, counts


# --------------------------------------------------------------------------------------
# 3. Pen registration
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PenGeometry:
    length: float
    radius: float
    mass: float
    tip_offset: float


def register_pen(desc: HandDescription, center: np.ndarray, pen: PenGeometry, normal_hint: Sequence[float]) -> dict:
    """Place the pen axis through ``center`` tangent to the internal-link sphere (see module doc)."""
    k = desc.internal_center
    R = desc.internal_radius
    rho = R + pen.radius
    d = np.asarray(center, float) - k
    D = float(np.linalg.norm(d))
    if D <= rho * 1.05:
        raise WorkspaceError(
            f"registration: the workspace centre is {D * 1000:.1f} mm from the internal link, "
            f"closer than internal radius + pen radius ({rho * 1000:.1f} mm)"
        )
    e = d / D
    h = np.asarray(normal_hint, float)
    m = h - np.dot(h, e) * e
    if np.linalg.norm(m) < 1e-9:
        raise WorkspaceError("hand.internal_normal_hint: must not be parallel to the line from the internal link to the workspace centre")
    m /= np.linalg.norm(m)
    n_r = (rho / D) * e + np.sqrt(1.0 - (rho / D) ** 2) * m
    p_r = k + R * n_r
    a = p_r + pen.radius * n_r  # on the axis, closest to p_r
    z_o = (a - center) / np.linalg.norm(a - center)
    x_o = -n_r - np.dot(-n_r, z_o) * z_o
    x_o /= np.linalg.norm(x_o)
    y_o = np.cross(z_o, x_o)
    tip = np.asarray(center, float) - pen.tip_offset * z_o
    tip_to_pr = float(np.dot(a - tip, z_o))
    if pen.length <= tip_to_pr:
        raise WorkspaceError(
            f"pen.length: {pen.length} m is too short to reach the internal contact "
            f"({tip_to_pr:.4f} m from the tip); allowed: > {tip_to_pr:.4f}"
        )
    com = tip + 0.5 * pen.length * z_o
    return {
        "p_r": p_r,
        "n_r": n_r,
        "x_o": x_o,
        "y_o": y_o,
        "z_o": z_o,
        "pen_axis": z_o,
        "axis_point_r": a,
        "workspace_center": np.asarray(center, float),
        "pen_tip": tip,
        "pen_com": com,
        "pen_back": tip + pen.length * z_o,
        "pen_radius": pen.radius,
        "pen_length": pen.length,
        "pen_mass": pen.mass,
        "tip_to_pr": tip_to_pr,
        "com_to_pr": float(np.dot(a - com, z_o)),
        "internal_link_center": k,
        "internal_link_radius": R,
    }


# --------------------------------------------------------------------------------------
# 4. Nominal contacts
# --------------------------------------------------------------------------------------


def surface_point(reg: dict, theta: float, s: float, offset: float = 0.0) -> np.ndarray:
    """Point at angle ``theta`` (from x_o towards y_o) and axial offset ``s`` from the workspace
    centre, at distance ``pen_radius + offset`` from the axis."""
    e_r = np.cos(theta) * reg["x_o"] + np.sin(theta) * reg["y_o"]
    return reg["workspace_center"] + s * reg["z_o"] + (reg["pen_radius"] + offset) * e_r


NEAR_RADIUS = 0.04   # m: the samples within this of the workspace centre set a finger's preferred side
REACH_RADIUS = 0.02  # m: a contact farther than this from every sample of the finger is not tried
AXIAL_STEP = 0.0025  # m: axial spacing of the nominal-contact candidates
ANGLE_STEP_DEG = 5.0  # deg: angular spacing of the nominal-contact candidates
MAX_IK_TRIES = 400   # IK attempts per finger before the search gives up


def preferred_angle(reg: dict, P: np.ndarray, radius: float = NEAR_RADIUS) -> tuple[float, int]:
    """Angle about the pen axis of the side the finger's workspace faces: the mean direction,
    perpendicular to the axis, from the axis to the finger's samples within ``radius`` of the
    centre (within ``radius + LENGTH_BAND``: the band on the including side).

    Returns ``(angle, n_in_band)``, the number of samples within the band of ``radius``."""
    c = reg["workspace_center"]
    z = reg["z_o"]
    rel = P - c
    inside, band = below(np.linalg.norm(rel, axis=1), radius, LENGTH_BAND)
    near = rel[inside]
    if len(near) == 0:
        near = rel
    perp = near - np.outer(near @ z, z)
    v = perp.mean(axis=0)
    return float(np.arctan2(v @ reg["y_o"], v @ reg["x_o"])), int(np.count_nonzero(band))


def order_by_cost(cost: np.ndarray, band: float) -> tuple[np.ndarray, int]:
    """Indices of ``cost`` in increasing order, costs that tie within ``band`` in index order.

    Walking the sorted costs, each group starts at the cheapest item not yet taken and holds
    every item whose cost is within ``band`` of it; a group is taken in index order. Returns
    ``(order, n_tied)``: ``n_tied`` items lay in a group of more than one."""
    cost = np.asarray(cost, dtype=float)
    srt = np.argsort(cost, kind="stable")
    out = []
    n_tied = 0
    i = 0
    while i < srt.size:
        j = i + 1
        while j < srt.size and cost[srt[j]] <= cost[srt[i]] + band:
            j += 1
        group = np.sort(srt[i:j])
        if group.size > 1:
            n_tied += group.size
        out.append(group)
        i = j
    return (np.concatenate(out) if out else srt), n_tied


def nominal_contacts(
    desc: HandDescription,
    reg: dict,
    samples: dict[str, tuple[np.ndarray, np.ndarray]],
    fingers: Sequence[str],
    axial_span: float = 0.02,
    clearance: float = 0.001,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, int]]:
    """Choose one reachable, non-overlapping contact per finger (see module doc).

    Candidates: angles every ``ANGLE_STEP_DEG`` about the axis and axial offsets every
    ``AXIAL_STEP`` within ``±axial_span``, tried in the order of their cost (angular deviation
    from the finger's preferred side as arc length at the fingertip radius, plus the axial
    offset; costs within ``COST_BAND`` in grid order). A candidate is skipped when its
    fingertip sphere overlaps one chosen earlier (centre distance below ``2 r_tip +
    clearance − LENGTH_BAND``) or when it lies more than ``REACH_RADIUS + LENGTH_BAND``
    from every sample; the first whose IK residual is below ``IK_TOL + IK_BAND`` is taken,
    IK started from the nearest sample (equally near within ``LENGTH_BAND``: the lowest
    sample index).

    Returns (contacts (3,3) on the pen surface, q (3,4), angles (3,2) = (theta, s), and the
    numbers of values that fell inside each band, ``in_band_*``)."""
    from scipy.spatial import cKDTree

    r_off = desc.tip_radius
    thetas = np.deg2rad(ANGLE_STEP_DEG * np.arange(-180.0 / ANGLE_STEP_DEG, 180.0 / ANGLE_STEP_DEG))
    n_ax = int(round(axial_span / AXIAL_STEP))
    ss = AXIAL_STEP * np.arange(-n_ax, n_ax + 1)          # exactly symmetric about 0
    th_grid, s_grid = np.meshgrid(thetas, ss, indexing="ij")
    th_grid, s_grid = th_grid.ravel(), s_grid.ravel()
    bands = {"in_band_near_radius": 0, "in_band_cost_order": 0, "in_band_overlap": 0, "in_band_reach_radius": 0,
             "in_band_nearest_sample": 0, "in_band_ik_residual": 0}
    chosen_centres: list[np.ndarray] = []
    contacts, qs, params = [], [], []
    for f in fingers:
        Q, P = samples[f]
        tree = cKDTree(P)
        th0, nb = preferred_angle(reg, P)
        bands["in_band_near_radius"] += nb
        dth = np.angle(np.exp(1j * (th_grid - th0)))
        cost = np.abs(dth) * (reg["pen_radius"] + r_off) + np.abs(s_grid)
        order, _ = order_by_cost(cost, COST_BAND)
        found = None
        n_ik = 0
        tried: list[int] = []
        for c in order:
            th, s = float(th_grid[c]), float(s_grid[c])
            tried.append(int(c))
            centre = surface_point(reg, th, s, r_off)
            if chosen_centres:
                gap = np.linalg.norm(np.array(chosen_centres) - centre, axis=1)
                clear, band = at_least(gap, 2 * r_off + clearance, LENGTH_BAND)
                bands["in_band_overlap"] += int(np.count_nonzero(band))
                if not clear.all():
                    continue
            dist, idx = tree.query(centre, k=2)
            near, band = below(dist[0], REACH_RADIUS, LENGTH_BAND)
            bands["in_band_reach_radius"] += int(band)
            if not near:  # far from every sample: cannot be reached
                continue
            if dist[1] <= dist[0] + LENGTH_BAND:          # equally near samples: the lowest index
                bands["in_band_nearest_sample"] += 1
                idx = min(idx[0], idx[1])
            else:
                idx = idx[0]
            q, res = ik_tip(desc, f, centre, q0=Q[idx], restarts=2)
            n_ik += 1
            ok, band = below(res, IK_TOL, IK_BAND)
            bands["in_band_ik_residual"] += int(band)
            if ok:
                found = (th, s, centre, q)
                break
            if n_ik > MAX_IK_TRIES:
                break
        if found is None:
            raise WorkspaceError(
                f"registration: no reachable contact on the pen for finger {f!r} near the workspace centre"
            )
        # the tried candidates whose cost ties another within the band (their order was set by the grid)
        tc = cost[tried]
        bands["in_band_cost_order"] += int(np.count_nonzero(
            (np.abs(tc[:, None] - cost[None, :]) <= COST_BAND).sum(axis=1) > 1))
        th, s, centre, q = found
        chosen_centres.append(centre)
        contacts.append(surface_point(reg, th, s, 0.0))
        qs.append(q)
        params.append((th, s))
    return np.array(contacts), np.array(qs), np.array(params), bands


def paper_plane_normal(reg: dict, normal: Sequence[float] | None, tilt: float) -> np.ndarray:
    """The paper normal (unit, towards the pen).

    Given explicitly, it is normalised. Otherwise it is derived from the registered pen:
    ``n = cos(tilt) z_o + sin(tilt) n_r``: the pen makes the angle ``tilt`` with the normal and
    leans so that the palm contact is on the paper's side of the pen (``x_o . n < 0``, as
    when a person writes: pressing the tip onto the paper levers the pen's back end against
    the web of the hand, the case in which RICH acts)."""
    if normal is not None:
        n = np.asarray(normal, float)
        if np.linalg.norm(n) < 1e-12:
            raise WorkspaceError("paper.normal: must be non-zero")
        n = n / np.linalg.norm(n)
        if n @ reg["z_o"] <= 0:
            raise WorkspaceError(
                f"paper.normal: {np.round(n, 3).tolist()} points away from the pen "
                "(its dot product with the pen axis must be > 0)"
            )
        return n
    n = np.cos(tilt) * np.asarray(reg["z_o"]) + np.sin(tilt) * np.asarray(reg["n_r"])
    return n / np.linalg.norm(n)


# --------------------------------------------------------------------------------------
# Stage
# --------------------------------------------------------------------------------------


def compute(
    desc: HandDescription,
    fingers: Sequence[str],
    step: float,
    cell: float,
    pen: PenGeometry,
    normal_hint: Sequence[float],
    paper_normal: Sequence[float] | None = None,
    paper_tilt: float = np.deg2rad(45.0),
) -> dict:
    """The whole stage as data: samples, common cells, registration (no I/O)."""
    t0 = time.perf_counter()
    samples = sample_workspace(desc, fingers, step)
    t1 = time.perf_counter()
    centres, counts = common_workspace({f: samples[f][1] for f in fingers}, cell)
    if len(centres) == 0:
        raise WorkspaceError(
            f"workspace: the fingers {', '.join(fingers)} have no common cell at "
            f"workspace.step_deg={np.rad2deg(step):g}, workspace.cell_mm={cell * 1000:g}; "
            "use a smaller step or larger cells"
        )
    center = centres.mean(axis=0)
    t2 = time.perf_counter()
    reg = register_pen(desc, center, pen, normal_hint)
    contacts, q, params, bands = nominal_contacts(desc, reg, samples, fingers)
    bands = {"in_band_voxel": int(sum(np.count_nonzero(voxel_band(samples[f][1], cell)) for f in fingers)), **bands}
    t3 = time.perf_counter()
    reg.update(
        fingers=list(fingers),
        joint_names=[list(desc.finger(f).joint_names) for f in fingers],
        nominal_contacts=contacts,
        nominal_fingertip_centres=np.array([fk_tip_batch(desc, f, q[i][None])[0] for i, f in enumerate(fingers)]),
        nominal_q=q,
        nominal_theta=params[:, 0],
        nominal_axial=params[:, 1],
        tip_radius=desc.tip_radius,
        n_samples={f: int(len(samples[f][0])) for f in fingers},
        n_samples_total=int(sum(len(samples[f][0]) for f in fingers)),
        n_common_cells=int(len(centres)),
        cell_size=cell,
        step=step,
        hand=desc.name,
        decisions={"bands": decision_bands(), "counts": bands},
    )
    reg["paper_normal"] = paper_plane_normal(reg, paper_normal, paper_tilt)
    reg["paper_origin"] = reg["pen_tip"]
    reg["paper_tilt_deg"] = float(np.rad2deg(np.arccos(np.clip(reg["paper_normal"] @ reg["z_o"], -1, 1))))
    reg["timing_s"] = {"sampling_s": t1 - t0, "voxels_s": t2 - t1, "registration_s": t3 - t2}
    return {"samples": samples, "cells": centres, "cell_counts": counts,
            "registration": Registration.from_dict(to_jsonable(reg)), "timing": reg["timing_s"]}


def samples_frame(samples: dict[str, tuple[np.ndarray, np.ndarray]]):
    import pandas as pd

    frames = []
    for f, (Q, P) in samples.items():
        df = pd.DataFrame(Q, columns=["q1", "q2", "q3", "q4"])
        df.insert(0, "finger", f)
        df[["x", "y", "z"]] = P
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def run(cfg, out_dir: Path) -> dict:
    """Run the workspace stage for a validated :class:`rich_ocp.config.Config`; write outputs."""
    import pandas as pd

    from rich_ocp.core.io import atomic_outputs

    desc = hand_description(cfg)
    pen = PenGeometry(cfg.pen.length, cfg.pen.radius, cfg.pen.mass, cfg.pen.tip_offset)
    t0 = time.perf_counter()
    res = compute(
        desc,
        tuple(cfg.hand.writing_fingers),
        np.deg2rad(cfg.workspace.step_deg),
        cfg.workspace.cell_mm / 1000.0,
        pen,
        cfg.hand.internal_normal_hint,
        paper_normal=cfg.paper.normal,
        paper_tilt=np.deg2rad(cfg.paper.tilt_deg),
    )
    reg = dataclasses.replace(res["registration"], timing_s=dict(res["timing"], total_s=time.perf_counter() - t0))
    cells = pd.DataFrame(res["cells"], columns=["x", "y", "z"])
    for i, f in enumerate(reg.fingers):
        cells[f"n_{f}"] = res["cell_counts"][:, i]
    with atomic_outputs(out_dir) as tmp:
        samples_frame(res["samples"]).to_csv(tmp / "samples.csv", index=False, float_format="%.9g")
        cells.to_csv(tmp / "common_cells.csv", index=False, float_format="%.9g")
        reg.write(tmp / "registration.json")
    log.info(
        "workspace: %d samples, %d common cells, centre %s mm, %.2f s",
        reg.n_samples_total, reg.n_common_cells, np.round(reg.workspace_center * 1000, 1), reg.timing_s["total_s"],
    )
    return reg.to_dict()
