"""One config for every shapeball env (simulated or hardware), passed as ``gym.make(id, config={...})``.

Fields (units in names): ``preset`` a fidelity preset of ``config.PRESETS``; ``display`` overrides of
``SimConfig`` fields; ``sensing`` fields of ``SensingConfig``; ``task_params`` keyword parameters
of the task class; ``observe_heights`` appends the 10x10 actual heights (mm) to observations;
``off_surface_penalty`` (1000) is subtracted from the reward of a step in which a ball is lost where
the task counts that as failure (large enough that dropping the ball early never beats staying on:
a 10 s episode far from the goal costs about -d x 260, a few hundred to a thousand); ``render_scale`` is
image pixels per surface pixel; ``backend`` the simulator an env builds when it is given no display
(``backends.BACKENDS``, in every env kind): ``"pybullet"`` (default, the reference physics:
``SimDisplay``) or ``"analytic"`` (the batched rolling model of ``shapeball_env.analytic``), with
``analytic`` the fields of
``AnalyticConfig`` (physics rate, numpy/numba, skin push); ``physics`` a named physical model of
``config.PHYSICS_PRESETS`` (``"default"``, or ``"paper"``: calibrated to the paper's experiments), its
display and sensing values applied under the ``display`` and ``sensing`` overrides.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..analytic import AnalyticConfig
from ..config import (
    SensingConfig,
    SimConfig,
    check_fields,
    check_number,
    display_config,
    from_dict,
    physics_preset,
)
from .backends import backend

MAX_RENDER_SCALE = 256  # image pixels per surface pixel (a 10 x 10 display renders at most 2560 x 2560)


@dataclass(frozen=True)
class EnvConfig:
    preset: str = "default"
    display: dict[str, Any] = field(default_factory=dict)
    sensing: dict[str, Any] = field(default_factory=dict)
    task_params: dict[str, Any] = field(default_factory=dict)
    observe_heights: bool = True
    off_surface_penalty: float = 1000.0
    render_scale: int = 48
    backend: str = "pybullet"
    analytic: dict[str, Any] = field(default_factory=dict)
    physics: str = "default"

    def __post_init__(self):
        check_fields(self)
        backend(self.backend)  # a name of backends.BACKENDS
        physics_preset(self.physics)
        check_number("off_surface_penalty", self.off_surface_penalty, 0)
        check_number("render_scale", self.render_scale, 4, MAX_RENDER_SCALE, integer=True)
        # Fail at construction, not at first use.
        self.display_config()
        self.sensing_config()
        self.analytic_config()

    def display_config(self) -> SimConfig:
        return display_config(self.preset, **{**physics_preset(self.physics)["display"], **self.display})

    def sensing_config(self) -> SensingConfig:
        return from_dict(SensingConfig, {**physics_preset(self.physics)["sensing"], **self.sensing})

    def analytic_config(self) -> AnalyticConfig:
        return from_dict(AnalyticConfig, self.analytic)


def env_config(config: EnvConfig | dict | None) -> EnvConfig:
    return from_dict(EnvConfig, config)
