"""Comparing two runs of the workflow whose inputs differ at rounding level (docs/conventions.md,
"Numerically well-posed simulations"; "Decisions and tolerances").

Every column of every CSV under ``results/`` is compared: text and boolean columns exactly (but a
number printed in a text may be one unit of its last digit off, :func:`texts_agree`); a
numeric column with the tolerance of the first rule of :data:`COLUMN_RULES` whose pattern matches
its name (the reason beside it), else :data:`OTHER_REL` relative to ``max(1, |value|)``. JSON
outputs are compared with their ``run`` key removed: strings, booleans and integers exactly, floats
by the same rules applied to their key.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

FORCE_N = 1e-6        # N (and N m for moments, torques): the force tolerance of the rounding test
POSITION_M = 1e-9     # m
EXACT = 0.0

# (pattern, kind, tolerance, reason); kind: "abs" absolute, "rel" relative to max(1, |value|),
# "exact", "skip". First match wins.
COLUMN_RULES: list[tuple[str, str, float, str]] = [
    (r"^(ctrl_us|cmd_us|phys_us|(wall|cpu|solve|build|compile|transcribe|nlpsol_build)_time_s|real_time_factor.*|"
     r".*_wall_s|solve_s|build_s|t_wall_.*|ocp_solve_time_s)$", "skip", 0.0, "wall-clock measurements"),
    (r"^(wall_s|cpu_s|cpu_(mean|p95)_s|loop_(mean|p95)_s|late|solves_late|real_time|.*_over_period|solve_(mean|p50|p95|max)_s|run_s|"
     r"stage_s)$", "skip", 0.0,
     "the MPC's wall-clock and CPU solve times and what they decide on the machine (late: wall time above the period; "
     "with ocp.mpc.deadline: count a late plan is used, so the simulation does not depend on it)"),
    (r"^(t|time_s|t_s|start_s|end_s|duration_s|recovery_s|h_s)$", "abs", 1e-12,
     "times of the plan and of events on its grid (a different step would differ by 1e-3 s)"),
    (r"^(sample_id|rank|k|i_theta\d?|i_axial\d?|n_.*|steps.*|trials|stroke|pen_down|lp_status|status|"
     r"reason|.*holdable.*|passes_filter|reachable|object_ok|optimal.*|at_cap|kind|label|panel|finger|path|"
     r"mode|variant|direction|setting|active_steps|lp_fallbacks|held|completed|success|series|"
     r"source|law|solver|transcription|name|row|knot|node|phase|contact|touching|down|writing|count.*|"
     r"point|role|available|ocp_status|ocp_success|ocp_iterations|ocp_guess|metric|quantity|feasible|n|"
     r"q_g_optimum|task_optimum.*)$",
     "exact", EXACT, "counts, indices, flags and statuses: decisions, identical or the run differs"),
    (r"^(tip|tip_des|com|pr|xo|p[123]|c|x|y|z|p|tip_plan|contact\d?)_?[xyz]$", "abs", POSITION_M,
     "positions [m] (xo: a unit vector, its entries bounded by positions over the 5 mm pen radius)"),
    (r"^(p[123][xyz]|c[xyz]|tip_[xyz]|x|y|z|xx|xy|xz|axial)$", "abs", POSITION_M, "positions [m]"),
    (r"^(vx|vy|vz|v[xyz]_?.*)$", "abs", 1e-9 / 1e-3, "velocities [m/s]: a position tolerance per control period"),
    (r"^(ax|ay|az)$", "abs", 1e-9 / 1e-6, "accelerations [m/s²]: a position tolerance per control period²"),
    (r".*_mm$", "abs", POSITION_M * 1e3, "lengths in mm (the position tolerance)"),
    (r".*_mm_s$", "abs", 1e-3, "speeds in mm/s (the velocity tolerance)"),
    (r"^(height_mm|paper_[xy]_mm)$", "abs", POSITION_M * 1e3, "lengths in mm"),
    (r"^(c[123][xyz]|pen_p[xyz])$", "abs", POSITION_M, "positions [m] (contact points, the pen's position)"),
    (r"^(f[123]_(rich|norich)|manip_(rich|norich)|(paper_model|paper|other|inertial)_[xyz]|fn_paper)$", "abs",
     FORCE_N, "forces [N] (figure series, the pen's force balance)"),
    (r"^(f[123][xyz]?|fm[123][xyz]?|wd[0-5]|xi_.*|d|lp_d_min|.*_N|f_?.*_N|force.*|margin.*|hold_margin.*|link_force|"
     r"lambda\d?|mean_force.*|mean_w_.*|c_r.*)$", "abs", FORCE_N, "forces [N] and moments [N m]"),
    (r"^(tau\d+|.*_Nm|.*torque.*|.*_Nm2s|.*effort.*)$", "abs", FORCE_N, "torques [N m] and torque efforts"),
    (r"^(q\d+|q[1-4]|theta|dq\d+|.*_rad)$", "abs", 1e-8,
     "joint angles [rad]: 1e-8 rad moves a 10 cm finger by 1e-9 m"),
    (r"^(ik_residual|clearance_link\d)$", "abs", POSITION_M, "distances [m]"),
    (r"^(q_g.*|R\d|ratio.*|gain.*|corr.*|xi_corr|share.*|frac.*|.*_fraction.*|.*_pct|.*percent.*|rho|p_value)$",
     "rel", 1e-6,
     "dimensionless: grasp quality, ratios, correlations, fractions"),
    (r"^(slip\d|drift\d)$", "abs", POSITION_M, "sliding distances [m]"),
    (r"^(value)$", "rel", 1e-6, "mixed-unit values of a figure's annotation table (relative)"),
]


OTHER_REL = 1e-6
"""Any other numeric quantity (angles, velocities, accelerations, dimensionless): relative to
``max(1, |value|)``."""


def rule_for(name: str):
    for pat, kind, tol, reason in COLUMN_RULES:
        if re.match(pat, name):
            return kind, tol, reason
    return "rel", OTHER_REL, "any other quantity"


def _is_integral(a: np.ndarray) -> bool:
    return a.dtype.kind in "iub" or (a.dtype.kind == "f" and np.all(np.isnan(a) | (a == np.round(a))))


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _last_digit_unit(tok: str) -> float:
    """The value of one unit in the last printed digit of the number ``tok`` ("0.53" → 0.01,
    "8.8e-12" → 1e-13, "255" → 1)."""
    mant, _, exp = tok.lower().lstrip("+-").partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def texts_agree(a: str, b: str) -> bool:
    """Two texts agree when they are equal, or when they differ only in printed numbers that are
    one unit of their last printed digit apart (a value that moved within its tolerance can round
    to the neighbouring digit: 0.545 → "0.55" on one machine, "0.54" on another). Words, the
    number of numbers and every sign of a non-zero number must be the same."""
    if a == b:
        return True
    if _NUMBER.split(a) != _NUMBER.split(b):
        return False
    na, nb = _NUMBER.findall(a), _NUMBER.findall(b)
    if len(na) != len(nb):
        return False
    for x, y in zip(na, nb):
        if x == y:
            continue
        unit = max(_last_digit_unit(x), _last_digit_unit(y))
        if not abs(float(x) - float(y)) <= unit * (1 + 1e-9):
            return False
    return True


def compare_frames(a: pd.DataFrame, b: pd.DataFrame, where: str) -> tuple[list[str], dict[str, float]]:
    """Problems (list of one-line strings) and the largest difference per checked column."""
    problems: list[str] = []
    worst: dict[str, float] = {}
    if list(a.columns) != list(b.columns):
        return [f"{where}: columns differ"], worst
    if len(a) != len(b):
        return [f"{where}: {len(a)} rows vs {len(b)}"], worst
    for col in a.columns:
        kind, tol, _ = rule_for(str(col))
        if kind == "skip":
            continue
        x, y = a[col].to_numpy(), b[col].to_numpy()
        if x.dtype.kind not in "fiu" or y.dtype.kind not in "fiu":
            sx, sy = x.astype(str), y.astype(str)
            n_bad = sum(not texts_agree(u, v) for u, v in zip(sx, sy))
            if n_bad:
                problems.append(f"{where}:{col}: values differ ({n_bad} rows)")
            continue
        x, y = x.astype(float), y.astype(float)
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            problems.append(f"{where}:{col}: NaN in different rows")
            continue
        if not np.array_equal(np.isinf(x), np.isinf(y)) or not np.array_equal(x[np.isinf(x)], y[np.isinf(y)]):
            problems.append(f"{where}:{col}: infinities differ")
            continue
        ok = np.isfinite(x)
        diff = np.abs(x[ok] - y[ok])
        m = float(diff.max()) if diff.size else 0.0
        worst[str(col)] = m
        if kind == "exact" and not (_is_integral(x) and _is_integral(y)):
            kind, tol = "rel", OTHER_REL              # a name that reads like a count, holding reals
        if kind == "exact":
            bad = m > 0
        elif kind == "rel":
            bad = bool(np.any(diff > tol * np.maximum(1.0, np.abs(x[ok]))))
        else:
            # a difference of exactly the tolerance is within it: e.g. positions near 0.1 m printed
            # at 9 significant digits (1e-9 m, the tolerance) that round to neighbouring last digits
            # read back as 1e-9 m plus the subtraction's rounding (~1e-8 of it)
            bad = m > tol * (1 + 1e-6)
        if bad:
            problems.append(f"{where}:{col}: largest difference {m:.3g} beyond {tol:g} ({kind})")
    return problems, worst


def _json_leaves(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _json_leaves(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _json_leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, obj


def compare_json(a, b, where: str) -> tuple[list[str], float]:
    problems: list[str] = []
    la, lb = dict(_json_leaves(a)), dict(_json_leaves(b))
    if la.keys() != lb.keys():
        return [f"{where}: keys differ: {sorted(set(la) ^ set(lb))[:5]}"], 0.0
    worst = 0.0
    for key, va in la.items():
        vb = lb[key]
        leaf = re.sub(r"\[\d+\]", "", key.split(".")[-1])
        if isinstance(va, float) or isinstance(vb, float):
            if va is None or vb is None or isinstance(va, (str, bool)) or isinstance(vb, (str, bool)):
                if va != vb:
                    problems.append(f"{where}:{key}: {va!r} vs {vb!r}")
                continue
            fa, fb = float(va), float(vb)
            if (math.isnan(fa) and math.isnan(fb)) or fa == fb:
                continue
            kind, tol, _ = rule_for(leaf)
            if kind == "skip":
                continue
            if kind == "exact" and not (float(fa).is_integer() and float(fb).is_integer()):
                kind, tol = "rel", OTHER_REL          # a name that reads like a count, holding reals
            d = abs(fa - fb)
            worst = max(worst, d)
            lim = tol * max(1.0, abs(fa)) if kind == "rel" else tol
            if not d <= lim:
                problems.append(f"{where}:{key}: {fa!r} vs {fb!r} (beyond {lim:g})")
        elif isinstance(va, str) and isinstance(vb, str):
            if not texts_agree(va, vb):
                problems.append(f"{where}:{key}: {va!r} vs {vb!r}")
        elif va != vb:
            if isinstance(va, int) and isinstance(vb, int) and rule_for(leaf)[0] == "skip":
                continue          # a count of wall-clock decisions (the MPC's late solves)
            problems.append(f"{where}:{key}: {va!r} vs {vb!r}")
    return problems, worst


def compare_results(dir_a: Path, dir_b: Path, skip_dirs=("logs", "benchmarks", "video")) -> tuple[list[str], dict]:
    """Compare every CSV and JSON file of two results trees. Returns the problems and, per file,
    the largest difference (CSV: per column)."""
    from rich_ocp.core.io import strip_run

    problems: list[str] = []
    report: dict[str, object] = {}
    files = sorted(p.relative_to(dir_a) for p in dir_a.rglob("*") if p.suffix in (".csv", ".json")
                   and p.relative_to(dir_a).parts[0] not in skip_dirs)
    for rel in files:
        pa, pb = dir_a / rel, dir_b / rel
        if not pb.is_file():
            problems.append(f"{rel}: missing in the second run")
            continue
        if rel.suffix == ".csv":
            fa, fb = pd.read_csv(pa, comment="#"), pd.read_csv(pb, comment="#")
            p, w = compare_frames(fa, fb, str(rel))
            report[str(rel)] = w
        else:
            ja, jb = strip_run(json.loads(pa.read_text())), strip_run(json.loads(pb.read_text()))
            p, w = compare_json(ja, jb, str(rel))
            report[str(rel)] = w
        problems += p
    return problems, report


def perturb_registration(path: Path, rel: float = 1e-12, seed: int = 0) -> None:
    """Multiply every float of ``registration.json`` by ``1 + rel·N(0, 1)`` (seeded)."""
    rng = np.random.default_rng(seed)
    data = json.loads(path.read_text())

    def walk(v):
        if isinstance(v, dict):
            return {k: (v[k] if k == "run" else walk(x)) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x) for x in v]
        if isinstance(v, float):
            return v * (1.0 + rel * float(rng.standard_normal()))
        return v

    path.write_text(json.dumps(walk(data), indent=2))


# --------------------------------------------------------------------------------------
# Byte identity: two runs of the same inputs by two versions of the code
# --------------------------------------------------------------------------------------
IDENTITY_SKIP_DIRS = ("logs", "benchmarks")
"""Not outputs: Snakemake's logs and its per-rule timings."""
IDENTITY_SKIP_SUFFIXES = {".pdf": "matplotlib's PDF records its creation date (the PNG beside it is compared)",
                          ".html": "Snakemake's report records the time it was made"}


def _csv_without_run(text: str, changed: frozenset = frozenset()) -> list[list[str]]:
    """A CSV's rows as text, without the provenance line and with the wall-clock columns
    (:data:`COLUMN_RULES`, kind "skip") and the ``changed`` columns blanked."""
    import csv
    import io

    rows = list(csv.reader(io.StringIO("".join(l for l in text.splitlines(keepends=True)
                                               if not l.startswith("# rich_ocp provenance:")))))
    if not rows:
        return rows
    skip = [i for i, name in enumerate(rows[0]) if rule_for(name)[0] == "skip" or name in changed]
    for r in rows[1:]:
        for i in skip:
            if i < len(r):
                r[i] = ""
    return rows


def _json_without_run(obj, changed: frozenset = frozenset()):
    """A JSON value without ``run`` keys, wall-clock keys and the ``changed`` keys, at any depth."""
    if isinstance(obj, dict):
        return {k: _json_without_run(v, changed) for k, v in obj.items()
                if k != "run" and k not in changed and not (isinstance(v, (int, float)) and rule_for(k)[0] == "skip")}
    if isinstance(obj, list):
        return [_json_without_run(v, changed) for v in obj]
    return obj


class Changed:
    """An output changed on purpose since the code compared against, and why: ``columns`` (CSV
    columns or JSON keys left out), ``rounding`` (the file compared by :func:`compare_results`'s
    rules, within rounding, instead of byte for byte), ``replace`` ((old, new) text pairs applied
    to the first run's file), ``drawn`` (a PNG drawn from data compared elsewhere: left out),
    ``new`` (a file the second run adds: nothing to compare it with), ``added_rows`` (CSV rows of
    the second run whose first cell starts with one of these: left out), ``derived`` (a text file
    built from outputs compared elsewhere: left out), ``changed_rows`` (``{column: values}``: the
    CSV rows of both runs whose cell in that column is one of the values: left out)."""

    def __init__(self, reason: str, *, columns=(), rounding: bool = False, replace=(), drawn: bool = False,
                 new: bool = False, added_rows=(), derived: bool = False, changed_rows=None):
        self.reason, self.columns, self.rounding = reason, frozenset(columns), rounding
        self.replace, self.drawn = tuple(replace), drawn
        self.new, self.added_rows, self.derived = new, tuple(added_rows), derived
        self.changed_rows = {k: frozenset(v) for k, v in (changed_rows or {}).items()}


def _without_changed_rows(rows: list[list[str]], changed_rows) -> list[list[str]]:
    """CSV rows (header first) without those whose cell in a ``changed_rows`` column is one of its values."""
    if not rows or not changed_rows:
        return rows
    idx = {rows[0].index(c): v for c, v in changed_rows.items() if c in rows[0]}
    return [rows[0]] + [r for r in rows[1:] if not any(i < len(r) and r[i] in v for i, v in idx.items())]


def _changed_for(rel: Path, changed) -> Changed:
    import fnmatch

    for pattern, c in changed.items():
        if fnmatch.fnmatch(str(rel), pattern):
            return c
    return Changed("")


def identical_results(dir_a: Path, dir_b: Path, changed: dict[str, Changed] | None = None
                      ) -> tuple[list[str], int]:
    """Every output file under two results trees byte for byte, apart from the ``run`` key:
    CSV rows as text (the provenance line and wall-clock columns aside), JSON values exactly
    (``run`` and wall-clock keys aside; a float equal only if its shortest repr is), PNG pixels,
    every other file's bytes. ``changed`` maps file patterns (fnmatch) to what changed on purpose
    (:class:`Changed`). Returns the differences and the number of files compared."""
    changed = changed or {}
    import matplotlib.image as mpimg

    problems: list[str] = []
    files_a = {p.relative_to(dir_a) for p in dir_a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(dir_b) for p in dir_b.rglob("*") if p.is_file()}
    keep = lambda rel: rel.parts[0] not in IDENTITY_SKIP_DIRS and rel.suffix not in IDENTITY_SKIP_SUFFIXES  # noqa: E731
    files_a, files_b = {r for r in files_a if keep(r)}, {r for r in files_b if keep(r)}
    problems += [f"{r}: only in the first run" for r in sorted(files_a - files_b)]
    problems += [f"{r}: only in the second run" for r in sorted(files_b - files_a) if not _changed_for(r, changed).new]
    both = sorted(files_a & files_b)
    for rel in both:
        pa, pb = dir_a / rel, dir_b / rel
        ch = _changed_for(rel, changed)
        if ch.rounding and rel.suffix == ".csv":
            fa, fb = (pd.read_csv(x, comment="#").drop(columns=list(ch.columns), errors="ignore") for x in (pa, pb))
            for col, vals in ch.changed_rows.items():
                fa, fb = (f[~f[col].astype(str).isin(vals)].reset_index(drop=True) if col in f else f for f in (fa, fb))
            problems += compare_frames(fa, fb, str(rel))[0]
        elif ch.rounding and rel.suffix == ".json":
            from rich_ocp.core.io import strip_run

            problems += compare_json(_json_without_run(strip_run(json.loads(pa.read_text())), ch.columns),
                                     _json_without_run(strip_run(json.loads(pb.read_text())), ch.columns), str(rel))[0]
        elif rel.suffix == ".csv":
            ra = _without_changed_rows(_csv_without_run(pa.read_text(), ch.columns), ch.changed_rows)
            rb = _without_changed_rows(_csv_without_run(pb.read_text(), ch.columns), ch.changed_rows)
            if ch.added_rows:
                rb = [r for r in rb if not (r and r[0].startswith(ch.added_rows))]
            if ra != rb:
                bad = [i for i, (x, y) in enumerate(zip(ra, rb)) if x != y]
                first = bad[0] if bad else min(len(ra), len(rb))
                problems.append(f"{rel}: {len(bad) + abs(len(ra) - len(rb))} rows differ, first row {first}: "
                                f"{ra[first] if first < len(ra) else None} vs {rb[first] if first < len(rb) else None}"[:600])
        elif rel.suffix == ".json":
            ja = json.dumps(_json_without_run(json.loads(pa.read_text()), ch.columns), sort_keys=True)
            jb = json.dumps(_json_without_run(json.loads(pb.read_text()), ch.columns), sort_keys=True)
            if ja != jb:
                k = next(i for i, (x, y) in enumerate(zip(ja, jb)) if x != y) if ja[:len(jb)] != jb[:len(ja)] else min(len(ja), len(jb))
                problems.append(f"{rel}: differs at character {k}: ...{ja[max(0, k - 80):k + 80]}... vs ...{jb[max(0, k - 80):k + 80]}...")
        elif rel.suffix == ".png":
            if ch.drawn:
                continue
            a, b = mpimg.imread(pa), mpimg.imread(pb)
            if a.shape != b.shape or not np.array_equal(a, b):
                problems.append(f"{rel}: pixels differ")
        elif ch.derived:
            continue
        else:
            ta = pa.read_bytes()
            for old, new in ch.replace:
                ta = ta.replace(old.encode(), new.encode())
            if ta != pb.read_bytes():
                problems.append(f"{rel}: bytes differ")
    return problems, len(both)
