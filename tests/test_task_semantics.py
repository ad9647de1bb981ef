"""A task owns its episode semantics: a new task is its class, a TASKS entry and a gym id, and the
harness, plots, renderer and policies ask it (no module knows a task by name or by its keys)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.evaluation import evaluate
from shapeball_env.evaluation import metrics as M
from shapeball_env.evaluation.trajectory import Trajectory
from shapeball_env.tasks import TASKS, FormationTask, Task, task_class_of

RING_ID = "TestRingTask-v0"
TRIANGLE_ID = "TestTriangleTask-v0"
ANALYTIC = {"config": {"backend": "analytic"}}


class RingTask(Task):
    """Orbit-free test task: drift to the centre at up to 2 pixel/s; a ring of ``radius_px`` marks it."""

    name = "test_ring"
    metric_info = {**Task.metric_info, "final_centre_distance": ("final distance to the centre", "pixel")}

    def __init__(self, rows=10, cols=10, n_agents=1, obstacles=(), radius_px=2.0):
        super().__init__(rows, cols, n_agents, obstacles)
        self.radius_px = float(radius_px)

    def draw(self, rng, options=None):
        return self._sample_points(rng, self.n_agents, 1.0, self.obstacles, 1.0), {}

    def desired_velocity(self, episode, positions):
        v = np.array([self.rows / 2, self.cols / 2]) - positions
        return v * np.minimum(1.0, 2.0 / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9))

    def max_desired_speed(self):
        return 2.0

    def reward(self, episode, positions, velocities):
        return -np.linalg.norm(velocities - self.desired_velocity(episode, positions), axis=-1)

    def metadata(self, episode=None):
        return {**super().metadata(episode), "centre": [self.rows / 2, self.cols / 2], "radius_px": self.radius_px}

    @classmethod
    def trajectory_metrics(cls, traj, params, **kw):
        d = np.linalg.norm(traj.agent_positions[-1, 0] - np.asarray(params["centre"]))
        return {**super().trajectory_metrics(traj, params, **kw), "final_centre_distance": float(d)}

    @classmethod
    def rings(cls, params):
        return [(params["centre"], params["radius_px"])]

    @classmethod
    def plots(cls, trajectories, params, out, title):
        from shapeball_env.evaluation import plots as P

        curves = {n: [(t.time_s, M.distance_to_goal(t.agent_positions[:, 0], params["centre"])) for t in ts]
                  for n, ts in trajectories.items()}  # fmt: skip
        return [P.fig_over_time(curves, out / "centre_distance.png", "distance to the centre (pixel)")]


class TriangleTask(FormationTask):
    """The formation under another name: the APF must know it from ``formation``, not the name."""

    name = "test_triangle"


@pytest.fixture
def registered(monkeypatch):
    """The test tasks in TASKS and under their gym ids for one test (the only registration they need)."""
    monkeypatch.setitem(TASKS, RingTask.name, RingTask)
    monkeypatch.setitem(TASKS, TriangleTask.name, TriangleTask)
    gym.register(RING_ID, "shapeball_env.envs.single_ball:ShapeBallEnv", kwargs={"task": RingTask.name})
    gym.register(
        TRIANGLE_ID, "shapeball_env.envs.multi_ball:MultiBallEnv", kwargs={"task": TriangleTask.name, "n_balls": 3}
    )
    yield
    for env_id in (RING_ID, TRIANGLE_ID):
        gym.registry.pop(env_id, None)


def test_a_new_task_gets_its_metrics_frame_and_plots_without_touching_other_modules(registered, tmp_path):
    result = evaluate("apf", RING_ID, 2, seed=0, max_steps=30, env_kwargs=ANALYTIC, progress=False)
    # its own metric, next to what every task gets
    assert all(np.isfinite(r["final_centre_distance"]) and "return" in r for r in result.rows)
    traj = result.trajectories["apf"][0]
    assert traj.task == {"name": "test_ring", "centre": [5.0, 5.0], "radius_px": 2.0, "goals": [], "obstacles": []}
    assert result.rows[0]["final_centre_distance"] == pytest.approx(
        float(np.linalg.norm(traj.agent_positions[-1, 0] - 5.0))
    )
    # its plot and its labels in the saved tables
    result.save(tmp_path)
    assert (tmp_path / "centre_distance.png").stat().st_size > 0
    assert "- `final_centre_distance`: final distance to the centre (pixel)" in (tmp_path / "results.md").read_text()

    # its ring on the top view: light pixels 2 pixel from the centre, at 48 image pixels per pixel
    env = gym.make(RING_ID, render_mode="rgb_array", **ANALYTIC)
    env.reset(seed=0)
    img = env.render()
    env.close()
    s = img.shape[0] // 10
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    on_ring = [
        np.array_equal(img[int((10 - 5 - 2 * np.sin(a)) * s), int((5 + 2 * np.cos(a)) * s)], (235, 235, 235))
        for a in angles
    ]
    assert sum(on_ring) >= 12  # a ball may cover a few


def test_a_loaded_trajectory_is_scored_by_the_task_class_its_file_names(registered, tmp_path):
    result = evaluate("zero", RING_ID, 1, seed=3, max_steps=10, env_kwargs=ANALYTIC, progress=False)
    path = result.trajectories["zero"][0].save(tmp_path / "ep")
    loaded = Trajectory.load(path)
    row = {k: v for k, v in result.rows[0].items() if k not in ("policy", "episode", "seed")}
    assert M.trajectory_metrics(loaded) == row


def test_a_file_of_an_unregistered_task_gets_the_shared_metrics_with_a_warning(registered, tmp_path):
    result = evaluate("zero", RING_ID, 1, seed=0, max_steps=5, env_kwargs=ANALYTIC, progress=False)
    traj = result.trajectories["zero"][0]
    traj.meta["task"]["name"] = "not_a_task"
    with pytest.warns(UserWarning, match="not_a_task.*register the task class"):
        out = M.trajectory_metrics(traj)
    assert "final_centre_distance" not in out and out["steps"] == 5.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert task_class_of({"name": "test_ring"}) is RingTask


def test_the_apf_asks_the_task_whether_it_is_a_formation(registered):
    from baselines.apf.batched import is_formation

    env = gym.make(TRIANGLE_ID, **ANALYTIC)
    env.reset(seed=0)
    policy = shapeball_env.evaluation.policies.load_policy("apf", env)
    assert is_formation(env) and getattr(policy, "mode", None) == "formation"
    assert env.unwrapped.task.reports_success  # success flags: info carries is_success
    env.close()
    assert not RingTask(n_agents=1).reports_success and not RingTask.formation


def test_old_trajectory_task_metadata_keys_are_still_read():
    """Files written before tasks owned their metrics carry the same keys: name plus parameters."""
    t = np.arange(40) / 26.0
    pos = np.stack([1.0 + 4.0 * t, np.full_like(t, 5.0)], axis=1)[:, None]
    vel = np.broadcast_to([4.0, 0.0], pos.shape).copy()
    n = len(t)
    traj = Trajectory(
        time_s=t,
        positions=pos,
        velocities=vel,
        visible=np.ones((n, 1), bool),
        heights_mm=np.zeros((n, 2, 2)),
        actions=np.zeros((n - 1, 2), np.float32),
        commands_mm=np.zeros((n - 1, 2, 2)),
        rewards=np.zeros((n - 1, 1)),
        lost=np.zeros((n, 1), bool),
        success=np.zeros((n, 1), bool),
        desired_velocity=np.full((n, 1, 2), np.nan),
        goals=np.zeros((0, 2)),
        obstacles=np.zeros((0, 2)),
        meta={"task": {"name": "velocity_field", "field_speed": 4.0, "field_direction": [1.0, 0.0]}},
    )
    out = M.trajectory_metrics(traj)
    assert out["steady_speed_ratio"] == pytest.approx(1.0)
    assert out["direction_error_deg"] == pytest.approx(0.0, abs=1e-9)
    traj.meta["task"] = {"name": "limit_cycle", "centre": [1.0, 5.0], "r_inner": 2.5, "r_outer": 3.5, "gamma": 1.0}
    out = M.trajectory_metrics(traj)
    assert out["radius_max"] == pytest.approx(float(pos[-1, 0, 0] - 1.0))
