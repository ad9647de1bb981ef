"""A parameter-shared multi-agent model on the hardware multi-ball env (device emulator, lock-step),
unchanged: the untrained APF-parameter residual model commands exactly what the centralised APF does."""

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("numba")

import shapeball_env  # noqa: E402,F401  (registers the ids)
from agents.agent_actions import make_agent_map  # noqa: E402
from agents.agent_vec_env import AgentPairVecEnv  # noqa: E402
from agents.marl import MARLSpec, build_model  # noqa: E402
from agents.shared_policy import SharedAgentPolicy  # noqa: E402
from baselines.apf import Geometry  # noqa: E402
from baselines.apf.multi_policy import CentralAPFPolicy  # noqa: E402


def test_untrained_residual_model_is_the_apf_on_the_hardware_env(make_emulator, emulator_host_config):
    spec = MARLSpec(action="apf_residual", n_worlds=2, n_steps=16, batch_size=32)
    vec = gym.make_vec(
        "ShapeBallMulti-v2", num_envs=2, vectorization_mode="vector_entry_point", n_balls=2, config=spec.env_config()
    )
    base = vec.unwrapped
    agent_map = make_agent_map("apf_residual", base.observation_spec, Geometry.of(base.core.cfg))
    model = build_model(spec, AgentPairVecEnv(vec, agent_map))
    emu = make_emulator(n_balls=2, start_px=[[3.0, 6.0], [7.0, 6.0]], lockstep=True)
    env = gym.make(
        "ShapeBallHardwareMulti-v0",
        hardware=emulator_host_config(emu),
        config={"task_params": {"start": [[3.0, 7.0], [7.0, 7.0]], "goal": [[3.5, 3.5], [6.5, 3.5]]}},
    )
    try:
        policy, apf = SharedAgentPolicy(model, spec, env), CentralAPFPolicy.from_env(env)
        obs, _ = env.reset(seed=0)
        for _ in range(15):
            action = policy.predict(obs)[0]
            np.testing.assert_allclose(action, apf.predict(obs)[0], atol=1e-5)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    finally:
        env.close()
    assert emu.status()["violations"] == 0
