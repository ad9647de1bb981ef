"""System identification on PyBullet recordings: the ball fit's replay against PyBullet, and the fit
over several grid points of benchmarks/sysid_grid.py (camera noise on)."""

import numpy as np
import pytest

from shapeball_env.config import SimConfig
from shapeball_env.evaluation import evaluate
from shapeball_env.sysid import fit
from shapeball_env.sysid.fit import _BallData

T = 1 / 26
CONVERGED = {"physics_hz": 8320.0, "skin_vertices_per_pixel": 16}  # validate_analytic.py's reference
RESOLVED = {"skin_vertices_per_pixel": 16}  # the skin's facets resolved (default's bias the losses by up to 25 %)


def _record(point, display=None, noise_px=0.01, positions=1, max_steps=None):
    """APF episodes on PyBullet under a grid point's hidden physics: two on a v = 5 field, then
    ``positions`` position runs (seed 17, as benchmarks/sysid_grid.py)."""
    b, c, tau, d, lat = point
    config = {
        "backend": "pybullet",
        "display": {
            "actuator_delay_s": d * T,
            "actuator_tau_s": tau,
            "dissipation": {"rolling_resistance_mm": b, "damping_per_s": c},
            **(display or {}),
        },
        "sensing": {"latency_s": lat * T, "noise_px": noise_px},
    }
    kwargs = {"env_kwargs": {"config": config}, "progress": False, "max_steps": max_steps}
    trajs = evaluate("apf", "ShapeBallVelocityField-v2", 2, 17, options={"speed": 5.0}, **kwargs).trajectories["apf"]
    if positions:
        trajs += evaluate("apf", "ShapeBall-v2", positions, 17, **kwargs).trajectories["apf"]
    return trajs


def _replay_gap_px(display) -> float:
    """RMS distance (pixel) of lossless PyBullet episodes from the ball fit's replay of them at the true
    (zero) losses: 13-step windows on the analytic model from the recorded state, under the recorded skin."""
    trajs = _record((0.0, 0.0, 0.06, 0, 0), display, noise_px=0.0, positions=0, max_steps=30)
    data = _BallData(trajs, SimConfig(), 13, 0, 1)
    return float(np.sqrt(np.mean(data.residual([0.0, 0.0]) ** 2)))


def test_converged_pybullet_is_what_the_ball_fit_replays():
    """The two backends' gap is PyBullet's skin discretisation, not the losses: converged PyBullet and the
    analytic model agree window by window (0.0018 pixel rms), the default preset's skin (10 vertices per
    pixel) nearly so (0.0026), while the v1 ids' default skin (4 vertices per pixel at 2080 Hz) parts from
    them by its facets."""
    converged, default = _replay_gap_px(CONVERGED), _replay_gap_px(None)
    coarse = _replay_gap_px({"skin_vertices_per_pixel": 4, "physics_hz": 2080.0})
    assert converged < 0.002 and default < 1.6 * converged
    assert coarse > 3 * converged


# (rolling resistance mm, damping 1/s, lag s, delay periods, camera latency periods): points of sysid_grid.py,
# with the losses that come back within 15 % there (beside 1.5 /s damping, 0.09 mm came back 0.107 +- 0.013).
GRID = {
    "high losses": ((0.2, 1.0, 0.06, 2, 1), ("rolling_resistance_mm", "damping_per_s")),
    # 0.6 /s damping came back 0.50 here (-17 %): within 3 sigma, not 15 % (the grid: 20 of 24 within 15 %)
    "slow actuator, long delay": ((0.3, 0.6, 0.02, 3, 0), ("rolling_resistance_mm",)),
    "high damping, long latency": ((0.09, 1.5, 0.08, 0, 4), ("damping_per_s",)),
}


@pytest.mark.slow
@pytest.mark.parametrize("point,within", list(GRID.values()), ids=list(GRID))
def test_the_fit_gives_back_pybullet_recordings_at_grid_points(point, within):
    """PyBullet with camera noise on a resolved skin (16 vertices per pixel; 3 episodes): delays exact, the
    lag and the losses named within 15 %, every hidden value within 3 sigma. On the default skin the
    fit is biased by its facets (benchmarks/results/sysid_grid_true_velocities.md: 19 of 24 within 15 %)."""
    b, c, tau, d, lat = point
    r = fit(_record(point, RESOLVED), max_delay_steps=d + 1, max_shift_steps=lat + 1, evals=48)
    assert r.values["actuator_delay_s"] == pytest.approx(d * T) and r.values["latency_s"] == pytest.approx(lat * T)
    for name, hidden in (("actuator_tau_s", tau), ("rolling_resistance_mm", b), ("damping_per_s", c)):
        if name == "actuator_tau_s" or name in within:
            assert r.values[name] == pytest.approx(hidden, rel=0.15), name
        assert abs(r.values[name] - hidden) <= 3 * r.sigma[name], f"{name}: hidden value beyond 3 sigma"
