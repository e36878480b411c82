"""The inner loop's grip (rich_ocp.sim.replay.Grip, docs/conventions.md "The inner loop's grip")
against its definition, on an analytic three-fingertip grasp: the squeeze moves no wrench, it is
the least that gives every row of the touching fingertips' pyramids the commanded margin (one row
binds), a fingertip off the pen is left out, and the slip reflex adds the measured deficit or
decays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rich_ocp.sim.replay import Grip


def _grasp(seed: int = 0, symmetric: bool = False):
    """Three contacts on a cylinder of radius 4 mm about a tilted axis through the COM (origin):
    their frames (e_r outward, e_t, e_z), the grasp map G (6 x 9) and the squeeze direction v
    (inward normals projected onto the null space of G, per newton). ``symmetric``: 120° apart
    at the COM's height, where the inward normals already move no wrench (v is them)."""
    rng = np.random.default_rng(seed)
    z = rng.normal(size=3)
    z /= np.linalg.norm(z)
    a = np.cross(z, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(z, a)
    frames, pts = [], []
    angles, heights = ((0.3, 0.3 + 2 * math.pi / 3, 0.3 + 4 * math.pi / 3), (0, 0, 0)) if symmetric else \
        ((0.1, 2.2, 4.3), (0.01, -0.004, 0.006))
    for ang, h in zip(angles, heights):
        e_r = math.cos(ang) * a + math.sin(ang) * b
        pts.append(0.004 * e_r + h * z)
        frames.append((e_r, np.cross(z, e_r), z))
    skew = lambda p: np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])  # noqa: E731
    G = np.vstack([np.hstack([np.eye(3)] * 3), np.hstack([skew(p) for p in pts])])
    v = np.concatenate([-f[0] for f in frames])
    v = v - G.T @ np.linalg.solve(G @ G.T, G @ v)
    return frames, G, v


def _row_vectors(frames, mu, have=(1, 1, 1)):
    """(finger, a) of the pyramid rows a·f_i = mu f_n +- f_theta +- f_z of the touching fingertips."""
    return [(i, -mu * e_r + s1 * e_t + s2 * e_z) for i, (e_r, e_t, e_z) in enumerate(frames) if have[i]
            for s1 in (1, -1) for s2 in (1, -1)]


def _rows(frames, f, mu, have=(1, 1, 1)):
    """The pyramid rows mu f_n +- f_theta +- f_z of the touching fingertips."""
    out = []
    for i, (e_r, e_t, e_z) in enumerate(frames):
        if have[i]:
            fi = f[3 * i:3 * i + 3]
            out += [mu * (-e_r @ fi) + s1 * (e_t @ fi) + s2 * (e_z @ fi) for s1 in (1, -1) for s2 in (1, -1)]
    return np.array(out)


def _squeeze(grip, frames, v, have, f_cmd, f_meas, s_prev, dt=1e-3) -> float:
    import casadi as ca

    fr = [tuple(ca.DM(x) for x in f) for f in frames]
    s = grip.squeeze(ca, fr, ca.DM(v), [ca.DM(h) for h in have], ca.DM(f_cmd), ca.DM(f_meas), ca.DM(s_prev), dt)
    return float(ca.DM(ca.evalf(s)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_commanded_margin_analytically_on_a_symmetric_grasp(seed):
    """Contacts 120° apart: v is the inward unit normals, every row opens at the rate mu, and
    the squeeze is max over the rows of (m - a·f)/mu."""
    frames, G, v = _grasp(seed, symmetric=True)
    assert np.allclose(v, np.concatenate([-f[0] for f in frames]), atol=1e-12)
    rng = np.random.default_rng(10 + seed)
    f_cmd = rng.normal(scale=0.4, size=9)
    mu, m = 0.8, 1.0
    grip = Grip(squeeze_N=0.0, margin_N=m, mu=mu, max_N=50.0)
    s = _squeeze(grip, frames, v, (1, 1, 1), f_cmd, np.zeros(9), 0.0)
    want = max((m - a @ f_cmd[3 * i:3 * i + 3]) / mu for i, a in _row_vectors(frames, mu))
    assert s == pytest.approx(want, abs=1e-12)
    assert _rows(frames, f_cmd + s * v, mu).min() == pytest.approx(m, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_commanded_margin_is_the_least_squeeze_that_opens_every_row_it_can(seed):
    """Any grasp: the squeeze moves no wrench; every row the squeeze opens (a·v > 0) has the
    margin, one of them exactly (rows with a·v <= 0 are left out, as documented)."""
    frames, G, v = _grasp(seed)
    rng = np.random.default_rng(10 + seed)
    f_cmd = rng.normal(scale=0.4, size=9)
    grip = Grip(squeeze_N=0.0, margin_N=1.0, mu=1.0, max_N=50.0)
    s = _squeeze(grip, frames, v, (1, 1, 1), f_cmd, np.zeros(9), 0.0)
    assert s > 0 and np.abs(G @ (s * v)).max() < 1e-12
    f = f_cmd + s * v
    opened = [a @ f[3 * i:3 * i + 3] for i, a in _row_vectors(frames, 1.0) if a @ v[3 * i:3 * i + 3] > 1e-6]
    assert min(opened) == pytest.approx(1.0, abs=1e-9)
    # the floor and the cap
    assert _squeeze(Grip(squeeze_N=s + 1, margin_N=1.0, mu=1.0, max_N=50.0), frames, v, (1, 1, 1), f_cmd,
                    np.zeros(9), 0.0) == pytest.approx(s + 1)
    assert _squeeze(Grip(squeeze_N=0.0, margin_N=1.0, mu=1.0, max_N=0.5 * s), frames, v, (1, 1, 1), f_cmd,
                    np.zeros(9), 0.0) == pytest.approx(0.5 * s)


def test_a_fingertip_off_the_pen_takes_no_part():
    frames, _, v = _grasp(3, symmetric=True)
    f_cmd = np.zeros(9)
    f_cmd[0:3] = 3.0 * frames[0][1]                 # fingertip 1: 3 N tangential, no normal force
    grip = Grip(squeeze_N=0.0, margin_N=0.5, mu=1.0, max_N=50.0)
    assert _squeeze(grip, frames, v, (1, 1, 1), f_cmd, np.zeros(9), 0.0) == pytest.approx(3.5)
    assert _squeeze(grip, frames, v, (0, 1, 1), f_cmd, np.zeros(9), 0.0) == pytest.approx(0.5)


def test_the_slip_reflex_adds_the_measured_deficit_or_decays():
    frames, _, v = _grasp(4, symmetric=True)
    grip = Grip(squeeze_N=0.5, margin_N=0.0, slip_margin_N=0.25, decay_s=0.1, gain=0.5, mu=1.0, max_N=50.0)
    dt = 1e-3
    # measured forces with a large margin everywhere: the previous squeeze decays, not below the floor
    f_meas = np.concatenate([-5.0 * f[0] for f in frames])
    s = _squeeze(grip, frames, v, (1, 1, 1), np.zeros(9), f_meas, 2.0, dt)
    assert s == pytest.approx(2.0 * math.exp(-dt / 0.1))
    assert _squeeze(grip, frames, v, (1, 1, 1), np.zeros(9), f_meas, 0.4, dt) == pytest.approx(0.5)
    # fingertip 2 dragged 2 N along the axis with no normal force: it lacks (0.25 + 2)/mu of
    # squeeze; the reflex adds half of it to the previous squeeze
    f_short = np.zeros(9)
    f_short[3:6] = 2.0 * frames[1][2]
    assert _squeeze(grip, frames, v, (1, 1, 1), np.zeros(9), f_short, 1.0, dt) == pytest.approx(1.0 + 0.5 * 2.25)
