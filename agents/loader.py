"""A trained run as a policy on the *unwrapped* shapeball env: SB3's ``predict`` in, heights out.

``load_agent(path, env)`` reads ``config.yml`` beside the model (``path`` is the run folder or a
model ``.zip`` in it, or in its ``checkpoints/``), and returns a ``TrainedPolicy`` whose
``predict(obs, state, episode_start, deterministic)`` takes the env's own observations (single or
batched, as ``evaluate_policy`` and the evaluation harness pass them) and returns actions in the
env's action space (heights in mm for the plain env). It re-applies the run's observation scaling
and action map itself, so the env needs no agents wrappers, and it runs on the hardware env too.
An env that appends the 10x10 heights to its observation while the run did not is accepted (the
trailing heights are dropped). A run trained with ``normalize`` and ``norm_obs`` applies its
``vecnormalize.pkl`` (a pickle: code, load only runs you trust) to observations.

``read_run(path, allow_list)`` reads every file loading a run needs (``config.yml``, the model,
``vecnormalize.pkl`` where used) once each, into memory, checking each one's bytes against the
allow-list (``shapeball_env.model_files``); the model is then loaded from those bytes, so a file
swapped on disk after the check is never what runs.
"""

from __future__ import annotations

import io
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from shapeball_env.model_files import MAX_TEXT_BYTES, AllowList, allow_list_of, read_checked
from shapeball_env.observation import ObservationSpec

from . import hyperparams as hpmod
from .actions import ActionMap, make_action_map
from .train import CONFIG_FILE, VECNORMALIZE_FILE, RunSpec, algo_class, apply_wrappers, normalize_kwargs
from .wrappers import ActionMapWrapper, ScaleObservation, heights_to_action, scale_observation


def find_run(path: str | Path) -> tuple[Path, Path]:
    """(run folder, model file) for a run folder or a model zip inside it."""
    p = Path(path)
    if p.is_dir():
        for name in ("model.zip", "best_model.zip"):
            if (p / name).exists():
                return p, p / name
        raise FileNotFoundError(f"{p} has no model.zip or best_model.zip")
    if p.suffix != ".zip":
        p = p.with_suffix(".zip")
    for run in (p.parent, p.parent.parent):
        if (run / CONFIG_FILE).exists():
            return run, p
    raise FileNotFoundError(f"no {CONFIG_FILE} beside {p} (or one folder up)")


class TrainedPolicy:
    def __init__(self, model, spec: RunSpec, env: gym.Env, obs_normalizer=None):
        self.model, self.spec, self.env, self.obs_normalizer = model, spec, env, obs_normalizer
        self.observation_space, self.action_space = env.observation_space, env.action_space
        hp = spec.hyperparams
        ref = apply_wrappers(gym.make(spec.env_id, **(hp.get("env_kwargs") or {})), hp.get("env_wrapper"))
        self._scales, self._map_spec = None, None
        w = ref
        while isinstance(w, gym.Wrapper):
            if isinstance(w, ScaleObservation):
                self._scales = w._scales
            elif isinstance(w, ActionMapWrapper):
                self._map_spec = w.map.name
            elif not isinstance(
                w, (gym.wrappers.TimeLimit, gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)
            ):
                raise ValueError(f"the loader does not know how to replay wrapper {type(w).__name__}")
            w = w.env
        here = ObservationSpec.of(env)
        self._drop = _dropped_heights(ObservationSpec.of(ref), here)
        map_kwargs = next(
            (kw for name, kw in hpmod.wrapper_specs(hp.get("env_wrapper")) if name.endswith("ActionMapWrapper")), {}
        )
        map_kwargs = {k: v for k, v in map_kwargs.items() if k != "action"}
        self.map: ActionMap | None = make_action_map(self._map_spec, env, **map_kwargs) if self._map_spec else None
        self.h_max = float(here.max_height_mm)
        ref.close()

    # -- SB3 interface --------------------------------------------------------------------------
    def predict(
        self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        raws = self._split(observation)
        batched = isinstance(raws, list)
        raws = raws if batched else [raws]
        model_obs = [self._model_obs(r) for r in raws]
        if isinstance(model_obs[0], dict):
            stacked = {k: np.stack([o[k] for o in model_obs]) for k in model_obs[0]}
        else:
            stacked = np.stack(model_obs)
        if self.obs_normalizer is not None:
            stacked = self.obs_normalizer.normalize_obs(stacked)
        actions, _ = self.model.predict(stacked, deterministic=deterministic)
        out = []
        for a, raw in zip(actions, raws):
            heights = self.map.heights(a, raw) if self.map is not None else a
            out.append(heights_to_action(heights, self.action_space, self.h_max))
        out = np.stack(out)
        return (out if batched else out[0]), state

    def __call__(self, observation):
        return self.predict(observation)[0]

    def reset(self) -> None:
        """Stateless (kept for the interface the APF policy also offers)."""

    # -- internals ------------------------------------------------------------------------------
    def _split(self, observation):
        """A single raw observation, or a list of them from a batch."""
        if isinstance(observation, dict):
            vec = np.asarray(observation["observation"])
            if vec.ndim == 1:
                return {k: np.asarray(v) for k, v in observation.items()}
            return [{k: np.asarray(v)[i] for k, v in observation.items()} for i in range(len(vec))]
        vec = np.asarray(observation)
        return vec if vec.ndim == 1 else list(vec)

    def _model_obs(self, raw):
        raw = self._fit(raw)
        return scale_observation(self._scales, raw) if self._scales is not None else raw

    def _fit(self, raw):
        """The raw observation as the run's env laid it out (float32): without heights it did not observe."""

        def cut(v):
            v = np.asarray(v, np.float32)
            return v if self._drop is None else np.delete(v, self._drop)

        if isinstance(raw, dict):
            return {**raw, "observation": cut(raw["observation"])}
        return cut(raw)


def _dropped_heights(run: ObservationSpec, here: ObservationSpec) -> slice | None:
    """Where the heights lie that the env (``here``) observes and the run's env did not, or None
    when the layouts agree; ValueError for any other difference."""
    if here.fields == run.fields and here.goal_dict == run.goal_dict:
        return None
    if (
        here.observe_heights
        and not run.observe_heights
        and here.goal_dict == run.goal_dict
        and tuple(f for f in here.fields if f[0] != "heights") == run.fields
    ):
        return here.slices["heights"]
    raise ValueError(f"observation layout {here.fields} differs from the model's {run.fields}")


def loads_vecnormalize(spec: RunSpec) -> bool:
    """Whether loading the run unpickles its ``vecnormalize.pkl`` (normalised observations)."""
    kw = normalize_kwargs(spec.hyperparams)
    return kw is not None and kw.get("norm_obs", True)


@dataclass(frozen=True)
class RunFiles:
    """A run's files as read (once each) and checked: its config parsed, the model and the
    ``vecnormalize.pkl`` as bytes (None when the run does not normalise observations)."""

    run_dir: Path
    model_path: Path
    spec: RunSpec
    model: bytes
    vecnormalize: bytes | None


def spec_of(data: bytes, path: str | Path) -> RunSpec:
    """The ``RunSpec`` in a ``config.yml``'s bytes (``path`` names it in errors)."""
    try:
        loaded = yaml.safe_load(data.decode("utf-8"))
        loaded.pop("versions", None)
        return RunSpec(**loaded)
    except (yaml.YAMLError, UnicodeDecodeError, AttributeError, TypeError) as e:
        raise ValueError(f"{path} is not a valid run config: {e}") from None


def read_run(
    path: str | Path, allow_list: str | Path | AllowList | None = None, config: bytes | None = None
) -> RunFiles:
    """Every file loading the run (folder or model zip) reads, each opened and read once and, with an
    ``allow_list`` (``sha256sum`` format), refused unless the SHA-256 of the bytes read is listed:
    ``config.yml`` (or ``config``: its bytes, read and checked by the caller), the model and, once the
    checked config says observations are normalised, ``vecnormalize.pkl``. Anything that is not a
    regular file (a FIFO, a device) is refused."""
    run_dir, model_path = find_run(path)
    allowed = allow_list_of(allow_list)
    config_path = run_dir / CONFIG_FILE
    if config is None:
        config = read_checked(config_path, allowed, MAX_TEXT_BYTES)
    spec = spec_of(config, config_path)
    model = read_checked(model_path, allowed)
    vecnormalize = read_checked(run_dir / VECNORMALIZE_FILE, allowed) if loads_vecnormalize(spec) else None
    return RunFiles(run_dir, model_path, spec, model, vecnormalize)


def load_agent(
    path: str | Path,
    env: gym.Env | None = None,
    allow_list: str | Path | AllowList | None = None,
    config: bytes | None = None,
) -> TrainedPolicy:
    """A trained run (folder or model zip) as a ``TrainedPolicy`` for ``env`` (default: the run's
    env), loaded from the bytes ``read_run(path, allow_list, config)`` read and checked."""
    files = read_run(path, allow_list, config)
    spec = files.spec
    if env is None:
        env = gym.make(spec.env_id, **(spec.hyperparams.get("env_kwargs") or {}))
    custom = None
    if spec.algo != "ppo":  # inference only: no replay buffer (HER's would need the training env)
        from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

        dict_obs = isinstance(env.observation_space, gym.spaces.Dict)
        custom = {
            "buffer_size": 1,
            "replay_buffer_kwargs": {},
            "replay_buffer_class": DictReplayBuffer if dict_obs else ReplayBuffer,
        }
    model = algo_class(spec.algo).load(io.BytesIO(files.model), device="cpu", custom_objects=custom)
    norm = None
    if files.vecnormalize is not None:
        norm = pickle.loads(files.vecnormalize)  # noqa: S301 - the run's own statistics, documented as code
        norm.training = False
    return TrainedPolicy(model, spec, env, norm)
