"""The domed-pad and membrane skins against their closed forms, alike on both backends (the PyBullet
skin's vertices, the analytic sampler, its numba kernel), and a ball rocking in a domed pocket."""

import math

import numpy as np
import pytest

from shapeball_env import units
from shapeball_env.analytic import AnalyticDisplay
from shapeball_env.analytic.surface import SurfaceSampler, padded_heights, weights
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec
from shapeball_env.models.skin import Skin

PITCH = 0.06


def sampler_at(method, heights, pts_px, shape, transition_px=0.5):
    s = SurfaceSampler(10, 10, PITCH, method, transition_px, shape)
    return s.evaluate(padded_heights(heights[None]).ravel(), np.zeros(len(pts_px), np.intp), (pts_px * PITCH).T.copy())


def test_domed_pads_bulge_by_their_dome_fraction():
    c, h = 0.2, 10.0
    heights = np.zeros((10, 10))
    heights[2:8, 2:8] = h  # a plateau of equal pads
    pts = np.array([[4.5, 4.5], [5.0, 4.5], [5.0, 5.0], [1.5, 1.5]])  # centre, edge of two, corner of four, floor
    out = sampler_at("domed", heights, pts, c)
    np.testing.assert_allclose(out[0] * 1e3, [h, (1 - c) * h, (1 - c) ** 2 * h, 0.0], atol=1e-12)
    # curvature at a pad's centre -2 pi^2 c H per pixel^2; in the pocket between four pads +2 pi^2 c (1 - c) H
    np.testing.assert_allclose(
        out[3][[0, 2]] * 1e3 * PITCH**2, [-2 * math.pi**2 * c * h, 2 * math.pi**2 * c * (1 - c) * h]
    )
    skin = Skin(10, 10, 8, "domed", 0.5, c)  # PyBullet's skin: the same surface
    np.testing.assert_allclose([skin.height_at_mm(heights, *p) for p in pts], out[0] * 1e3, atol=1e-12)
    assert skin.vertices_mm(heights).min() >= 0.0


@pytest.mark.parametrize("length_px", [0.05, 0.3, 3.0])
def test_membrane_obeys_the_tensioned_plate_equation_between_centres(length_px):
    """l^2 h'''' = h'' on every interval (h'' analytic, h'''' by finite differences of it), linear
    precision, and the heights at the centres."""
    rng = np.random.default_rng(0)
    heights = rng.uniform(0, 20, (10, 10))
    x = np.linspace(3.55, 4.45, 19)  # inside one interval between centres 3.5 and 4.5
    e = 1e-3
    pts = np.stack([np.concatenate([x - e, x, x + e]), np.full(57, 5.5)], axis=1)
    hxx = sampler_at("membrane", heights, pts, length_px)[3].reshape(3, -1)
    h4 = (hxx[0] - 2 * hxx[1] + hxx[2]) / (e * PITCH) ** 2
    np.testing.assert_allclose((length_px * PITCH) ** 2 * h4, hxx[1], rtol=1e-4, atol=1e-6 * np.abs(hxx).max())
    centres = np.array([[i + 0.5, 5.5] for i in range(10)])
    np.testing.assert_allclose(sampler_at("membrane", heights, centres, length_px)[0] * 1e3, heights[:, 5], atol=1e-9)
    plane = np.repeat((2.0 + 1.5 * np.arange(10))[:, None], 10, 1)
    probe = rng.uniform(1.5, 8.5, (20, 2))  # (the edge heights are held beyond the outer centres)
    np.testing.assert_allclose(
        sampler_at("membrane", plane, probe, length_px)[0] * 1e3, 2.0 + 1.5 * (probe[:, 0] - 0.5), atol=1e-9
    )


def test_membrane_spans_the_spline_and_straight_lines():
    rng = np.random.default_rng(1)
    heights = rng.uniform(0, 20, (10, 10))
    pts = rng.uniform(1, 9, (30, 2))
    stiff = sampler_at("membrane", heights, pts, 20.0)[0]
    spline = sampler_at("catmull-rom", heights, pts, 0.0)[0]
    np.testing.assert_allclose(stiff, spline, atol=2e-4 * 20e-3)
    # tension-dominated, along a profile varying in x only: half-way between two centres the skin is the
    # straight line less (l / 2) tanh(1 / (4 l)) of the change of slope there, (H_{i-1} - H_i - H_{i+1} + H_{i+2}) / 2
    row = heights[:, 0]
    profile = np.repeat(row[:, None], 10, 1)
    i = np.arange(1, 8)
    mid = np.stack([i + 1.0, np.full(7, 5.5)], axis=1)
    bend = 0.5 * (row[i - 1] - row[i] - row[i + 1] + row[i + 2])
    for length in (0.05, 0.02):
        slack = sampler_at("membrane", profile, mid, length)[0] * 1e3
        np.testing.assert_allclose(
            slack - 0.5 * (row[i] + row[i + 1]), -0.5 * length * math.tanh(0.25 / length) * bend, rtol=1e-9, atol=1e-12
        )


@pytest.mark.parametrize("method, shape", [("domed", 0.25), ("membrane", 0.2), ("membrane", 5.0)])
def test_numba_weights_equal_the_numpy_weights(method, shape):
    pytest.importorskip("numba")
    from shapeball_env.analytic.kernel_numba import MODES, _weights

    t = np.linspace(0, 1, 41)
    ref = np.concatenate([np.stack(k) for k in weights(t, method, 0.4, shape)])  # (12, 41)
    fast = np.array([_weights(x, MODES[method], 1 / 0.4, shape) for x in t]).T
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend, contact", [("numpy", "footprint"), ("numba", "footprint"), ("numba", "offset")])
def test_a_ball_rocks_in_a_domed_pocket_at_the_closed_form_period(backend, contact):
    """Released 0.6 mm from the pocket between four 10 mm pads (c = 0.2): a hollow ball rocks with
    w^2 = (3/5) g Z'', k = 2 pi^2 c (1 - c) H / pitch^2 the skin's curvature there, Z'' = k / (1 - r k) the
    exact centre's (the footprint contact), k (1 + r k) the offset surface's first-order slope (3 % softer
    here, r k = 0.18)."""
    c, h, r = 0.2, 10.0, 0.02
    heights = np.zeros((10, 10))
    heights[2:8, 2:8] = h
    cfg = display_config(
        skin_interpolation="domed",
        skin_dome_fraction=c,
        dissipation=NO_DISSIPATION,
        actuator_tau_s=0.0,
        physics_hz=2080.0,
    )
    d = AnalyticDisplay(cfg, [BallSpec()], analytic={"physics_hz": 2080.0, "backend": backend, "contact": contact})
    d.reset(np.array([[5.01, 5.0]]))
    d.set_actual_heights_mm(heights)
    xs = []
    for _ in range(70):  # 2.7 s, three periods
        d.command(heights)
        xs.append(d.advance().positions[0] - 5.0)
    x = np.array(xs)
    assert np.abs(x[:, 1]).max() < 1e-12  # no force across the pocket's symmetry line
    k = 2 * math.pi**2 * c * (1 - c) * h * 1e-3 / PITCH**2
    z2 = k / (1 - r * k) if contact == "footprint" else k * (1 + r * k)
    period = 2 * math.pi / math.sqrt(0.6 * units.G_M_S2 * z2)
    up = np.flatnonzero((x[:-1, 0] < 0) & (x[1:, 0] >= 0))  # upward zero crossings, interpolated
    t = (up + x[up, 0] / (x[up, 0] - x[up + 1, 0]) + 1) / 26.0
    assert np.diff(t).mean() == pytest.approx(period, rel=0.003)
    assert np.abs(x[:, 0]).max() <= 0.01 + 1e-9  # lossless: never beyond its release
