"""Grasp-quality stage (Sec. III-B): geometry, IK verdicts, collision filter, Q_g, optimum, outputs.

The quick registration (configs/quick.yaml) drives most tests; one module fixture runs the
default-size workspace + grasp stage for the acceptance properties at default settings.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rich_ocp import grasp as G
from rich_ocp.core import rich
from rich_ocp.model.registration import Registration
from rich_ocp.config import load_config
from rich_ocp.model.hand import fk_tip_batch, ik_tip, load_hand_description

ROOT = Path(__file__).resolve().parent.parent
QUICK = [ROOT / "configs" / "config.yaml", ROOT / "configs" / "quick.yaml"]


# --------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_ws(tmp_path_factory):
    from rich_ocp import workspace

    cfg = load_config(QUICK)
    out = tmp_path_factory.mktemp("ws_quick")
    workspace.run(cfg, out)
    return cfg, out, Registration.load(out / "registration.json")


@pytest.fixture(scope="module")
def desc():
    return load_hand_description(ROOT / "configs" / "hand" / "rich_hand.yaml")


@pytest.fixture(scope="module")
def quick_res(quick_ws, desc):
    cfg, _, reg = quick_ws
    return G.compute(desc, reg, G.settings(cfg))


@pytest.fixture(scope="module")
def quick_run(quick_ws, tmp_path_factory):
    cfg, ws, _ = quick_ws
    out = tmp_path_factory.mktemp("grasp_quick")
    G.run(cfg, out, workspace_dir=ws)
    return out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The default-size workspace and grasp stages (about 7 s)."""
    from rich_ocp import workspace

    cfg = load_config([ROOT / "configs" / "config.yaml"])
    ws = tmp_path_factory.mktemp("ws_default")
    workspace.run(cfg, ws)
    out = tmp_path_factory.mktemp("grasp_default")
    G.run(cfg, out, workspace_dir=ws)
    return json.loads((out / "summary.json").read_text()), pd.read_csv(out / "samples.csv")


# --------------------------------------------------------------------------------------
# segment distance
# --------------------------------------------------------------------------------------
def _brute_segment_distance(p0, p1, q0, q1):
    """Independent: grid over both parameters, then a bounded local refinement (convex)."""
    from scipy.optimize import minimize

    s = np.linspace(0, 1, 101)
    P = p0 + s[:, None] * (p1 - p0)
    Q = q0 + s[:, None] * (q1 - q0)
    D = np.linalg.norm(P[:, None] - Q[None], axis=-1)
    i, j = np.unravel_index(np.argmin(D), D.shape)

    def f(x):
        d = p0 + x[0] * (p1 - p0) - q0 - x[1] * (q1 - q0)
        return d @ d

    r = minimize(f, [s[i], s[j]], bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                 options={"ftol": 1e-16, "gtol": 1e-14})
    return min(math.sqrt(max(r.fun, 0.0)), D.min())


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(1)
    cases = []
    for _ in range(60):
        cases.append(rng.normal(size=(4, 3)))
    for _ in range(20):  # parallel and collinear segments
        a = rng.normal(size=3)
        d = rng.normal(size=3)
        off = rng.normal(size=3) * rng.choice([0.0, 1.0])
        cases.append(np.array([a, a + d, a + off + 0.3 * d, a + off + rng.uniform(-2, 2) * d]))
    for _ in range(10):  # degenerate: points
        p = rng.normal(size=(4, 3))
        p[1] = p[0]
        if rng.random() < 0.5:
            p[3] = p[2]
        cases.append(p)
    cases = np.array(cases)
    got = G.segment_distance(cases[:, 0], cases[:, 1], cases[:, 2], cases[:, 3])
    want = np.array([_brute_segment_distance(*c) for c in cases])
    np.testing.assert_allclose(got, want, atol=1e-7, rtol=0)
    # symmetric in the two segments and in each segment's direction
    np.testing.assert_allclose(G.segment_distance(cases[:, 3], cases[:, 2], cases[:, 1], cases[:, 0]), got, atol=1e-12)


def test_segment_distance_known_cases():
    z = np.zeros(3)
    ex, ey, ez = np.eye(3)
    assert G.segment_distance(z, ex, ey, ey + ex) == pytest.approx(1.0)          # parallel
    assert G.segment_distance(z, ex, 0.5 * ex - ey, 0.5 * ex + ey) == pytest.approx(0.0)  # crossing
    assert G.segment_distance(z, ex, 2 * ex + ez, 3 * ex + ez) == pytest.approx(math.sqrt(2))  # end-end
    assert G.segment_distance(z, z, ey, ey + ex) == pytest.approx(1.0)           # point-segment


# --------------------------------------------------------------------------------------
# candidates and IK
# --------------------------------------------------------------------------------------
def test_candidates_on_the_pen_surface(quick_ws):
    cfg, _, reg = quick_ws
    s = G.settings(cfg)
    c = G.candidates(reg, s)
    K = s.n_theta * s.n_axial
    assert c["contacts"].shape == (3, K, 3)
    a = np.asarray(reg.workspace_center)
    z = np.asarray(reg.z_o)

    def radial(P):
        v = P - a
        return np.linalg.norm(v - np.outer(v @ z, z).reshape(v.shape), axis=-1)

    for i in range(3):
        np.testing.assert_allclose(radial(c["contacts"][i]), reg.pen_radius, atol=1e-12)
        np.testing.assert_allclose(radial(c["centres"][i]), reg.pen_radius + reg.tip_radius, atol=1e-12)
        th, ax = c["theta"][i], c["axial"][i]
        assert th.max() - th.min() == pytest.approx(s.span_theta)
        assert ax.max() - ax.min() == pytest.approx(s.span_axial)
        assert th.mean() == pytest.approx(reg.nominal_theta[i])
        assert ax.mean() == pytest.approx(reg.nominal_axial[i], abs=1e-12)
        assert len(np.unique(np.round(th, 12))) == s.n_theta
        np.testing.assert_allclose((c["contacts"][i] - a) @ z, ax, atol=1e-12)


def test_ik_verdicts(quick_res, quick_ws, desc):
    _, _, reg = quick_ws
    res = quick_res
    reach = res["filter"]["reachable"]
    for i, f in enumerate(res["fingers"]):
        lim = desc.finger(f).limits
        Q = res["Q"][i]
        assert np.all(Q >= lim[:, 0] - 1e-12) and np.all(Q <= lim[:, 1] + 1e-12)
        tips = fk_tip_batch(desc, f, Q)
        err = np.linalg.norm(tips - res["candidates"]["centres"][i], axis=1)
        np.testing.assert_allclose(err, res["ik_residual"][i], atol=1e-12)
        assert np.all(err[reach[i]] < G.IK_TOL)
        # unreachable verdicts confirmed by the independent scipy IK with restarts
        for k in np.flatnonzero(~reach[i])[:3]:
            _, r = ik_tip(desc, f, res["candidates"]["centres"][i, k], q0=reg.nominal_q[i], restarts=8)
            assert r > G.IK_TOL, (f, k, r)
    assert (~reach).any(), "quick grid should contain unreachable candidates (checks the verdict path)"


# --------------------------------------------------------------------------------------
# collision filter
# --------------------------------------------------------------------------------------
def _dense(a, b, n=400):
    t = np.linspace(0, 1, n)[:, None]
    return a + t * (b - a)


def _point_segment(P, a, b):
    """Distance of points P (n,3) to the segment [a, b] by clamped projection (independent)."""
    d = b - a
    L2 = float(d @ d)
    t = np.zeros(len(P)) if L2 == 0 else np.clip((P - a) @ d / L2, 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * d), axis=1)


def test_classes_partition_and_counts(quick_res):
    res = quick_res
    c = res["counts"]
    K = res["K"]
    assert c["total"] == K ** 3
    assert c["unreachable"] + c["object_collision"] + c["finger_collision"] + c["kept"] == c["total"]
    assert c["kept"] == c["evaluated"] == len(res["sample_id"])
    reach = res["filter"]["reachable"]
    n_reach_all = int(reach[0].sum() * reach[1].sum() * reach[2].sum())
    assert c["unreachable"] == c["total"] - n_reach_all
    for cls in range(4):
        assert c[G.CLASSES[cls]] > 0, G.CLASSES[cls]


def test_filter_verdicts_by_brute_force(quick_res, quick_ws):
    """Recompute the class of a few hundred samples from densely sampled link axes."""
    _, _, reg = quick_ws
    res = quick_res
    margin = res["settings"].margin
    K = res["K"]
    tip, back = G.pen_segment(reg)
    r = float(reg.pen_radius)
    prims = res["filter"]["primitives"]
    reach = res["filter"]["reachable"]
    pen_clear = np.array([[min(_point_segment(_dense(prims[i].start[k, j], prims[i].end[k, j]), tip, back).min()
                                - prims[i].radius[j] - r for j in range(4)) for k in range(K)] for i in range(3)])

    def pair_clear(a, ka, b, kb):
        pa, pb = prims[a], prims[b]
        return min(_point_segment(_dense(pa.start[ka, ja], pa.end[ka, ja]), pb.start[kb, jb], pb.end[kb, jb]).min()
                   - pa.radius[ja] - pb.radius[jb] for ja in range(5) for jb in range(5))

    rng = np.random.default_rng(0)
    ids = np.concatenate([res["sample_id"], rng.choice(K ** 3, 200, replace=False)])
    checked = 0
    for sid in ids:
        idx = G.sample_indices([sid], K)[0]
        if not all(reach[i][idx[i]] for i in range(3)):
            want = 0
        else:
            pc = [pen_clear[i, idx[i]] for i in range(3)]
            if any(abs(p - margin) < 2e-4 for p in pc):
                continue  # within the sampling error of the brute force: ambiguous
            if min(pc) < margin:
                want = 1
            else:
                worst = min(pair_clear(a, idx[a], b, idx[b]) for a, b in ((0, 1), (0, 2), (1, 2)))
                if abs(worst - margin) < 2e-4:
                    continue
                want = 2 if worst < margin else 3
        assert res["classes"][sid] == want, (sid, want, res["classes"][sid])
        checked += 1
    assert checked > 200


def test_collision_primitives_detect_constructed_collisions(quick_ws, desc, quick_res):
    _, _, reg = quick_ws
    res = quick_res
    prims = res["filter"]["primitives"]
    # the same finger posture twice is a finger-finger collision (clearance = -2 r_tip)
    same = G.finger_pair_clearance(prims[0], prims[0])
    np.testing.assert_allclose(np.diag(same), -2 * desc.tip_radius, atol=1e-12)
    # a link laid along the pen axis penetrates it
    tip, back = G.pen_segment(reg)
    p = dataclasses.replace(prims[0], start=prims[0].start[:1].copy(), end=prims[0].end[:1].copy())
    p.start[0, 1], p.end[0, 1] = tip, back
    cl = G.link_pen_clearance(p, tip, back, reg.pen_radius)
    assert cl[0, 1] == pytest.approx(-desc.link_radius - reg.pen_radius)


# --------------------------------------------------------------------------------------
# grasp quality
# --------------------------------------------------------------------------------------
def test_quality_properties(quick_res, quick_ws):
    _, _, reg = quick_ws
    res = quick_res
    s = res["settings"]
    geo = res["geometry"]
    for name in ("rich", "norich"):
        q = res["results"][name]
        n = q["n_achievable"]
        assert np.all((n >= 0) & (n <= 6))
        np.testing.assert_array_equal(np.isfinite(q["q_g"]), n == 6)
        np.testing.assert_array_equal(np.isfinite(q["mean_force"]), n > 0)
        np.testing.assert_array_equal(q["feasible"].sum(axis=1), n)
        # R_j and Q_g recomputed from the returned forces
        w_hat = rich.basis_wrenches(geo["p_e"], geo["p_o"])
        num = np.einsum("ji,ik,jk->j", w_hat, np.array(s.W_w), w_hat)
        F = q["forces"].reshape(-1, 6, 3, 3)
        den = np.einsum("njfa,ab,njfb->nj", F, np.array(s.W_f), F)
        feas = q["feasible"]
        np.testing.assert_allclose(q["R"][feas], (num[None] / den)[feas], rtol=1e-12)
        nd = n == 6
        np.testing.assert_allclose(q["q_g"][nd], q["R"][nd].mean(axis=1), rtol=1e-12)
        # equilibrium G_f f = w~ and the friction rows (A.8) for every achievable wrench
        C = res["contacts"]
        w_t, _ = rich.reduced_wrench(np.broadcast_to(w_hat, (len(C), 6, 6)), C[:, None], geo["p_o"], geo["p_e"],
                                     geo["p_r"], geo["x_o"], rich=(name == "rich"))
        Gf = rich.grasp_matrix(C, geo["p_o"])
        resid = np.einsum("nij,nkj->nki", Gf, np.nan_to_num(q["forces"])) - w_t
        assert np.abs(resid[feas]).max() < 1e-9
        A, B, P = rich.friction_matrices(C, geo["p_o"], geo["z_o"], s.mu, s.c_max)
        rows = np.einsum("nij,nkj->nki", A @ B, np.nan_to_num(q["forces"])) - P[:, None, :]
        assert rows[feas].min() > -1e-7
    # where the reaction is inactive (xi* = 0, x_o^T U w <= 0) RICH changes nothing (eq. 6)
    a, b = res["results"]["rich"], res["results"]["norich"]
    off = a["xi"] == 0.0
    assert off.any() and (~off).any()
    np.testing.assert_array_equal(a["feasible"][off], b["feasible"][off])
    np.testing.assert_allclose(a["R"][off], b["R"][off], rtol=1e-12)
    w_hat = rich.basis_wrenches(geo["p_e"], geo["p_o"])
    np.testing.assert_array_equal(off, np.broadcast_to(w_hat[:, :3] @ geo["x_o"] <= 0, off.shape))
    assert np.all(b["xi"] == 0.0)


def test_infeasible_wrenches_are_not_achievable_not_errors(quick_ws, desc, tmp_path):
    cfg, ws, reg = quick_ws
    tiny = load_config(QUICK, ["friction.c_max=1e-4"])
    res = G.compute(desc, reg, G.settings(tiny))
    for name in ("rich", "norich"):
        q = res["results"][name]
        assert not q["feasible"].any()
        assert np.all(q["n_achievable"] == 0) and np.all(np.isnan(q["q_g"]))
        assert np.all(np.isnan(q["mean_force"])) and np.all(np.isnan(q["forces"]))
    c = res["counts"]
    assert c["degenerate"] == c["degenerate_norich"] == c["kept"] > 0
    assert c["infeasible_wrenches"] == 6 * c["kept"] and c["solver_failures"] == 0
    G.run(tiny, tmp_path, workspace_dir=ws)
    summ = json.loads((tmp_path / "summary.json").read_text())
    assert summ["optimal"] is None and summ["optimal_norich"] is None
    df = pd.read_csv(tmp_path / "samples.csv")
    assert len(df) == c["kept"] and df["q_g"].isna().all() and (df["n_achievable"] == 0).all()


def _subset(res, n=40):
    """Every non-degenerate sample plus the first others, up to n (sorted rows)."""
    nd = np.flatnonzero(np.isfinite(res["results"]["rich"]["q_g"]))
    rest = np.setdiff1d(np.arange(len(res["sample_id"])), nd)[: max(0, n - len(nd))]
    return np.sort(np.concatenate([nd, rest]))


def test_fast_and_cvxpy_paths_agree(quick_res):
    rows = _subset(quick_res)
    s = dataclasses.replace(quick_res["settings"], solver="cvxpy")
    for name in ("rich", "norich"):
        b = G.grasp_quality(quick_res["contacts"][rows], quick_res["geometry"], s, name == "rich")
        a = {k: v[rows] for k, v in quick_res["results"][name].items()}
        np.testing.assert_array_equal(a["feasible"], b["feasible"])
        assert a["feasible"].any() and (~a["feasible"]).any()
        f = a["feasible"]
        np.testing.assert_allclose(a["R"][f], b["R"][f], rtol=1e-6)
        np.testing.assert_allclose(a["q_g"], b["q_g"], rtol=1e-6)
        np.testing.assert_allclose(a["forces"][f], b["forces"][f], atol=1e-5)


def test_cone_is_inside_the_pyramid(quick_res):
    """The pyramid (A.8) contains the exact cone: never more achievable wrenches, never higher R."""
    rows = _subset(quick_res)
    s = dataclasses.replace(quick_res["settings"], friction_model="cone")
    assert s.qp_path() == "cvxpy"
    for name in ("rich", "norich"):
        b = G.grasp_quality(quick_res["contacts"][rows], quick_res["geometry"], s, name == "rich")
        a = {k: v[rows] for k, v in quick_res["results"][name].items()}
        assert np.all(b["feasible"] <= a["feasible"])
        both = a["feasible"] & b["feasible"]
        assert both.any()
        assert np.all(b["R"][both] <= a["R"][both] * (1 + 1e-6))


# --------------------------------------------------------------------------------------
# outputs, optimum, determinism
# --------------------------------------------------------------------------------------
def test_outputs_and_optimum(quick_run, quick_ws, desc):
    cfg, _, reg = quick_ws
    df = pd.read_csv(quick_run / "samples.csv")
    summ = json.loads((quick_run / "summary.json").read_text())
    cols = ["sample_id", "i_theta1", "i_axial1", "i_theta2", "i_axial2", "i_theta3", "i_axial3"]
    cols += [f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]
    cols += ["mean_force", "n_achievable", "q_g", "mean_force_norich", "n_achievable_norich", "q_g_norich"]
    assert set(cols) <= set(df.columns)
    for key in ("total", "unreachable", "object_collision", "finger_collision", "kept", "degenerate",
                "degenerate_norich"):
        assert isinstance(summ["counts"][key], int)
    assert len(df) == summ["counts"]["kept"]
    p = summ["params"]
    assert p["mu"] == cfg.friction.mu and p["c_max"] == cfg.friction.c_max
    assert np.array(p["W_w"]).shape == (6, 6) and np.array(p["W_f"]).shape == (3, 3)
    assert p["friction_model"] == "pyramid" and p["rich"] is True
    for key, col in (("optimal", "q_g"), ("optimal_norich", "q_g_norich")):
        opt = summ[key]
        best = df.loc[df[col].idxmax()]
        assert opt["sample_id"] == int(best["sample_id"])
        assert opt["q_g"] == pytest.approx(best[col], rel=1e-10)
        assert np.array(opt["contacts"]).shape == (3, 3) and np.array(opt["q"]).shape == (3, 4)
        np.testing.assert_allclose(np.array(opt["contacts"]).ravel(),
                                   best[[f"p{i}{a}" for i in (1, 2, 3) for a in "xyz"]].to_numpy(float), atol=1e-11)
        # the IK posture puts each fingertip sphere on its contact
        for i, f in enumerate(summ["fingers"]):
            tipc = fk_tip_batch(desc, f, np.array(opt["q"][i])[None])[0]
            np.testing.assert_allclose(tipc, opt["fingertip_centres"][i], atol=1e-6)
            assert np.linalg.norm(tipc - np.array(opt["contacts"][i])) == pytest.approx(desc.tip_radius, abs=1e-6)
        assert np.array(opt["forces"], dtype=float).shape == (6, 9)
        assert opt["n_achievable"] == 6
    assert summ["selected"] == "optimal"
    assert set(summ["timing_s"]) >= {"ik", "collision", "quality_rich", "quality_norich", "total"}


def test_determinism_identical_csv(quick_ws, tmp_path, monkeypatch):
    """Same config -> byte-identical samples.csv, whatever the number of processes."""
    cfg, ws, _ = quick_ws
    orig = G.settings
    # small blocks so that the process pool really runs at quick sizes
    monkeypatch.setattr(G, "settings", lambda cfg_: dataclasses.replace(orig(cfg_), block=32))
    outs = []
    for procs in (1, 2, 2):
        c = load_config(QUICK, [f"grasp.processes={procs}"])
        out = tmp_path / f"run{len(outs)}"
        G.run(c, out, workspace_dir=ws)
        outs.append((out / "samples.csv").read_bytes())
    assert outs[0] == outs[1] == outs[2]


def test_filter_off_evaluates_every_sample(quick_ws, quick_res, desc):
    cfg, _, reg = quick_ws
    res = G.compute(desc, reg, dataclasses.replace(quick_res["settings"], filter=False))
    K = res["K"]
    assert res["counts"]["evaluated"] == K ** 3 == len(res["sample_id"])
    for k in ("unreachable", "object_collision", "finger_collision", "kept"):
        assert res["counts"][k] == quick_res["counts"][k]
    df = G.samples_table(res)
    kept = df[df["passes_filter"] == 1]
    np.testing.assert_array_equal(kept["sample_id"], quick_res["sample_id"])
    np.testing.assert_allclose(kept["q_g"], quick_res["results"]["rich"]["q_g"], rtol=1e-12)


@pytest.mark.parametrize(
    "sets, words",
    [
        (["friction.mu=0"], ["friction.mu", "(0, 5]"]),
        (["friction.mu=-1"], ["friction.mu", "(0, 5]"]),
        (["friction.c_max=0"], ["friction.c_max", "(0, 1000]"]),
        (["friction.c_max=-2"], ["friction.c_max", "(0, 1000]"]),
        (["grasp.W_f=[[1, 0, 0], [0, 1, 0], [0, 0, 0]]"], ["grasp.W_f", "positive definite"]),
        (["grasp.W_w=[[1, 0], [0, 1]]"], ["grasp.W_w", "6"]),
        (["grasp.solver=fast", "friction.model=cone"], ["grasp.solver", "cone"]),
    ],
)
def test_bad_config_rejected(sets, words, quick_ws, tmp_path, capsys):
    from rich_ocp.cli import main

    _, ws, _ = quick_ws
    out = tmp_path / "grasp_out"
    argv = ["grasp", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--workspace", str(ws), "--out", str(out)]
    for s_ in sets:
        argv += ["--set", s_]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ")
    for w in words:
        assert w in err[-1], (w, err[-1])
    assert not out.exists()


def test_library_rejects_nonpositive_friction():
    for kw in ({"mu": 0.0}, {"mu": -1.0}, {"c_max": 0.0}, {"c_max": -5.0}):
        with pytest.raises(G.GraspError, match="must be > 0"):
            G.GraspSettings(**kw).validate()


def test_cli_logs_progress_when_not_a_terminal(quick_ws, tmp_path, capsys, caplog):
    import logging

    from rich_ocp.cli import main

    caplog.set_level(logging.INFO, logger="rich_ocp")  # as the CLI's own logging set-up does
    _, ws, _ = quick_ws
    argv = ["grasp", "--config", str(QUICK[0]), "--config", str(QUICK[1]), "--workspace", str(ws),
            "--out", str(tmp_path / "g")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "grasp quality (rich):" in err and "\r" not in err
    assert any("kept" in r.getMessage() for r in caplog.records)
    assert (tmp_path / "g" / "samples.csv").exists() and (tmp_path / "g" / "candidates.csv").exists()


# --------------------------------------------------------------------------------------
# acceptance at default settings
# --------------------------------------------------------------------------------------
def test_default_settings_acceptance(default_run):
    summ, df = default_run
    c = summ["counts"]
    assert c["total"] == 64000
    assert summ["optimal"] is not None and summ["optimal"]["n_achievable"] == 6
    assert math.isfinite(summ["optimal"]["q_g"])
    cmp_ = summ["comparison"]
    both = df["q_g"].notna() & df["q_g_norich"].notna()
    assert both.sum() == cmp_["n_both"] > 10
    assert df.loc[both, "q_g"].mean() > df.loc[both, "q_g_norich"].mean()
    assert cmp_["mean_q_g_gain_percent"] > 0
    assert df["q_g"].notna().sum() > df["q_g_norich"].notna().sum()


# --------------------------------------------------------------------------------------
# holdability filter (docs/conventions.md): the optimum is a grasp hand mode can hold
# --------------------------------------------------------------------------------------
def test_holdability_filter_counts_and_optimum(quick_run, quick_ws):
    """Every non-degenerate sample gets the per-step LP's margin for holding the pen still; the
    ones below grasp.min_hold_margin_N are counted as low_margin and never chosen; the
    optimum's margin is recomputed with the cvxpy reference LP (Clarabel), a solver the
    stage does not use."""
    from rich_ocp.core.rich import ForceLPReference, reduced_wrench

    cfg, _, reg = quick_ws
    summ = json.loads((quick_run / "summary.json").read_text())
    df = pd.read_csv(quick_run / "samples.csv")
    c = summ["counts"]
    nd = df["q_g"].notna()
    assert c["holdable"] + c["low_margin"] == int(nd.sum()) == c["evaluated"] - c["degenerate"]
    assert c["holdable"] == int(df["holdable"].sum()) > 0
    thr = summ["params"]["min_hold_margin_N"]
    assert thr == cfg.grasp.min_hold_margin_N > 0
    # the band of the threshold lies on the accepting side (docs/conventions.md, "Decisions and tolerances")
    enough = (df["hold_margin"] >= thr - G.HOLD_BAND).to_numpy()
    np.testing.assert_array_equal(df["holdable"].to_numpy() == 1, nd.to_numpy() & enough)
    opt = summ["optimal"]
    best = df[df["holdable"] == 1].sort_values(["q_g", "sample_id"], ascending=[False, True]).iloc[0]
    assert opt["sample_id"] == int(best["sample_id"]) and opt["hold_margin"] >= thr - G.HOLD_BAND
    # independent recomputation of the optimum's margin
    w_d = np.asarray(summ["params"]["hold_wrench"], float)
    geo = G.pen_geometry(reg)
    C = np.asarray(opt["contacts"], float)
    w_t, _ = reduced_wrench(w_d, C, geo["p_o"], geo["p_e"], geo["p_r"], geo["x_o"], rich=True)
    ref = ForceLPReference(cfg.friction.mu, cfg.friction.c_max).solve(C, geo["p_o"], geo["p_o"], geo["z_o"], w_t)
    assert ref.d == pytest.approx(opt["hold_margin"], abs=1e-5)


def test_holdability_threshold_moves_the_optimum(quick_ws, desc):
    """Threshold 0 keeps every non-degenerate sample; a threshold above the unfiltered optimum's
    margin excludes it and the optimum moves to the best sample that still has the margin."""
    cfg, _, reg = quick_ws
    s0 = dataclasses.replace(G.settings(cfg), min_hold_margin=0.0,
                             hold_wrench=tuple(G.hold_wrench(reg, cfg)))
    r0 = G.compute(desc, reg, s0)
    q, m = r0["results"]["rich"]["q_g"], r0["results"]["rich"]["hold_margin"]
    assert np.array_equal(r0["holdable"]["rich"], np.isfinite(q))
    b0 = r0["best"]["rich"]
    thr = float(m[b0]) + 10 * G.HOLD_BAND  # above the optimum's margin by more than the band
    r1 = G.compute(desc, reg, dataclasses.replace(s0, min_hold_margin=thr))
    b1 = r1["best"]["rich"]
    if b1 is not None:
        assert b1 != b0 and m[b1] >= thr - G.HOLD_BAND
        assert q[b1] == np.nanmax(np.where(m >= thr - G.HOLD_BAND, q, np.nan))
    assert r1["counts"]["low_margin"] >= 1
