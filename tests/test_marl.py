"""Parameter-shared multi-agent PPO: the (world, ball) pair env, MAPPO's critic, the APF-parameter
residual (the untrained agent is the APF), the Lagrangian clearance constraint, the reward options,
and trained models acting on the PettingZoo env and the centralised env through the harness."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("numba")

import torch  # noqa: E402

import shapeball_env  # noqa: E402,F401
from agents.actions import make_action_map  # noqa: E402
from agents.agent_actions import AgentAPFResidual, AgentBump  # noqa: E402
from agents.marl import MARLSpec, build_model, evaluate_analytic, make_pair_env, train  # noqa: E402
from agents.plugin import load_run  # noqa: E402
from agents.shared_policy import SharedAgentPolicy  # noqa: E402
from baselines.apf import Geometry  # noqa: E402
from baselines.apf.batched import BatchedAPFPolicy  # noqa: E402
from baselines.apf.multi_policy import APFAgents  # noqa: E402
from shapeball_env.envs.parallel import parallel_env  # noqa: E402
from shapeball_env.tasks import make_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(n_worlds=8, n_steps=16, batch_size=48, n_epochs=2, eval_freq=10**9, checkpoint_freq=10**9)
ANALYTIC = {"backend": "analytic", "observe_heights": False}


def _moving_agent_obs(env_id: str = "ShapeBallMulti-v2", steps: int = 15):
    """Agent vectors (B * n, agent size) of balls the APF has set moving, and the vector env."""
    vec = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", config={"observe_heights": False})
    from baselines.apf.batched import BatchedCentralAPFPolicy

    apf = BatchedCentralAPFPolicy.from_vector_env(vec)
    obs, _ = vec.reset(seed=5)
    for _ in range(steps):
        obs, *_ = vec.step(apf.surface(obs))
    spec = vec.unwrapped.observation_spec
    return spec.agent_vectors(obs).reshape(-1, spec.agent_size), vec


def test_apf_residual_at_zero_is_the_apf_agent_exactly():
    agents, vec = _moving_agent_obs()
    spec = vec.unwrapped.observation_spec
    geometry = Geometry.of(vec.unwrapped.core.cfg)
    residual = AgentAPFResidual(spec, geometry)
    apf = APFAgents(spec, geometry)
    zero = residual.proposals(np.zeros((len(agents), 3)), agents)
    assert zero.max() > 1.0  # the balls move: the APF has bumps up
    np.testing.assert_array_equal(zero, apf.surface(agents))
    moved = residual.proposals(np.tile([1.0, 0.0, 0.0], (len(agents), 1)), agents)
    assert np.abs(moved - zero).max() > 0.5  # a residual moves the bump


def test_single_ball_apf_bump_at_zero_is_the_apf_exactly():
    vec = gym.make_vec("ShapeBallObstacle-v2", num_envs=3, vectorization_mode="vector_entry_point")
    apf = BatchedAPFPolicy.from_vector_env(vec)
    obs, _ = vec.reset(seed=1)
    for _ in range(10):
        obs, *_ = vec.step(apf.surface(obs))
    bump = make_action_map("apf_bump", vec)
    np.testing.assert_array_equal(bump.heights_batch(np.zeros((3, 3)), obs), apf.surface(obs))
    one = {k: v[0] for k, v in obs.items()}
    np.testing.assert_allclose(bump.heights(np.zeros(3), one), apf.surface(one), atol=1e-9)  # to rounding


def test_untrained_residual_agent_is_the_apf_on_the_pettingzoo_env():
    spec = MARLSpec(action="apf_residual", **TINY)
    model = build_model(spec, make_pair_env(spec, 2))
    env = parallel_env(task="position", n_balls=3, config=ANALYTIC)
    policy, apf = SharedAgentPolicy(model, spec, env), APFAgents.from_env(env)
    obs, _ = env.reset(seed=3)
    for _ in range(30):
        mine, theirs = policy(obs), apf(obs)
        for a in obs:
            np.testing.assert_array_equal(mine[a], theirs[a])
        obs, *_ = env.step(mine)
        if not env.agents:
            break


def test_pairs_are_world_ball_samples_with_each_balls_reward():
    spec = MARLSpec(**TINY)
    pairs = make_pair_env(spec, 3)
    pairs.seed(7)
    obs = pairs.reset()
    n = pairs.n
    assert obs.shape == (3 * n, pairs.spec.agent_size) and pairs.num_envs == 3 * n
    raw = pairs.spec.agent_vectors(pairs._global)
    np.testing.assert_allclose(obs[n + 2], pairs.observe.agent_scale.scale(raw[1, 2]))  # pair 5 = world 1, ball 2
    actions = np.random.default_rng(0).uniform(-1, 1, (3 * n, 3))
    _, reward, done, _ = pairs.step(actions)
    own = pairs.last_info["reward_per_ball"]
    np.testing.assert_allclose(reward, own.reshape(-1), rtol=1e-6)
    assert done.shape == (3 * n,)
    shared = make_pair_env(MARLSpec(reward_mix=1.0, **TINY), 3)
    shared.seed(7)
    shared.reset()
    _, reward, _, _ = shared.step(actions)
    np.testing.assert_allclose(reward, np.repeat(shared.last_info["reward_per_ball"].mean(axis=1), n), rtol=1e-6)


def test_mappo_critic_reads_the_global_state_and_the_actor_does_not():
    spec = MARLSpec(critic="central", **TINY)
    pairs = make_pair_env(spec, 2)
    model = build_model(spec, pairs)
    a = pairs.spec.agent_size
    assert pairs.observation_space.shape == (a + pairs.spec.size,)
    obs = torch.as_tensor(pairs.reset())
    changed = obs.clone()
    changed[:, a:] += 0.5  # another global state, the same agent observations
    policy = model.policy
    with torch.no_grad():
        for p in policy.value_net.parameters():
            p.add_(0.1)  # a critic that is not flat
        mean = policy.get_distribution(obs).distribution.mean
        torch.testing.assert_close(policy.get_distribution(changed).distribution.mean, mean)
        assert not torch.allclose(policy.predict_values(changed), policy.predict_values(obs))
    ippo = make_pair_env(MARLSpec(**TINY), 2)
    assert ippo.observation_space.shape == (a,)


def test_shared_policy_trains_and_its_loss_moves(tmp_path):
    spec = MARLSpec(n_timesteps=3 * 8 * 16 * 3, **{**TINY, "eval_freq": 8 * 16 * 3, "n_eval_worlds": 2})
    before = build_model(spec, make_pair_env(spec, 2)).policy.state_dict()
    model = train(spec, tmp_path / "run")
    after = model.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "run" / "logs_0" / "progress.csv")))
    losses = [float(r["train/loss"]) for r in rows if r.get("train/loss")]
    assert len(losses) >= 2 and len(set(losses)) == len(losses)
    with np.load(tmp_path / "run" / "evaluations.npz") as z:
        assert z["results"].shape[1] == 2 and len(z["timesteps"]) >= 2
    assert (tmp_path / "run" / "best_model.zip").exists()


def test_lagrange_multiplier_rises_while_the_clearance_is_violated(tmp_path):
    spec = MARLSpec(
        env_id="ShapeBallMultiObstacle-v2",
        n_timesteps=2 * 8 * 16 * 2,
        lagrangian={"target": 0.0, "lr": 50.0, "init": 1.0},
        config={"task_params": {"clearance_px": 6.0}},  # a clearance no ball keeps on this surface
        action="bump",
        **{**TINY, "n_steps": 64},
    )
    pairs = make_pair_env(spec, 8)
    from agents.marl import _Violations

    v = _Violations(8, 1.0)
    info = {"obstacle_clearance": np.array([[0.5, 2.0]] + [[2.0, 2.0]] * 7)}
    v.step(info, np.zeros(8, bool))
    v.step({"final_info": {"obstacle_clearance": np.full((8, 2), 3.0)}}, np.array([True, True] + [False] * 6))
    assert v.rate() == 1 / 10  # of 2 finished and 8 running episodes, world 0 came within 1 pixel
    train(spec, tmp_path / "run")
    import json

    penalty = json.loads((tmp_path / "run" / "lagrange.json").read_text())["collision_penalty"]
    assert penalty > 1.0  # the constraint was violated: the multiplier went up
    pairs.close()


def test_formation_side_error_reward_by_hand():
    t = make_task("formation", n_agents=3, reward_type="side_error", formation_bonus=2.0, target_side_px=4.0)
    sides_4_5_4 = np.array([[[1.0, 1.0], [5.0, 1.0], [5.0, 4.0]]])  # sides 4, 3, 5
    np.testing.assert_allclose(t.reward({}, sides_4_5_4, None), [[-1.0, -1.0, -1.0]])
    h = np.sqrt(12.0)
    exact = np.array([[[1.0, 1.0], [5.0, 1.0], [3.0, 1.0 + h]]])  # equilateral, side 4
    np.testing.assert_allclose(t.reward({}, exact, None), [[2.0, 2.0, 2.0]])
    with pytest.raises(ValueError, match="reward_type"):
        make_task("formation", n_agents=3, reward_type="area")


def test_limit_cycle_band_reward_by_hand():
    t = make_task("limit_cycle", reward_type="band", tangential_weight_s_per_px=0.2)
    pos = np.array([[[8.0, 5.0]], [[5.0, 9.0]], [[8.0, 5.0]]])
    vel = np.array([[[0.0, 2.0]], [[10.0, 0.0]], [[0.0, -1.0]]])
    # in band, 2 pixel/s counter-clockwise; out of band, 10 pixel/s clockwise clipped to 3.5; in band, 1 clockwise
    np.testing.assert_allclose(t.reward({}, pos, vel), [[1.4], [-0.7], [0.8]])
    speed = make_task("limit_cycle")
    assert speed.reward({}, pos, vel)[0, 0] < 0  # the default reward is unchanged: a speed error


def test_a_shared_run_loads_through_the_run_loader(tmp_path):
    spec = MARLSpec(critic="central", n_timesteps=8 * 16 * 3, **TINY)
    train(spec, tmp_path / "run")
    env = gym.make("ShapeBallMulti-v2", config={"backend": "analytic"})  # observes heights: they are dropped
    policy = load_run(tmp_path / "run", env)
    obs, _ = env.reset(seed=0)
    action = policy.predict(obs)[0]
    assert action.shape == env.action_space.shape and env.action_space.contains(action)
    r = evaluate_analytic(policy.model, spec, 2, 11)
    assert r["returns"].shape == (2,)
    with pytest.raises(ValueError, match="trained"):
        SharedAgentPolicy(policy.model, spec, gym.make("ShapeBallFormation-v2", config=ANALYTIC))


def test_agent_bump_sits_at_the_own_ball():
    agents, vec = _moving_agent_obs(steps=1)
    spec = vec.unwrapped.observation_spec
    bump = AgentBump(spec, Geometry.of(vec.unwrapped.core.cfg))
    h = bump.proposals(np.array([[0.0, 0.0, 1.0]]), agents[:1])[0]
    i, j = np.unravel_index(np.argmax(h), h.shape)
    x, y = spec.split_agent(agents[:1]).position[0]
    assert abs(i + 0.5 - x) <= 0.5 and abs(j + 0.5 - y) <= 0.5 and h.max() > 10.0


def test_untrained_single_ball_apf_bump_agent_is_the_apf(tmp_path):
    from agents.loader import load_agent
    from agents.train import RunSpec
    from agents.train import train as train_single

    spec = RunSpec(
        "ppo",
        "ShapeBallObstacle-v2",
        action="apf_bump",
        n_timesteps=16,
        hyperparams_file=str(ROOT / "agents" / "hyperparams" / "ppo_batched.yml"),
        overrides={"n_envs": 2, "n_steps": 8, "batch_size": 16, "n_epochs": 1, "learning_rate": 1e-12},
        backend="analytic",
        eval_freq=10**9,
    )
    train_single(spec, tmp_path / "run")
    env = gym.make("ShapeBallObstacle-v2", config=ANALYTIC)
    policy, apf = load_agent(tmp_path / "run", env), BatchedAPFPolicy.from_vector_env(env)
    obs, _ = env.reset(seed=4)
    for _ in range(20):
        action = policy.predict(obs)[0]
        np.testing.assert_allclose(action, apf.surface(obs), atol=1e-4)  # float32 actions of the same surface
        obs, *_ = env.step(action)


def test_only_the_lost_balls_pair_is_terminated():
    pairs = make_pair_env(MARLSpec(**TINY), 1)
    pairs.seed(2)
    pairs.reset()
    for _ in range(300):
        _, _, done, infos = pairs.step(np.tile([0.0, 0.0, 1.0], (pairs.num_envs, 1)))  # tall bumps throw balls off
        if done.any():
            break
    assert done.all()
    lost = pairs.last_info["final_info"]["balls_lost"][0]
    truncated = [i["TimeLimit.truncated"] for i in infos]
    assert lost.any() and truncated == [not x for x in lost]
