"""Two rolling hollow balls colliding: both backends against the closed form of a frictionless contact.

A ball rolling at u into a ball at rest, no friction between the balls, restitution e: the impact parts
them at e times the approach speed and leaves their spin; the skin's friction then turns spin and speed
into rolling (angular momentum about each skin contact kept), so the normal parts of the rolling
velocities end at (1 - e_r) u.n / 2 and (1 + e_r) u.n / 2, e_r = max((3/5)(1 + e) - 1, 0) (I = (2/3) M r^2;
below e = 2/3 the balls touch again until they roll together), the tangential parts unchanged. On
PyBullet the spin and the skin's friction act as they are; the analytic model applies e_r at once.
Balls at different heights (one riding a slope) touch 2r apart in 3-D, nearer than 2r horizontally.
"""

import numpy as np
import pytest

from shapeball_env.analytic import AnalyticBatch, AnalyticDisplay
from shapeball_env.analytic.contacts import rolling_restitution
from shapeball_env.config import NO_DISSIPATION, display_config
from shapeball_env.display import BallSpec
from shapeball_env.sim.sim_display import SimDisplay

SPEED_PX_S = 2.0
RADIUS_PX = 20.0 / 60.0


def collide(cls, offset_px: float, analytic: dict | None = None, **fields) -> np.ndarray:
    """Both balls' velocities (2, 2) pixel/s 2 s after ball 0 was launched at ball 1, ``offset_px`` to its side
    (``analytic``: the analytic backend's settings)."""
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=NO_DISSIPATION, **fields)
    d = cls(cfg, [BallSpec(), BallSpec()], **({} if analytic is None else {"analytic": analytic}))
    d.reset(np.array([[3.0, 5.0], [4.5, 5.0 + offset_px]]), seed=0)
    d.advance()  # at rest on the skin
    d.set_ball_velocities_px_s(np.array([[SPEED_PX_S, 0.0], [0.0, 0.0]]))
    for _ in range(52):
        s = d.advance()
    d.close()
    return s.velocities


def closed_form(offset_px: float, restitution: float = 0.0) -> np.ndarray:
    n = np.array([np.sqrt((2 * RADIUS_PX) ** 2 - offset_px**2), offset_px]) / (2 * RADIUS_PX)  # from ball 0 to 1
    u = np.array([SPEED_PX_S, 0.0])
    given = 0.5 * (1.0 + rolling_restitution(restitution)) * (u @ n) * n
    return np.stack([u - given, given])


@pytest.mark.parametrize("cls", [SimDisplay, AnalyticDisplay], ids=["pybullet", "analytic"])
@pytest.mark.parametrize("offset_px", [0.0, 0.4], ids=["head-on", "glancing"])
@pytest.mark.parametrize("restitution", [0.0, 1.0], ids=["inelastic", "elastic"])
def test_a_collision_of_two_rolling_balls_ends_as_the_closed_form(cls, offset_px, restitution):
    """Elastic: head-on 0.4 u and 0.6 u (e_r = 0.2; point masses would give 0 and u). PyBullet's elastic
    impact passes 2 % more (0.038 pixel/s at u = 2 pixel/s head-on, 0.045 glancing) at 2080 Hz; its restitution is
    not converged (inelastic at 8320 Hz), so this holds at the default preset."""
    v = collide(cls, offset_px, ball_restitution=restitution)
    np.testing.assert_allclose(v, closed_form(offset_px, restitution), atol=0.03 if restitution == 0 else 0.05)
    # rolling momentum kept; PyBullet's triangulated skin turns the pair aside by up to 0.035 pixel/s (0.024 at
    # its converged 16 vertices per pixel and 8320 Hz)
    np.testing.assert_allclose(v.sum(axis=0), [SPEED_PX_S, 0.0], atol=0.03 if cls is AnalyticDisplay else 0.04)


def test_restitution_below_two_thirds_still_ends_rolling_together():
    """e = 0.5: the balls part, the skin's friction brings the striker back, and they end as if inelastic."""
    for cls in (SimDisplay, AnalyticDisplay):
        np.testing.assert_allclose(collide(cls, 0.0, ball_restitution=0.5), closed_form(0.0), atol=0.03)


def plane_mm(deg: float) -> np.ndarray:
    """Actuator heights (mm) of a plane rising along x at ``deg``, 1 mm at the first actuator."""
    return np.repeat((1.0 + np.tan(np.radians(deg)) * np.arange(10) * 60.0)[:, None], 10, axis=1)


def closest_on_slope(cls, offset_px: float, **kwargs) -> float:
    """Least horizontal centre distance (pixel) of a ball rolling 2 s down a 2-degree plane from (6, 5 + offset)
    into a static ball at (4, 5) (held at the flat skin's height: the rolling ball rides ~9.6 mm higher)."""
    cfg = display_config("default", actuator_tau_s=0.0, dissipation=NO_DISSIPATION)
    d = cls(cfg, [BallSpec(), BallSpec(static=True)], **kwargs)
    d.reset(np.array([[6.0, 5.0 + offset_px], [4.0, 5.0]]), seed=0)
    d.set_actual_heights_mm(plane_mm(2.0))
    gap = min(np.linalg.norm(np.subtract(*d.advance().positions)) for _ in range(52))
    d.close()
    return gap


@pytest.mark.parametrize("offset_px", [0.0, 0.25], ids=["head-on", "glancing"])
def test_balls_at_different_heights_touch_in_3d_on_both_backends(offset_px):
    """Touching 2r apart in 3-D, the balls come 0.019 pixel nearer than 2r horizontally, alike on both backends
    (PyBullet 0.6466 / 0.6471, the analytic 0.6468 / 0.6473 pixel head-on / glancing; discs: 0.6667)."""
    bullet, analytic = closest_on_slope(SimDisplay, offset_px), closest_on_slope(AnalyticDisplay, offset_px)
    assert analytic < 2 * RADIUS_PX - 0.015
    assert analytic == pytest.approx(bullet, abs=0.002)


def test_the_v0_ids_keep_the_disc_contact_on_the_analytic_backend():
    """``ball_contact="discs"``: 2r apart horizontally whatever the heights (the v0 ids' analytic contact)."""
    from shapeball_env.envs.v0 import pybullet_losses

    discs = closest_on_slope(AnalyticDisplay, 0.0, analytic={"ball_contact": "discs"})
    assert discs == pytest.approx(2 * RADIUS_PX, abs=1e-9)
    assert pybullet_losses({"backend": "analytic"}).analytic_config().ball_contact == "discs"
    assert pybullet_losses({"analytic": {"ball_contact": "3d"}}).analytic_config().ball_contact == "3d"
    with pytest.raises(ValueError, match="analytic.ball_contact must be one of"):
        AnalyticDisplay(display_config("default"), [BallSpec()], analytic={"ball_contact": "spheres"})


@pytest.mark.parametrize("friction", [0.0, 0.3], ids=["frictionless", "friction"])
def test_numba_contacts_in_3d_with_restitution_agree_with_numpy(friction):
    pytest.importorskip("numba")
    balls = [BallSpec(), BallSpec("blue"), BallSpec(static=True)]
    cfg = display_config("default", ball_restitution=0.9, ball_ball_friction=friction)
    paths = []
    for backend in ("numpy", "numba"):
        b = AnalyticBatch(4, cfg, balls, analytic={"backend": backend})
        b.reset(np.arange(4), np.array([[4.0, 4.0], [5.6, 4.2], [4.8, 5.0]])[None] + 0.1 * np.arange(4)[:, None, None])
        rng = np.random.default_rng(3)
        paths.append(np.array([b.step(rng.uniform(0, 20, (4, 10, 10))).positions for _ in range(40)]))
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)
    assert np.linalg.norm(paths[0][:, :, 0] - paths[0][:, :, 2], axis=-1).min() < 2 * RADIUS_PX  # they touched


def test_ball_restitution_must_be_in_0_1():
    with pytest.raises(ValueError, match=r"display.ball_restitution must be in \[0, 1\], got 1.5"):
        display_config("default", ball_restitution=1.5)


def closed_form_with_friction(offset_px: float, restitution: float, friction: float) -> np.ndarray:
    """Ball 0 rolling at u into ball 1 at rest, Coulomb friction mu between them, restitution e, flat skin.

    n = (cos phi, sin phi) from ball 0 to ball 1, u_n = u cos phi. Impact of free balls (the skin acts after
    it): normal impulse J1 = (1 + e) M u_n / 2. Ball 0 spins as it rolls (omega = z x v / r), so where they
    touch its surface slides past ball 1's at s = u (sin^2 phi, -sin phi cos phi, -cos phi), |s| = u; the
    friction impulse -F s / |s| on ball 0 (+ on ball 1) is at most mu J1 and at most M |s| / 5, which stops
    the sliding (each free ball's surface gives way at 1/M + r^2/I = 5/(2M); I = (2/3) M r^2). The skin
    then turns spin and speed into rolling, keeping each ball's angular momentum about its skin contact
    (the impulse P at the point r m from the centre changes the rolling velocity by (3/5) (P_h - m P_z) / M,
    m = n for ball 0, -n for ball 1): the normal parts as in ``closed_form``, the rolling impulse
    J = (5/6) (1 + e_r) M u_n (= J1 for e >= 2/3; below, the balls stay pressed together and the rest,
    J - J1, slides: F = min(mu J1, M u / 5) + mu (J - J1)), and the friction adds
    -(3/5) F / M (1, 0) to ball 0 and -(3/5) F / M (cos 2 phi, sin 2 phi) to ball 1: it brakes both balls,
    and turns ball 1 toward ball 0's line."""
    c, s = np.sqrt((2 * RADIUS_PX) ** 2 - offset_px**2) / (2 * RADIUS_PX), offset_px / (2 * RADIUS_PX)
    u, un = SPEED_PX_S, SPEED_PX_S * c
    total = (5 / 6) * (1 + rolling_restitution(restitution)) * un
    impact = min((1 + restitution) * un / 2, total)
    f = min(friction * impact, u / 5) + friction * (total - impact)
    v = closed_form(offset_px, restitution)
    return v - 0.6 * f * np.array([[1.0, 0.0], [c * c - s * s, 2 * s * c]])


@pytest.mark.parametrize("offset_px", [0.0, 0.4], ids=["head-on", "glancing"])
@pytest.mark.parametrize(
    "restitution, friction",
    [(1.0, 0.1), (1.0, 0.64), (0.0, 0.1), (0.0, 0.64)],
    ids=["elastic-sliding", "elastic-stopped", "inelastic-sliding", "inelastic-stopped-then-sliding"],
)
def test_friction_between_rolling_balls_ends_as_the_closed_form_on_the_analytic_backend(
    offset_px, restitution, friction
):
    """Elastic, mu = 0.1, head-on: 0.34 u and 0.54 u (frictionless: 0.4 u and 0.6 u); inelastic, mu = 0.64,
    head-on: 0.252 u both (the impact's sliding stops, F = M u / 5, then the pressed balls slide on)."""
    v = collide(AnalyticDisplay, offset_px, ball_restitution=restitution, ball_ball_friction=friction)
    expected = closed_form_with_friction(offset_px, restitution, friction)
    np.testing.assert_allclose(v, expected, atol=0.005)
    assert np.abs(expected - closed_form(offset_px, restitution)).max() > 0.05  # the friction shows


@pytest.mark.parametrize("offset_px", [0.0, 0.4], ids=["head-on", "glancing"])
def test_friction_between_balls_is_alike_on_both_backends(offset_px):
    """mu = 0.1, inelastic: head-on both backends leave both balls at 0.45 u (PyBullet 0.4495 / 0.4505 u). Glancing,
    PyBullet's friction pushes more across the normal (0.04 pixel/s more on ball 1's side speed and less on ball
    2's forward speed, at 4 or 10 skin vertices per pixel, 2080 or 8320 Hz, 10 or 50 solver iterations alike)."""
    bullet = collide(SimDisplay, offset_px, ball_ball_friction=0.1)
    analytic = collide(AnalyticDisplay, offset_px, ball_ball_friction=0.1)
    np.testing.assert_allclose(analytic, bullet, atol=0.03 if offset_px == 0 else 0.05)
    assert np.abs(analytic - collide(AnalyticDisplay, offset_px)).max() > 0.05  # the friction shows


def test_the_disc_contact_stays_frictionless():
    """The ``-v0`` ids' disc contact (their analytic results reproduce) ignores ``ball_ball_friction``."""
    discs = {"ball_contact": "discs"}
    v = collide(AnalyticDisplay, 0.4, ball_ball_friction=0.64, analytic=discs)
    np.testing.assert_array_equal(v, collide(AnalyticDisplay, 0.4, analytic=discs))


def test_friction_between_balls_brakes_a_head_on_collision_on_pybullet():
    """With the v0 ids' ball-ball friction (0.8^2) the spin rubs at the contact and both balls end slower."""
    v = collide(SimDisplay, 0.0, ball_ball_friction=0.64)
    assert v[0, 0] < 0.9 * 0.5 * SPEED_PX_S and abs(v[0, 0] - v[1, 0]) < 0.05


def obstacle_pass(config: dict, start_px) -> tuple[float, float]:
    """(least clearance pixel, side x + y - 10 there) of 60 APF steps from ``start_px`` to (8, 2) around the
    static ball at (5, 5), on the backend ``config``."""
    from shapeball_env.evaluation import evaluate

    res = evaluate(
        "apf",
        "ShapeBallObstacle-v2",
        1,
        0,
        options={"start": [start_px], "goal": [[8.0, 2.0]]},
        env_kwargs={"config": config},
        max_steps=60,
        progress=False,
    )
    path = res.trajectories[res.policies[0]][0].positions[:, 0]
    gap = np.linalg.norm(path - 5.0, axis=1)
    return float(gap.min()), float(path[gap.argmin()].sum() - 10.0)


def test_an_obstacle_run_passes_the_obstacle_alike_on_both_backends():
    """Started 0.1 pixel off the line through the obstacle, the ball passes on the same side within 0.05 pixel
    of the same clearance on both backends (analytic 0.740, PyBullet's default preset 0.738, the converged
    reference 0.702 pixel; the balls never touch). The run is sensitive: the APF's command
    drops to a few mm at step 30, by how much depending on where the ball is, so 0.016 pixel of path there
    become 0.04 pixel of clearance. On the line itself (the paper's layout) the run balances on the obstacle's
    ridge: either backend may turn it either way (its drift off the line shrinks 5-fold from 4 to 16 skin
    vertices per pixel on PyBullet, whatever the solver's rate or iterations)."""
    analytic = obstacle_pass({"backend": "analytic"}, [2.0, 8.1])
    bullet = obstacle_pass({"backend": "pybullet"}, [2.0, 8.1])
    assert analytic[0] == pytest.approx(bullet[0], abs=0.05)
    assert analytic[1] > 0.05 and bullet[1] > 0.05  # both on the start's side
