"""The PettingZoo env with the tools people bring: SuperSuit's vector envs and black death, SB3's PPO
with one policy shared by every ball."""

import numpy as np
import pytest

from shapeball_env.envs.parallel import parallel_env

ss = pytest.importorskip("supersuit", reason="SuperSuit is not installed (test extra)")

FAST = {"preset": "fast"}
WALL_OFF_X0 = np.zeros((10, 10), np.float32)
WALL_OFF_X0[1, :] = 20.0  # with a ball at x = 0.4 this wall rolls it off the x = 0 edge


def test_the_world_info_is_not_under_the_key_sb3_reads_as_monitor_statistics():
    env = parallel_env(n_balls=2, config=FAST, max_cycles=2)
    _, infos = env.reset(seed=0)
    _, _, _, _, step_infos = env.step({a: np.zeros((10, 10)) for a in env.agents})
    for info in (*infos.values(), *step_infos.values()):
        assert "episode" not in info
        np.testing.assert_array_equal(info["episode_summary"]["balls_lost"], [False, False])


def test_an_empty_step_after_the_episode_is_answered_and_actions_are_refused():
    env = parallel_env(n_balls=2, config=FAST, max_cycles=2)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})
    env.reset(seed=0)
    for _ in range(2):
        _, _, _, trunc, _ = env.step({a: np.zeros((10, 10)) for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})
    with pytest.raises(ValueError, match="finished agent"):
        env.step({"ball_0": np.zeros((10, 10))})
    env.reset(seed=1)
    assert env.agents == ["ball_0", "ball_1"]


def test_black_death_runs_past_a_lost_ball_and_the_vector_env_resets_at_the_end():
    base = parallel_env(n_balls=2, config=FAST, max_cycles=40, lost_ball_ends_episode=False)
    venv = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(base))
    options = {"start": [[0.4, 5.0], [5.0, 5.0]], "goal": [[8.0, 8.0], [2.0, 8.0]]}
    venv.reset(seed=0, options=options)
    lost_at = ended_at = None
    for t in range(60):
        obs, rew, term, trunc, infos = venv.step(np.stack([WALL_OFF_X0, np.zeros((10, 10), np.float32)]))
        if lost_at is None and base.agents == ["ball_1"]:
            lost_at = t
        elif lost_at is not None and ended_at is None and base.agents == ["ball_1"]:
            assert not obs[0].any() and rew[0] == 0.0  # the lost ball's agent sees black death
            assert obs[1].any()  # the other ball goes on
        if (term | trunc).all():
            ended_at = t
            assert "terminal_observation" in infos[1]
            assert base.agents == ["ball_0", "ball_1"]  # reset by the vector env
            break
    assert lost_at is not None and lost_at < 30, "the wall did not roll ball_0 off"
    # the env truncates at max_cycles; SuperSuit 3.11's black death reports it on the empty step after
    assert ended_at in (39, 40)
    venv.close()


@pytest.fixture
def one_torch_thread():
    """Torch's default thread pool spins for minutes on a busy machine; one thread is plenty here."""
    torch = pytest.importorskip("torch", reason="torch is not installed (rl extra)")
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_parameter_shared_sb3_ppo_trains_on_the_formation_task_and_logs_episode_stats(one_torch_thread):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (rl extra)")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import KVWriter, Logger
    from stable_baselines3.common.vec_env import VecMonitor

    class Record(KVWriter):
        def __init__(self):
            self.rows = []

        def write(self, key_values, key_excluded, step=0):
            self.rows.append(dict(key_values))

    base = parallel_env(task="formation", n_balls=3, config=FAST, max_cycles=30)
    venv = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(base))
    venv = VecMonitor(ss.concat_vec_envs_v1(venv, 1, num_cpus=0, base_class="stable_baselines3"))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=1, device="cpu")
    record = Record()
    model.set_logger(Logger(None, [record]))
    model.learn(total_timesteps=2304)  # 3 agents x 256 steps a rollout, 3 rollouts: 768 physics steps
    assert model.num_timesteps >= 2304
    logged = [row for row in record.rows if "rollout/ep_rew_mean" in row]
    assert logged and all(np.isfinite(row["rollout/ep_rew_mean"]) for row in logged)
    lengths = [ep["l"] for ep in model.ep_info_buffer]  # VecMonitor's statistics, one per ball and episode
    assert len(lengths) >= 3 * 2 and all(1 <= n <= 31 for n in lengths)
    venv.close()
