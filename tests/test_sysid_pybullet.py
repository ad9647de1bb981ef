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
# (field speed pixel/s, policy): the episodes the sysid docs advise recording, one each: the APF on a field at
# 5 pixel/s, and launched at 2 and 8 pixel/s for 1 s, then coasting on a flat skin.
DESIGN = ((5.0, "apf"), (2.0, "apf-coast"), (8.0, "apf-coast"))


def _record(point, display=None, noise_px=0.01, design=DESIGN, max_steps=None, episodes=1):
    """Episodes on PyBullet under a grid point's hidden physics: ``episodes`` of each (field speed,
    policy) of ``design`` on a uniform field (seeds from 17, as benchmarks/sysid_grid.py)."""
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
    trajs = []
    for v, policy in design:
        run = evaluate(policy, "ShapeBallVelocityField-v2", episodes, 17, options={"speed": v}, **kwargs)
        trajs += run.trajectories[policy]
    return trajs


def _replay_gap_px(display) -> float:
    """RMS distance (pixel) of lossless PyBullet episodes from the ball fit's replay of them at the true
    (zero) losses: 13-step windows on the analytic model from the recorded state, under the recorded skin."""
    trajs = _record((0.0, 0.0, 0.06, 0, 0), display, noise_px=0.0, design=((5.0, "apf"),), max_steps=30, episodes=2)
    data = _BallData(trajs, SimConfig(), 13, 0, 1)
    return float(np.sqrt(np.mean(data.residual([0.0, 0.0]) ** 2)))


def test_converged_pybullet_is_what_the_ball_fit_replays():
    """The two backends' gap is PyBullet's skin discretisation, not the losses: converged PyBullet and
    the analytic model agree window by window (0.0018 pixel rms over these 30 steps), a skin of 4 vertex
    intervals per pixel at 2080 Hz (the v1 ids' default) parts from them by its facets (0.015); the default
    preset (10 per pixel, 4160 Hz) by 0.0026."""
    converged = _replay_gap_px(CONVERGED)
    coarse = _replay_gap_px({"skin_vertices_per_pixel": 4, "physics_hz": 2080.0})
    assert converged < 0.002
    assert coarse > 3 * converged


# (rolling resistance mm, damping 1/s, lag s, delay periods, camera latency periods): points of sysid_grid.py,
# whose results table (benchmarks/results/sysid_grid.md) has all 8: 24 of 24 values within 15 %, all within 3 sigma.
# Beside each, whether the fit reports no top speed (none is hidden): at 0.02 s lag this budget's search puts one
# at 343 mm/s, within 1.2x of the fastest recorded motion (the benchmark's 64 evaluations report none).
GRID = {
    "high losses": ((0.2, 1.0, 0.06, 2, 1), True),
    "slow actuator, long delay": ((0.3, 0.6, 0.02, 3, 0), False),
    "high damping, long latency": ((0.09, 1.5, 0.08, 0, 4), True),
    "both latencies": ((0.15, 0.8, 0.06, 2, 2), True),
}


@pytest.mark.slow
@pytest.mark.parametrize("point,no_top_speed", list(GRID.values()), ids=list(GRID))
def test_the_fit_gives_back_pybullet_recordings_at_grid_points(point, no_top_speed):
    """PyBullet at the default preset with camera noise, the advised design: delays exact, the lag
    and both losses within 15 %, every hidden value within 3 sigma (a budget of 48 evaluations per search
    and 192 windows, where the benchmark takes 64 and 512)."""
    b, c, tau, d, lat = point
    r = fit(
        _record(point),
        max_delay_steps=d + 1,
        max_shift_steps=lat + 1,
        evals=48,
        max_windows=192,
    )
    assert r.values["actuator_delay_s"] == pytest.approx(d * T) and r.values["latency_s"] == pytest.approx(lat * T)
    for name, hidden in (("actuator_tau_s", tau), ("rolling_resistance_mm", b), ("damping_per_s", c)):
        assert r.values[name] == pytest.approx(hidden, rel=0.15), name
        assert abs(r.values[name] - hidden) <= 3 * r.sigma[name], f"{name}: hidden value beyond 3 sigma"
    if no_top_speed:
        assert r.values["actuator_max_rate_mm_s"] == 0.0  # none hidden: none seen
