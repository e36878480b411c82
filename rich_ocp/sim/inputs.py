"""The simulation stage's inputs: the hand, the registration, the grasp, the plan.

One loader (:func:`load_inputs`) for what every mode and the OCP need, with the stages'
one-line errors (a missing file names the stage that makes it), and one initial-grasp
function (:func:`initial_grasp`): the grasp stage's selected optimum if its summary is given,
else the registration's nominal contacts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.errors import UserError
from rich_ocp.registration import Registration

__all__ = ["Grasp", "StageInputs", "initial_grasp", "grasp_sample", "load_grasp_summary", "load_inputs", "path_spec",
           "make_plan", "paper_frame"]


@dataclass(frozen=True, eq=False)
class Grasp:
    """Fingertip contact points (3, 3) on the pen surface at the registered pen pose (world
    frame, finger order of the registration), a joint posture (3, 4) that reaches them, and
    where they come from (``source``; ``sample_id`` of the grasp stage's sample, if any)."""

    contacts: np.ndarray
    q: np.ndarray
    source: str
    sample_id: int | None = None


def initial_grasp(reg: Registration, grasp_summary: dict | None = None) -> Grasp:
    """The grasp stage's selected configuration (``summary[summary['selected']]``, by default
    ``optimal``) if its summary is given, else the registration's nominal contacts. The
    configuration's ``source`` (default ``grasp optimum``) names where it comes from (e.g. a
    grasp of the grasp-task study, :mod:`rich_ocp.grasp_task`)."""
    if grasp_summary is None:
        return Grasp(np.array(reg.nominal_contacts), np.array(reg.nominal_q), "registration nominal")
    key = grasp_summary.get("selected", "optimal")
    opt = grasp_summary.get(key)
    if not opt or "contacts" not in opt:
        raise UserError(f"grasp summary: no {key!r} configuration with contacts (the grasp stage found no "
                        "non-degenerate sample; see its summary's counts)")
    contacts = np.asarray(opt["contacts"], float).reshape(3, 3)
    q = np.asarray(opt.get("q", reg.nominal_q), float).reshape(3, 4)
    return Grasp(contacts, q, opt.get("source", "grasp optimum"), opt.get("sample_id"))


def load_grasp_summary(path: str | Path) -> dict:
    from rich_ocp.io import read_json

    path = Path(path)
    if not path.is_file():
        raise UserError(f"grasp summary {path} does not exist (run `rich-ocp grasp`)")
    return read_json(path)


@dataclass(frozen=True, eq=False)
class StageInputs:
    desc: Any               # rich_ocp.hand.HandDescription
    reg: Registration
    grasp: Grasp
    plan: Any               # rich_ocp.paths.PathPlan at the control period


def load_inputs(cfg, registration: str | Path, grasp: str | Path | None, path: str,
                base_dir: str | Path = ".") -> StageInputs:
    """Registration, grasp (``grasp`` = the grasp stage's ``summary.json`` or None), hand
    description and the plan of path ``path``; bad input raises a one-line ``UserError``
    before anything is simulated."""
    from rich_ocp.hand import hand_description

    reg = Registration.load(registration)
    g = initial_grasp(reg, load_grasp_summary(grasp) if grasp is not None else None)
    desc_path = Path(cfg.hand.description)
    if not desc_path.exists():
        raise UserError(f"hand.description = {desc_path} does not exist")
    desc = hand_description(cfg)
    return StageInputs(desc, reg, g, make_plan(cfg, reg, path, base_dir))


def path_spec(cfg, name: str, base_dir: str | Path = "."):
    """The ``paths:`` entry ``name`` as a checked :class:`rich_ocp.paths.PathSpec`."""
    from rich_ocp import config, paths

    names = [p.name for p in cfg.paths]
    if name not in names:
        raise UserError(f"path {name!r} is not in the config's paths; configured: {', '.join(names)}")
    entry = cfg.paths[names.index(name)]
    d = {k: v for k, v in config.to_dict(entry).items() if v is not None}
    return paths.parse_path_spec(d, base_dir=base_dir)


def paper_frame(reg: Registration, cfg):
    """Paper coordinates: origin the registered tip, normal the registration's, x along
    ``sim.paper_x_hint`` projected onto the paper."""
    from rich_ocp.paths import PaperFrame

    return PaperFrame.from_normal(np.array(reg.pen_tip, float), np.array(reg.paper_normal, float),
                                  np.asarray(cfg.sim.paper_x_hint, float))


def make_plan(cfg, reg: Registration, name: str, base_dir: str | Path = "."):
    """Path ``name`` planned on the paper through the registered tip at the control period.
    Bad entries (unknown font, missing SVG, empty path, outside the writing area) raise a
    one-line ``UserError`` naming the path."""
    from rich_ocp import config, paths

    spec = path_spec(cfg, name, base_dir)
    writing = paths.WritingConfig(**config.to_dict(cfg.writing))
    return paths.plan(spec, writing, paper_frame(reg, cfg), 1.0 / cfg.sim.control_hz, base_dir=base_dir)


def grasp_sample(reg: Registration, grasp_dir: str | Path, sample_id: int) -> Grasp:
    """Grasp of sample ``sample_id`` of the grasp stage (``samples.csv``: its contacts;
    ``candidates.csv``: each finger candidate's IK posture)."""
    import pandas as pd

    grasp_dir = Path(grasp_dir)
    samples = pd.read_csv(grasp_dir / "samples.csv")
    row = samples[samples["sample_id"] == int(sample_id)]
    if row.empty:
        raise UserError(f"grasp sample {sample_id} is not in {grasp_dir / 'samples.csv'} (not evaluated)")
    row = row.iloc[0]
    contacts = np.array([[row[f"p{i}{a}"] for a in "xyz"] for i in (1, 2, 3)], float)
    cand = pd.read_csv(grasp_dir / "candidates.csv")
    K = int(cand["k"].max()) + 1
    ks = (int(sample_id) // (K * K), (int(sample_id) // K) % K, int(sample_id) % K)
    q = []
    for f, k in zip(reg.fingers, ks):
        c = cand[(cand["finger"] == f) & (cand["k"] == k)].iloc[0]
        q.append([c[f"q{j}"] for j in (1, 2, 3, 4)])
    return Grasp(contacts, np.array(q, float), f"grasp sample {int(sample_id)}", int(sample_id))
