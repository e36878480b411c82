"""The pen registration of the workspace stage (``results/workspace/registration.json``), typed.

:class:`Registration` is the one reader of that file: every stage that needs the registered
pen, the object frame, the nominal grasp or the paper plane takes a ``Registration``
(``Registration.load(path)``), never the raw JSON. A missing or malformed file gives one
error message, naming the file and what is wrong with it. The JSON keeps its documented keys
(``docs/data.md``); :meth:`Registration.to_dict` writes exactly those.

Vectors are read-only numpy arrays (world = palm frame, SI units); see ``docs/data.md`` for
the meaning of each field.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rich_ocp.core.errors import UserError

__all__ = ["Registration", "RegistrationError"]


class RegistrationError(UserError):
    """``registration.json`` is missing or malformed."""


# field name -> shape of its array (None: a scalar float); other fields are listed apart
_ARRAYS: dict[str, tuple[int, ...]] = {
    "p_r": (3,), "n_r": (3,), "x_o": (3,), "y_o": (3,), "z_o": (3,), "pen_axis": (3,),
    "axis_point_r": (3,), "workspace_center": (3,), "pen_tip": (3,), "pen_com": (3,), "pen_back": (3,),
    "internal_link_center": (3,), "nominal_contacts": (3, 3), "nominal_fingertip_centres": (3, 3),
    "nominal_q": (3, 4), "nominal_theta": (3,), "nominal_axial": (3,), "paper_normal": (3,),
    "paper_origin": (3,),
}
_FLOATS = ("pen_radius", "pen_length", "pen_mass", "tip_to_pr", "com_to_pr", "internal_link_radius",
           "tip_radius", "cell_size", "step", "paper_tilt_deg")
_INTS = ("n_samples_total", "n_common_cells")


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Registration:
    """The registered pen, object frame, nominal grasp and paper plane (docs/data.md)."""

    p_r: np.ndarray
    n_r: np.ndarray
    x_o: np.ndarray
    y_o: np.ndarray
    z_o: np.ndarray
    pen_axis: np.ndarray
    axis_point_r: np.ndarray
    workspace_center: np.ndarray
    pen_tip: np.ndarray
    pen_com: np.ndarray
    pen_back: np.ndarray
    pen_radius: float
    pen_length: float
    pen_mass: float
    tip_to_pr: float
    com_to_pr: float
    internal_link_center: np.ndarray
    internal_link_radius: float
    fingers: tuple[str, ...]
    joint_names: tuple[tuple[str, ...], ...]
    nominal_contacts: np.ndarray
    nominal_fingertip_centres: np.ndarray
    nominal_q: np.ndarray
    nominal_theta: np.ndarray
    nominal_axial: np.ndarray
    tip_radius: float
    paper_normal: np.ndarray
    paper_origin: np.ndarray
    paper_tilt_deg: float
    n_samples: dict = field(default_factory=dict)
    n_samples_total: int = 0
    n_common_cells: int = 0
    cell_size: float = 0.0
    step: float = 0.0
    hand: str = ""
    decisions: dict = field(default_factory=dict)
    timing_s: dict = field(default_factory=dict)
    source: str = field(default="", compare=False)

    # ------------------------------------------------------------------ reading
    @classmethod
    def load(cls, path: str | Path) -> Registration:
        """Read ``registration.json``; :class:`RegistrationError` (one line) if the file is
        missing, not JSON, or lacks / misshapes a documented key."""
        path = Path(path)
        if not path.is_file():
            raise RegistrationError(cls._message(path, "does not exist"))
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RegistrationError(cls._message(path, f"is not valid JSON ({exc})")) from None
        return cls.from_dict(data, source=str(path))

    @staticmethod
    def _message(source: str | Path, problem: str) -> str:
        return (f"registration file {source or '(in memory)'} {problem}; "
                "make it with the workspace stage (`rich-ocp workspace`)")

    @classmethod
    def from_dict(cls, data: Any, source: str = "") -> Registration:
        """From the JSON's data (or the workspace stage's dict); same errors as :meth:`load`."""
        def bad(problem: str):
            return RegistrationError(cls._message(source, problem))

        if not isinstance(data, dict):
            raise bad("is malformed: not a JSON object")
        kw: dict[str, Any] = {}
        for key, shape in _ARRAYS.items():
            if key not in data:
                raise bad(f"is malformed: key {key!r} is missing")
            try:
                a = np.array(data[key], dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape != shape or not np.isfinite(a).all():
                want = " x ".join(map(str, shape))
                raise bad(f"is malformed: key {key!r} must be {want} finite numbers")
            kw[key] = _frozen(a)
        for key in _FLOATS:
            if key not in data:
                raise bad(f"is malformed: key {key!r} is missing")
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise bad(f"is malformed: key {key!r} must be a finite number")
            kw[key] = float(v)
        for key in _INTS:
            v = data.get(key, 0)
            if isinstance(v, bool) or not isinstance(v, int):
                raise bad(f"is malformed: key {key!r} must be an integer")
            kw[key] = int(v)
        fingers = data.get("fingers")
        if not (isinstance(fingers, list) and len(fingers) == 3 and all(isinstance(f, str) for f in fingers)):
            raise bad("is malformed: key 'fingers' must list the 3 writing fingers")
        kw["fingers"] = tuple(fingers)
        jn = data.get("joint_names")
        if not (isinstance(jn, list) and len(jn) == 3 and all(isinstance(r, list) and len(r) == 4 for r in jn)):
            raise bad("is malformed: key 'joint_names' must be 3 lists of 4 joint names")
        kw["joint_names"] = tuple(tuple(str(n) for n in r) for r in jn)
        kw["n_samples"] = dict(data.get("n_samples", {}))
        kw["hand"] = str(data.get("hand", ""))
        kw["decisions"] = dict(data.get("decisions", {})) if isinstance(data.get("decisions"), dict) else {}
        run = data.get("run") if isinstance(data.get("run"), dict) else {}
        timing = run.get("timing", {}) if isinstance(run.get("timing"), dict) else {}
        kw["timing_s"] = dict(data.get("timing_s", timing.get("timing_s", {})))  # the CLI moves it under run
        return cls(**kw, source=source)

    # ------------------------------------------------------------------ writing
    def to_dict(self) -> dict[str, Any]:
        """The documented JSON keys (plain lists and numbers)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name == "source":
                continue
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif isinstance(v, tuple):
                v = [list(x) if isinstance(x, tuple) else x for x in v]
            out[f.name] = v
        return out

    def write(self, path: str | Path) -> None:
        from rich_ocp.core.io import write_json

        write_json(path, self.to_dict())
