"""Common workspace search and pen registration: geometric invariants (Sec. III-A;
docs/conventions.md, "Pen registration")."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from rich_ocp.config import load_config
from rich_ocp.model.hand import fk_tip_batch, hand_description, load_hand_description
from rich_ocp.workspace import PenGeometry, common_workspace, compute, joint_grid


@pytest.fixture(scope="module", params=["default", "quick"])
def result(request):
    files = ["configs/config.yaml"] + (["configs/quick.yaml"] if request.param == "quick" else [])
    cfg = load_config(files)
    desc = hand_description(cfg)
    pen = PenGeometry(cfg.pen.length, cfg.pen.radius, cfg.pen.mass, cfg.pen.tip_offset)
    res = compute(desc, cfg.hand.writing_fingers, np.deg2rad(cfg.workspace.step_deg),
                  cfg.workspace.cell_mm / 1000, pen, cfg.hand.internal_normal_hint, cfg.paper.normal)
    return cfg, desc, res


def test_joint_grid_covers_limits_inclusive():
    lim = np.deg2rad([[-30, 30], [-10, 80], [-10, 80], [-10, 80]])
    Q = joint_grid(lim, np.deg2rad(10))
    assert Q.shape == (7 * 10 * 10 * 10, 4)
    np.testing.assert_allclose(Q.min(0), lim[:, 0])
    np.testing.assert_allclose(Q.max(0), lim[:, 1])


def test_common_workspace_cells_hold_every_finger():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (500, 3))
    b = rng.uniform(0.5, 1.5, (500, 3))
    centres, counts = common_workspace({"a": a, "b": b}, 0.25)
    assert len(centres) > 0 and np.all(counts > 0)
    # brute force: a cell is common iff both sets have a point inside it
    for c in centres:
        for P in (a, b):
            assert np.any(np.all(np.abs(P - c) <= 0.125 + 1e-12, axis=1))
    assert np.all(centres - 0.125 >= 0.5 - 0.25)  # no cell outside the overlap region


def test_common_workspace_nonempty_and_centroid_inside(result):
    cfg, desc, res = result
    cells = res["cells"]
    assert len(cells) >= 5
    centre = res["registration"].workspace_center
    np.testing.assert_allclose(centre, cells.mean(axis=0))
    # inside the common workspace: inside the convex hull of the common cells
    assert Delaunay(cells).find_simplex(centre) >= 0


def test_pen_registration_geometry(result):
    cfg, desc, res = result
    reg = res["registration"]
    z, x, y = (np.asarray(getattr(reg, k)) for k in ("z_o", "x_o", "y_o"))
    for v in (z, x, y):
        assert abs(np.linalg.norm(v) - 1) < 1e-12
    assert abs(z @ x) < 1e-12 and np.allclose(np.cross(z, x), y)
    np.testing.assert_allclose(reg.pen_axis, z)
    c, tip, pr, nr = (np.asarray(getattr(reg, k)) for k in ("workspace_center", "pen_tip", "p_r", "n_r"))
    r = cfg.pen.radius

    def dist_to_axis(p):
        v = p - tip
        return np.linalg.norm(v - (v @ z) * z)

    assert dist_to_axis(c) < 1e-12  # the axis passes through the workspace centre
    assert abs(dist_to_axis(pr) - r) < 1e-12  # p_r lies on the pen surface
    assert abs(nr @ z) < 1e-12  # n_r is perpendicular to the axis
    np.testing.assert_allclose(x, -nr, atol=1e-12)  # x_o from the axis towards p_r
    # p_r on the internal link's surface, at the internal finger's base joint
    k = desc.internal_center
    np.testing.assert_allclose(np.linalg.norm(pr - k), desc.internal_radius, atol=1e-12)
    np.testing.assert_allclose(k, desc.finger(desc.internal_finger).base_pos)
    # the tip is on the far side of the centre (and of the fingertips) from p_r
    s_c, s_r = (c - tip) @ z, (pr - tip) @ z
    assert 0 < s_c < s_r
    np.testing.assert_allclose(s_c, cfg.pen.tip_offset, atol=1e-12)
    for p in reg.nominal_contacts:
        assert 0 < (np.asarray(p) - tip) @ z < s_r
    np.testing.assert_allclose(reg.pen_com, tip + z * cfg.pen.length / 2, atol=1e-12)
    assert reg.pen_length > s_r  # the pen reaches past the palm contact


def test_nominal_contacts_reachable_within_limits(result):
    cfg, desc, res = result
    reg = res["registration"]
    assert reg.fingers == tuple(cfg.hand.writing_fingers)
    tip, z = np.asarray(reg.pen_tip), np.asarray(reg.z_o)
    centres = []
    for i, f in enumerate(reg.fingers):
        q = np.asarray(reg.nominal_q[i])
        lim = desc.finger(f).limits
        assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
        p = np.asarray(reg.nominal_contacts[i])
        v = p - tip
        radial = v - (v @ z) * z
        assert abs(np.linalg.norm(radial) - cfg.pen.radius) < 1e-12  # on the pen surface
        e_r = radial / np.linalg.norm(radial)
        target = p + desc.tip_radius * e_r  # fingertip sphere centre touching the pen there
        reached = fk_tip_batch(desc, f, q[None])[0]
        assert np.linalg.norm(reached - target) < 1e-6  # IK residual
        centres.append(reached)
    centres = np.asarray(centres)
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.linalg.norm(centres[i] - centres[j]) >= 2 * desc.tip_radius  # no overlap


def test_counts_and_determinism(result):
    cfg, desc, res = result
    reg = res["registration"]
    assert reg.n_common_cells == len(res["cells"])
    assert reg.n_samples_total == sum(len(res["samples"][f][0]) for f in reg.fingers)
    pen = PenGeometry(cfg.pen.length, cfg.pen.radius, cfg.pen.mass, cfg.pen.tip_offset)
    again = compute(desc, cfg.hand.writing_fingers, np.deg2rad(cfg.workspace.step_deg),
                    cfg.workspace.cell_mm / 1000, pen, cfg.hand.internal_normal_hint, cfg.paper.normal)
    np.testing.assert_array_equal(again["cells"], res["cells"])
    np.testing.assert_array_equal(again["registration"].nominal_q, reg.nominal_q)
