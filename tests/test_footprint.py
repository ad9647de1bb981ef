"""The footprint contact (``analytic.footprint``): the exact sphere on any skin, compiled = reference,
equal to the offset surface on a smooth skin, and in motion against closed-form rolling."""

import math

import numpy as np
import pytest

from baselines.apf.controller import APFController
from shapeball_env import units
from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.analytic.config import AnalyticConfig
from shapeball_env.analytic.dynamics import MIN_CONTACT_DET, RollingBall
from shapeball_env.analytic.surface import SurfaceSampler, padded_heights
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec

pytest.importorskip("numba")
from shapeball_env.analytic import footprint as F  # noqa: E402

R = 0.02
PITCH = 0.06
CX = np.arange(10) + 0.5


def apf_skins() -> np.ndarray:
    c = APFController()
    return np.stack(
        [
            c.surface(np.array([[4.3, 5.1]]), np.array([[1.0, 0.5]]), np.array([[3.0, 0.0]])),
            c.surface(np.array([[5.0, 5.0]]), np.zeros((1, 2)), np.array([[6.0, 2.0]])),
        ]
    )


def exact_centre_height(sampler, flat, world, x) -> float:
    """max over the footprint of h + cap by nested dense grids (independent of the Newton search)."""
    off = sampler.world_offsets(np.array([world]))
    c, span = x.copy(), R
    for _ in range(6):
        g = np.linspace(-span, span, 101)
        y = (c[:, None, None] + np.stack(np.meshgrid(g, g, indexing="ij"))).reshape(2, -1)
        q = R * R - ((y - x[:, None]) ** 2).sum(0)
        h = sampler.evaluate(flat, np.repeat(off, y.shape[1]), y)[0]
        f = np.where(q > 0, h + np.sqrt(np.maximum(q, 0.0)), -1.0)
        k = int(np.argmax(f))
        c, span = y[:, k], span / 20
    return float(f[k])


@pytest.mark.parametrize("method", ["catmull-rom", "square"])
def test_compiled_contact_equals_the_numpy_reference(method):
    rng = np.random.default_rng(1)
    heights = apf_skins() if method == "catmull-rom" else rng.choice([0.0, 12.0], (2, 10, 10))
    s = SurfaceSampler(10, 10, PITCH, method, 0.2)
    flat = padded_heights(heights).ravel()
    p, worlds = rng.uniform(1, 9, (2, 60)) * PITCH, rng.integers(0, 2, 60)
    off = s.world_offsets(worlds)
    ref = F.contact_reference(s, flat, off, p, R, 4, MIN_CONTACT_DET)
    mode = {"catmull-rom": 0, "square": 2}[method]
    fast = np.array(
        [
            F.contact(flat, off[i], p[0, i], p[1, i], R, 4, 1 / PITCH, 14, 10, 10, mode, 5.0, 0.0, MIN_CONTACT_DET)
            for i in range(60)
        ]
    ).T
    np.testing.assert_allclose(fast, np.stack(ref), rtol=1e-9, atol=1e-9)


def test_contact_is_the_exact_sphere_on_a_steep_skin():
    """On square pads with a 0.2 pixel edge (steep: 12 mm over 12 mm), grad Z and Hess Z along x equal
    the finite differences of the brute-force centre height, also where the ball touches an edge
    that its centre has not reached. (A contact just starting, < 0.1 mm deep, can fall between the
    search grid's points: at 4.75 pixel the grid of 5 mm misses a 0.03 mm overlap.)"""
    heights = np.zeros((1, 10, 10))
    heights[0, 5:, :] = 12.0  # a step between x = 4.5 and 5.5 pixel, edge centred at 5.0
    s = SurfaceSampler(10, 10, PITCH, "square", 0.2)
    flat = padded_heights(heights).ravel()
    e = 1e-3
    for x_px in (4.8, 4.95, 5.2):  # the edge spans 4.9-5.1 pixel: touching it from below, on it, on top
        x = np.array([x_px, 5.3]) * PITCH
        gx, _, kxx, _, _ = F.contact_reference(s, flat, np.zeros(1, np.intp), x[:, None], R, 4, MIN_CONTACT_DET)
        z = [exact_centre_height(s, flat, 0, x + [d, 0.0]) for d in (-e, 0.0, e)]
        assert gx[0] == pytest.approx((z[2] - z[0]) / (2 * e), rel=0.01, abs=1e-3)
        assert kxx[0] == pytest.approx((z[2] - 2 * z[1] + z[0]) / e**2, rel=0.02, abs=0.5)
        if x_px == 4.8:  # the offset surface at the centre sees a flat skin
            assert gx[0] > 0.5 and s.evaluate(flat, np.zeros(1, np.intp), x[:, None])[1][0] == 0.0


def test_contact_in_a_groove_narrower_than_the_ball_is_exact():
    """Between two 20 mm rows of square pads (0.25 pixel edges) the ball touches a wall's steep face,
    where f is not concave on the way: the safeguarded search still finds the brute-force slope."""
    heights = np.zeros((1, 10, 10))
    heights[0, [3, 5]] = 20.0
    s = SurfaceSampler(10, 10, PITCH, "square", 0.25)
    flat = padded_heights(heights).ravel()
    e = 1e-4
    for x_px in (4.2, 4.25):
        x = np.array([x_px, 5.3]) * PITCH
        gx = F.contact_reference(s, flat, np.zeros(1, np.intp), x[:, None], R, 4, MIN_CONTACT_DET)[0]
        z = [exact_centre_height(s, flat, 0, x + [d, 0.0]) for d in (-e, e)]
        assert gx[0] == pytest.approx((z[1] - z[0]) / (2 * e), rel=1e-3)


def test_equals_the_offset_surface_on_a_smooth_skin():
    """APF bumps (slopes up to 10 degrees): the slopes agree to 2 % of the largest, the curvatures to
    second order in the slope; at the flat top and on shallow slopes (< 3 degrees) to 1e-3."""
    rng = np.random.default_rng(0)
    s = SurfaceSampler(10, 10, PITCH, "catmull-rom")
    flat = padded_heights(apf_skins()).ravel()
    p, off = rng.uniform(2, 8, (2, 200)) * PITCH, s.world_offsets(rng.integers(0, 2, 200))
    ball = RollingBall(display_config(), 1 / 520)
    _, hx, hy, hxx, hxy, hyy = s.evaluate(flat, off, p)
    offset = np.stack(ball.offset_surface(hx, hy, hxx, hxy, hyy))
    foot = np.stack(F.contact_reference(s, flat, off, p, R, 4, MIN_CONTACT_DET))
    assert np.abs(foot[:2] - offset[:2]).max() <= 0.02 * np.abs(offset[:2]).max()
    shallow = np.hypot(hx, hy) < math.tan(math.radians(3))
    np.testing.assert_allclose(foot[:2, shallow], offset[:2, shallow], atol=1e-3)
    np.testing.assert_allclose(foot[2:, shallow], offset[2:, shallow], atol=0.02 * np.abs(offset[2:]).max())


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_static_slope_rolls_at_three_fifths_g_sin_cos_with_the_footprint(backend):
    deg = 2.0
    plane = np.repeat((1.0 + np.tan(np.radians(deg)) * (CX - 0.5) * 60.0)[:, None], 10, axis=1)
    d = AnalyticDisplay(
        display_config(dissipation=NO_DISSIPATION, actuator_tau_s=0.0),
        [BallSpec()],
        analytic={"contact": "footprint", "backend": backend},
    )
    d.reset(np.array([[6.0, 5.0]]))
    d.set_actual_heights_mm(plane)
    for _ in range(13):
        s = d.advance()
    a = units.px_to_m(s.velocities[0, 0], 60.0) / s.timestamp
    th = math.radians(deg)
    assert a / (-0.6 * units.G_M_S2 * math.sin(th) * math.cos(th)) == pytest.approx(1.0, abs=1e-9)


def test_a_ball_beside_a_pad_edge_is_pushed_only_with_the_footprint():
    """A ball resting 0.2 pixel below a 0.1-pixel square-pad edge (its centre on the flat, its footprint
    over the edge): the offset surface leaves it at rest, the footprint rolls it away from the pad;
    the numba kernel and the numpy path agree to 1e-9 pixel."""
    cfg = display_config(skin_interpolation="square", skin_transition_px=0.1, dissipation=NO_DISSIPATION)
    heights = np.zeros((10, 10))
    heights[5:, :] = 10.0
    paths = {}
    for contact, backend in (("offset", "numba"), ("footprint", "numpy"), ("footprint", "numba")):
        b = AnalyticBatch(1, cfg, [BallSpec()], analytic={"contact": contact, "backend": backend})
        b.reset([0], np.array([[[4.8, 5.0]]]))
        b.set_actual_heights_mm([0], heights[None])
        paths[contact, backend] = np.array([b.step(heights[None]).positions[0, 0] for _ in range(13)])
    assert np.abs(paths["offset", "numba"] - [4.8, 5.0]).max() < 1e-9
    assert paths["footprint", "numba"][-1, 0] < 4.7
    np.testing.assert_allclose(paths["footprint", "numba"], paths["footprint", "numpy"], rtol=0, atol=1e-9)


def test_config_knob_validates():
    assert AnalyticConfig().footprint_n == 0
    assert AnalyticConfig(contact="footprint", footprint_samples_per_radius=6).footprint_n == 6
    with pytest.raises(ValueError, match="contact must be one of"):
        AnalyticConfig(contact="sphere")
    with pytest.raises(ValueError, match="footprint_samples_per_radius"):
        AnalyticConfig(contact="footprint", footprint_samples_per_radius=1)


def test_rolling_transfer_keeps_the_spin_when_the_contact_jumps():
    """Rolling down a 45-degree wall at V onto a flat floor: the angular momentum about the new contact
    point gives v' = (3/5) (V / sqrt 2 + (2/3) r omega), r omega = V (the offset surface's rule keeps
    V / sqrt 2); kinetic energy is lost in the impact. numba = numpy; no change on a constant plane."""
    speed = 0.2
    vx = speed / math.sqrt(2)  # horizontal part of the velocity along the wall (slope -1 along x)
    out = F.transfer(vx, 0.0, -1.0, 0.0, 0.0, 0.0)
    assert out[0] == pytest.approx(0.6 * (vx + 2.0 / 3.0 * speed), rel=1e-12) and out[1] == 0.0
    assert out[0] ** 2 < speed**2  # rolling energy (5/6) M |v|^2 lost, not gained
    assert F.transfer(0.3, -0.1, 0.2, 0.05, 0.2, 0.05) == pytest.approx((0.3, -0.1), rel=1e-12)
    assert F.transfer(0.3, -0.1, math.nan, 0.0, 0.2, 0.05) == (0.3, -0.1)  # first substep: no old plane
    rng = np.random.default_rng(2)
    v, g1, g2 = rng.normal(0, 0.2, (3, 2, 50))
    ref = F.transfer_reference(v[0], v[1], g1[0], g1[1], g2[0], g2[1])
    fast = np.array([F.transfer(*a) for a in zip(v[0], v[1], g1[0], g1[1], g2[0], g2[1])]).T
    np.testing.assert_allclose(fast, np.stack(ref), rtol=1e-12, atol=1e-15)


def test_an_apf_run_on_the_smooth_skin_is_the_offset_surfaces():
    """The position run (2, 8) -> (8, 2), 10 s, Catmull-Rom skin: the footprint contact (with its rolling
    transfer) stays within 0.02 pixel of the offset surface's path."""
    from baselines.apf.batched import BatchedAPF

    paths = []
    for contact in ("offset", "footprint"):
        b = AnalyticBatch(1, display_config(), [BallSpec()], analytic={"contact": contact, "backend": "numba"})
        s = b.reset([0], np.array([[[2.0, 8.0]]]))
        apf, path = BatchedAPF(), []
        for _ in range(260):
            desired = 1.5 * (np.array([8.0, 2.0]) - s.positions)  # Eq. 19's attractor (a_v = 1.5)
            s = b.step(apf.surface(s.positions, s.velocities, desired))
            path.append(s.positions[0, 0])
        paths.append(np.array(path))
    assert np.linalg.norm(paths[1][-1] - [8.0, 2.0]) < 0.5  # it got there
    assert np.linalg.norm(paths[0] - paths[1], axis=1).max() < 0.02
