"""The paper's criteria as pass/fail, and all of them at once on the batched analytic backend.

``criteria(values)`` turns measured values into the list ``[{name, bound, value, pass}]`` that
``benchmarks/reproduce_paper.py`` writes to ``summary.json`` (PyBullet) and the calibration
(``benchmarks/calibrate_paper.py``) scores (analytic); both measure them on the experiments of
``paper_experiments``. The bounds are the paper's (Sec. IV, Figs. 4-6); where the paper gives a
qualitative statement the bound makes it a number:

==========================  ===========================================================  =========
name                        measured                                                     bound
==========================  ===========================================================  =========
rise_time_v{2..8}           median 10-90 % rise time of the speed along the field to v   <= 0.5 s
                            (s; 6 trials; a trial never reaching 90 % counts as its      (v = 8:
                            4 s length)                                                   <= 0.9)
direction_error_deg         worst |direction error| of the mean trajectory, n_theta 0-4  <= 5 deg
position_reached            trials within 0.5 pixel of the goal (fraction of 10)         1
position_held               trials staying within 1 pixel after reaching (fraction)      1
position_spread_px          path spread of the bundle up to the goal (pixel)             <= 1.5
obstacle_clearance          trials with clearance >= 1 pixel to the obstacle (fraction)  1
obstacle_reached            trials reaching the goal past the obstacle (fraction)        1
limit_cycle_in_band         time in the band 2.5-3.5 pixel (fraction, 4 trials)          >= 0.95
limit_cycle_orbits          orbits in 4 trials of 90 s (scaled to shorter trials)        >= 20
formation_time_s            median time to formation (s; 7 trials; never: 10 s)          <= 2.5
==========================  ===========================================================  =========

The rise times are measured, as the paper measured them, from the velocity the controller senses:
with camera-like sensing (the ``paper`` physics) the camera's samples at 260 Hz with its noise
through the paper's velocity filter (Eqs. 26-28). ``true_rise_criteria(values)`` gives the same
criteria from the true speed (``rise_time_true_v{2..8}``), reported beside them.

``shortfall(values)`` is each criterion's violation relative to its bound (0 when it passes); the
calibration minimises their sum.
"""

from __future__ import annotations

from ..plugins import BATCHED_POLICIES
from .paper_experiments import ORBIT_S, SPEEDS, experiments, run_batched


def rise_bound(v: float) -> float:
    return 0.5 if v < 8 else 0.9


# name -> (bound text, kind, bound): kind "max" passes value <= bound, "min" value >= bound
CRITERIA: dict[str, tuple[str, str, float]] = {
    **{f"rise_time_v{v}": (f"<= {rise_bound(v)} s (Fig. 4a)", "max", rise_bound(v)) for v in SPEEDS},
    "direction_error_deg": ("<= 5 deg (Fig. 4b: the mean paths follow the field)", "max", 5.0),
    "position_reached": ("10/10 (Fig. 5a)", "min", 1.0),
    "position_held": ("10/10 stay within 1 pixel (Fig. 5a: the ball settles)", "min", 1.0),
    "position_spread_px": ("<= 1.5 pixel (Fig. 5a: ~1)", "max", 1.5),
    "obstacle_clearance": (">= 1 pixel in 10/10 (Fig. 5b)", "min", 1.0),
    "obstacle_reached": ("10/10 (Fig. 5b)", "min", 1.0),
    "limit_cycle_in_band": (">= 0.95 of the time in 2.5-3.5 pixel (Fig. 5c)", "min", 0.95),
    "limit_cycle_orbits": (">= 20 orbits in 4 x 90 s (Fig. 5c)", "min", 20.0),
    "formation_time_s": ("<= 2.5 s (Fig. 6)", "max", 2.5),
}


def criteria(values: dict[str, float]) -> list[dict]:
    """``[{name, bound, value, pass}]`` for every criterion in ``values``."""
    out = []
    for name, (text, kind, bound) in CRITERIA.items():
        if name in values:
            v = float(values[name])
            ok = v <= bound + 1e-12 if kind == "max" else v >= bound - 1e-12
            out.append({"name": name, "bound": text, "value": v, "pass": bool(ok)})
    return out


def true_rise_criteria(values: dict[str, float]) -> list[dict]:
    """``criteria``'s Fig. 4a entries measured from the true speed (names ``rise_time_true_v{v}``)."""
    out = []
    for v in SPEEDS:
        name = f"rise_time_true_v{v}"
        if name in values:
            text, _, bound = CRITERIA[f"rise_time_v{v}"]
            x = float(values[name])
            out.append({"name": name, "bound": text, "value": x, "pass": bool(x <= bound + 1e-12)})
    return out


def shortfall(values: dict[str, float]) -> dict[str, float]:
    """Per criterion max(0, violation) / |bound| (0 where it passes)."""
    out = {}
    for name, (_, kind, bound) in CRITERIA.items():
        v = float(values[name])
        out[name] = max(0.0, (v - bound) if kind == "max" else (bound - v)) / abs(bound)
    return out


# -- all of them at once on the batched analytic backend ------------------------------------------------
def batched_paper_values(config: dict, seed: int = 0, orbit_s: float = ORBIT_S, trials: dict | None = None) -> dict:
    """Every criterion's value for the env ``config`` (forced onto the analytic backend), the APF of
    Tables I/II (the "apf" of ``plugins.BATCHED_POLICIES``, which the baselines package provides), the
    paper's trial counts (``trials`` overrides), limit-cycle trials of ``orbit_s``: the experiments of
    ``paper_experiments.experiments``, each run with every trial at once (``run_batched``)."""
    make_apf = BATCHED_POLICIES.factory("apf")
    values: dict[str, float] = {}
    for exp in experiments(seed, trials, orbit_s=orbit_s).values():
        runs, task = run_batched(exp, config, make_apf)
        values.update(exp.values(runs, task))
    return values
