"""Parameter-shared multi-agent PPO (IPPO and MAPPO) on the batched analytic backend, with SB3's PPO.

One policy acts for every ball from its own agent observation; every (world, ball) pair of a
``MultiBallVectorEnv`` is a sample (``agent_vec_env.AgentPairVecEnv``). ``critic="independent"``
(IPPO): the critic sees the agent's observation; ``critic="central"`` (MAPPO): it also sees the
global state (``mappo.CentralCriticPolicy``), the actor never does. Rewards are normalised
(``VecNormalize``, reward only), so a model needs no statistics at inference.

A run folder holds ``config.yml`` (the ``MARLSpec``, marked ``kind: shared_agents``), ``model.zip``,
``best_model.zip`` (best mean return of the periodic evaluation), ``evaluations.npz`` (timesteps,
per-world returns, successes, constraint violations of each evaluation on ``n_eval_worlds`` fresh
analytic worlds), ``progress.log`` (one line per evaluation) and ``checkpoints/`` (model,
reward statistics and the Lagrange multiplier, written atomically; ``resume`` continues from the
newest). Timesteps count pair samples: world steps x balls.

``lagrangian`` (e.g. ``{"target": 0.05, "lr": 20.0, "init": 1.0}``): the obstacle clearance as a
constraint. The obstacle task's per-step ``collision_penalty`` (reward units per step closer than
``clearance_px``) becomes a multiplier lambda, updated after every rollout by projected gradient
ascent on the constraint, lambda <- max(0, lambda + lr * (violation rate - target)), the violation
rate being the fraction of the rollout's world episodes (finished, and running so far) in which a
ball came closer than ``clearance_px`` to an obstacle. The untrained ``apf_residual`` agent is the
APF: its action layer is zero-initialised.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import shapeball_env  # noqa: F401  (registers the env ids)
from baselines.apf import Geometry
from baselines.apf.batched import is_formation
from shapeball_env.envs.batch_core import core_of
from shapeball_env.plugins import RUN_CONFIG_FILE

from .agent_actions import AGENT_MAPS, make_agent_map
from .agent_vec_env import CRITICS, AgentPairVecEnv
from .train import atomic_save, latest_checkpoint, zero_output_layer, zip_timesteps

KIND = "shared_agents"
DEFAULT_CONFIG = {"observe_heights": False}


@dataclass
class MARLSpec:
    """Everything that defines a shared-agent run (saved as ``config.yml``). Steps count pair samples."""

    env_id: str = "ShapeBallMulti-v2"
    critic: str = "independent"  # "independent" (IPPO) | "central" (MAPPO)
    action: str = "bump"  # agents.agent_actions.AGENT_MAPS
    action_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    n_timesteps: int = 2_000_000
    n_worlds: int = 128
    n_steps: int = 64
    batch_size: int = 2048
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    log_std_init: float = -0.5
    reward_mix: float = 0.0
    velocity_scale_px_s: float = 5.0
    config: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_CONFIG))  # EnvConfig of training and eval
    lagrangian: dict[str, float] | None = None
    eval_freq: int = 200_000
    n_eval_worlds: int = 32
    checkpoint_freq: int = 200_000
    kind: str = KIND

    def __post_init__(self):
        if self.critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {self.critic!r}")
        if self.action not in AGENT_MAPS:
            raise ValueError(f"action must be one of {sorted(AGENT_MAPS)}, got {self.action!r}")
        for name in ("n_timesteps", "n_worlds", "n_steps", "batch_size", "n_epochs", "eval_freq", "n_eval_worlds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.lagrangian is not None:
            unknown = set(self.lagrangian) - {"target", "lr", "init"}
            if unknown or not 0 <= self.lagrangian.get("target", 0.05) < 1:
                raise ValueError(f"lagrangian takes target in [0, 1), lr, init; got {self.lagrangian!r}")

    def env_config(self) -> dict[str, Any]:
        return {**DEFAULT_CONFIG, **self.config}


def is_marl_config(data: Any) -> bool:
    """Whether a parsed ``config.yml`` is a shared-agent run's."""
    return isinstance(data, dict) and data.get("kind") == KIND


def spec_from(data: dict) -> MARLSpec:
    data = {k: v for k, v in data.items() if k != "versions"}
    try:
        return MARLSpec(**data)
    except TypeError as e:
        raise ValueError(f"not a valid shared-agent run config: {e}") from None


def load_spec(run_dir: str | Path) -> MARLSpec:
    path = Path(run_dir) / RUN_CONFIG_FILE
    return spec_from(yaml.safe_load(path.read_text()))


def make_vector_env(spec: MARLSpec, n_worlds: int):
    """The analytic ``MultiBallVectorEnv`` of the run's id and config."""
    return gym.make_vec(
        spec.env_id, num_envs=int(n_worlds), vectorization_mode="vector_entry_point", config=spec.env_config()
    )


def make_pair_env(spec: MARLSpec, n_worlds: int) -> AgentPairVecEnv:
    vec = make_vector_env(spec, n_worlds)
    env = vec.unwrapped
    agent_map = make_agent_map(
        spec.action, env.observation_spec, Geometry.of(core_of(env).cfg), is_formation(env), **spec.action_kwargs
    )
    return AgentPairVecEnv(vec, agent_map, spec.critic, spec.reward_mix, spec.velocity_scale_px_s)


def build_model(spec: MARLSpec, env):
    """A fresh PPO of the spec on the pair env; ``apf_residual``'s action layer zeroed (the APF)."""
    from stable_baselines3 import PPO

    arch = dict(pi=list(spec.net_arch), vf=list(spec.net_arch))
    kwargs: dict[str, Any] = dict(net_arch=arch, log_std_init=spec.log_std_init)
    policy: Any = "MlpPolicy"
    if spec.critic == "central":
        from .mappo import CentralCriticPolicy

        policy, kwargs["actor_dim"] = CentralCriticPolicy, env.observe.agent_size
    model = PPO(
        policy,
        env,
        n_steps=spec.n_steps,
        batch_size=spec.batch_size,
        n_epochs=spec.n_epochs,
        learning_rate=spec.learning_rate,
        gamma=spec.gamma,
        gae_lambda=spec.gae_lambda,
        clip_range=spec.clip_range,
        ent_coef=spec.ent_coef,
        policy_kwargs=kwargs,
        seed=spec.seed,
        device="cpu",
        verbose=0,
    )
    if spec.action == "apf_residual":
        zero_output_layer(model)
    return model


# -- evaluation on analytic worlds ----------------------------------------------------------------
def evaluate_analytic(model, spec: MARLSpec, n_worlds: int, seed: int, apf: bool = False) -> dict[str, np.ndarray]:
    """One deterministic episode of ``model`` (``apf``: the centralised APF instead) on each of
    ``n_worlds`` fresh analytic worlds (seeds seed + i):
    per world its return (the multi-ball env's reward, the balls' mean), success (every ball at its
    goal or in formation at the end, none lost), loss (a ball lost) and violation (a ball closer than
    the task's ``clearance_px`` to an obstacle at some step; False on tasks without obstacles)."""
    from .shared_policy import SharedAgentPolicy

    vec = make_vector_env(spec, n_worlds)
    if apf:
        from baselines.apf.batched import BatchedCentralAPFPolicy

        surfaces = BatchedCentralAPFPolicy.from_vector_env(vec).surface
    else:
        surfaces = SharedAgentPolicy(model, spec, vec).surfaces
    obs, info = vec.reset(seed=seed)
    n = vec.unwrapped.num_envs
    total, alive = np.zeros(n), np.ones(n, bool)
    success, lost, violated = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
    clearance = getattr(vec.unwrapped.task, "clearance_px", None)
    while alive.any():
        obs, reward, terminated, truncated, info = vec.step(surfaces(obs))
        total += np.where(alive, reward, 0.0)
        if clearance is not None and "obstacle_clearance" in info:
            violated |= alive & (np.asarray(info["obstacle_clearance"]) < clearance).any(axis=1)
        lost |= alive & np.asarray(info["balls_lost"]).any(axis=1)
        done = alive & (terminated | truncated)
        if "is_success" in info:
            success[done] = np.asarray(info["is_success"])[done]
        alive &= ~(terminated | truncated)
    vec.close()
    return {"returns": total, "successes": success, "lost": lost, "violations": violated}


# -- training -------------------------------------------------------------------------------------
class _Violations:
    """Per world: whether a ball came closer than ``clearance_px`` to an obstacle this episode, and
    the finished episodes' flags since the last ``rate()``."""

    def __init__(self, n_worlds: int, clearance_px: float):
        self.now, self.clearance, self.finished = np.zeros(n_worlds, bool), clearance_px, []

    def step(self, info: dict, done: np.ndarray) -> None:
        src = info.get("final_info", info) if done.any() else info
        if "obstacle_clearance" in src:
            self.now |= (np.asarray(src["obstacle_clearance"]) < self.clearance).any(axis=1)
        self.finished.extend(self.now[done].tolist())
        self.now[done] = False

    def rate(self) -> float:
        """Fraction of the episodes seen since the last call (finished, and running so far) in which
        the clearance was violated; the running ones carry on into the next."""
        out = float(np.mean(self.finished + self.now.tolist()))
        self.finished = []
        return out


def _callback(spec: MARLSpec, run_dir: Path, pair_env: AgentPairVecEnv, done_steps: int):
    from stable_baselines3.common.callbacks import BaseCallback

    log = run_dir / "progress.log"
    evals_file = run_dir / "evaluations.npz"
    lam_file = run_dir / "lagrange.json"

    class Callback(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.hist: dict[str, list] = {"timesteps": [], "results": [], "successes": [], "violations": []}
            self.best = -np.inf
            if done_steps and evals_file.exists():
                with np.load(evals_file) as z:
                    self.hist = {k: list(z[k]) for k in self.hist}
                self.best = float(np.max(np.mean(self.hist["results"], axis=1))) if self.hist["results"] else -np.inf
            self.next_eval = (self.num_timesteps // spec.eval_freq + 1) * spec.eval_freq
            self.next_ckpt = (self.num_timesteps // spec.checkpoint_freq + 1) * spec.checkpoint_freq
            self.violations = None
            if spec.lagrangian is not None:
                task = pair_env.task
                self.violations = _Violations(pair_env.worlds, float(task.clearance_px))
                lam = spec.lagrangian.get("init", float(task.collision_penalty))
                if lam_file.exists():
                    lam = json.loads(lam_file.read_text())["collision_penalty"]
                task.collision_penalty = float(lam)

        def _on_step(self) -> bool:
            if self.violations is not None:
                dones = np.asarray(self.locals["dones"]).reshape(pair_env.worlds, pair_env.n)[:, 0]
                self.violations.step(pair_env.last_info, dones)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += spec.eval_freq
                self._evaluate()
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += spec.checkpoint_freq
                save_checkpoint(self.model, run_dir, pair_env)
            return True

        def _on_rollout_end(self) -> None:
            if self.violations is None:
                return
            rate = self.violations.rate()
            task, lg = pair_env.task, spec.lagrangian
            task.collision_penalty = max(
                0.0, task.collision_penalty + lg.get("lr", 20.0) * (rate - lg.get("target", 0.05))
            )
            self.logger.record("lagrangian/violation_rate", rate)
            self.logger.record("lagrangian/collision_penalty", task.collision_penalty)

        def _evaluate(self) -> None:
            r = evaluate_analytic(self.model, spec, spec.n_eval_worlds, (spec.seed + 10_000) * 1_000_003)
            h = self.hist
            h["timesteps"].append(self.num_timesteps)
            h["results"].append(r["returns"])
            h["successes"].append(r["successes"])
            h["violations"].append(r["violations"])
            atomic_save(lambda tmp: np.savez(tmp, **{k: np.asarray(v) for k, v in h.items()}), evals_file)
            mean = float(r["returns"].mean())
            if mean > self.best:
                self.best = mean
                atomic_save(self.model.save, run_dir / "best_model.zip")
            lam = f" penalty {pair_env.task.collision_penalty:.2f}" if self.violations is not None else ""
            line = (
                f"{time.strftime('%H:%M:%S')} steps {self.num_timesteps} return {mean:.1f} success "
                f"{r['successes'].mean():.2f} lost {r['lost'].mean():.2f} violations {r['violations'].mean():.2f}"
                f"{lam} wall {time.perf_counter() - self.t0:.0f} s"
            )
            with open(log, "a") as f:
                f.write(line + "\n")

    return Callback()


def save_checkpoint(model, run_dir: Path, pair_env: AgentPairVecEnv) -> None:
    """Model, reward statistics and (with a constraint) the multiplier, each written atomically."""
    ck = run_dir / "checkpoints"
    ck.mkdir(exist_ok=True)
    steps = model.num_timesteps
    norm = model.get_vec_normalize_env()
    if norm is not None:
        atomic_save(norm.save, ck / f"model_vecnormalize_{steps}_steps.pkl")
    if hasattr(pair_env.task, "collision_penalty"):
        _save_multiplier(run_dir, pair_env)
    atomic_save(model.save, ck / f"model_{steps}_steps.zip")


def _save_multiplier(run_dir: Path, pair_env: AgentPairVecEnv) -> None:
    """The obstacle task's current ``collision_penalty`` (the Lagrange multiplier) as ``lagrange.json``."""
    penalty = {"collision_penalty": float(pair_env.task.collision_penalty)}
    atomic_save(lambda tmp: tmp.write_text(json.dumps(penalty)), run_dir / "lagrange.json")


def save_spec(spec: MARLSpec, run_dir: Path) -> None:
    import stable_baselines3
    import torch

    data = asdict(spec)
    data["versions"] = {"stable_baselines3": stable_baselines3.__version__, "torch": str(torch.__version__)}
    atomic_save(lambda tmp: tmp.write_text(yaml.safe_dump(data, sort_keys=False)), run_dir / RUN_CONFIG_FILE)


def train(spec: MARLSpec, run_dir: str | Path):
    """Train into ``run_dir`` from scratch, or resume from its newest checkpoint if it holds one; the
    final model is ``model.zip``. Returns the model."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ck = latest_checkpoint(run_dir)
    if (run_dir / RUN_CONFIG_FILE).exists():
        saved = load_spec(run_dir)
        if dataclasses.replace(saved, n_timesteps=spec.n_timesteps) != spec:
            raise ValueError(f"{run_dir} holds a run of another configuration; use another folder")
    save_spec(spec, run_dir)
    done = ck[1] if ck is not None else 0
    pair_env = make_pair_env(spec, spec.n_worlds)
    pair_env.seed((spec.seed + done) * 1_000_003)
    stats = run_dir / "checkpoints" / f"model_vecnormalize_{done}_steps.pkl"
    if ck is not None and stats.exists():
        env = VecNormalize.load(str(stats), pair_env)
    else:
        env = VecNormalize(pair_env, norm_obs=False, norm_reward=True, gamma=spec.gamma)
    if ck is None:
        model = build_model(spec, env)
    else:
        model = PPO.load(ck[0], env=env, device="cpu")
    model.set_logger(configure(str(run_dir / f"logs_{done}"), ["csv"]))
    remaining = spec.n_timesteps - done
    if remaining > 0:
        model.learn(remaining, callback=_callback(spec, run_dir, pair_env, done), reset_num_timesteps=ck is None)
    atomic_save(model.save, run_dir / "model.zip")
    if spec.lagrangian is not None:
        _save_multiplier(run_dir, pair_env)
    if not (run_dir / "best_model.zip").exists():
        atomic_save(model.save, run_dir / "best_model.zip")
    env.close()
    return model


def final_steps(run_dir: str | Path) -> int:
    """Pair samples the run's ``model.zip`` trained (0 if it has none)."""
    path = Path(run_dir) / "model.zip"
    return zip_timesteps(path) if path.exists() else 0
