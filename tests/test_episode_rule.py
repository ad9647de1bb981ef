"""One termination/truncation rule in every env kind (``BatchCore.transition``): a ball lost on
the step the episode is cut (the display gives up, or the time limit runs out) reads as terminated
AND truncated in the single-ball, multi-ball, PettingZoo and vector envs alike."""

import gymnasium as gym
import gymnasium.wrappers
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.batch_display import DisplayList
from shapeball_env.display import Display, on_surface
from shapeball_env.envs import parallel_env
from shapeball_env.envs.backends import BACKENDS, Backend, backend

WALL_OFF_X0 = np.zeros((10, 10), np.float32)
WALL_OFF_X0[1, :] = 20.0  # mm; with a ball at x = 0.4 pixel this wall rolls it off the x = 0 edge
START = [[0.4, 5.0], [5.0, 5.0]]  # pixel: ball 0 by the edge, ball 1 in the middle
GOAL = [[8.0, 8.0], [2.0, 8.0]]
REASON = "a ball left the camera's view"


class GivesUpWhenABallLeaves(Display):
    """An analytic world whose ``extra_info`` reports a ``truncated_reason`` as soon as a controlled
    ball is off the surface, as a camera that loses it does: the give-up lands on the loss's step."""

    def __init__(self, world: Display):
        self.world, self.config, self.balls = world, world.config, world.balls

    def reset(self, positions_px, seed=None):
        return self.world.reset(positions_px, seed=seed)

    def command(self, heights_mm):
        self.world.command(heights_mm)

    def advance(self):
        return self.world.advance()

    def state(self):
        return self.world.state()

    def heights_mm(self):
        return self.world.heights_mm()

    def extra_info(self):
        controlled = [not b.static for b in self.balls]
        pos = self.world.state().positions[controlled]
        return {"truncated_reason": REASON} if not on_surface(pos, self.config.rows, self.config.cols).all() else {}

    def close(self):
        self.world.close()


@pytest.fixture(autouse=True)
def gymnasiums_own_time_limit(monkeypatch):
    """``gym.make``'s own ``TimeLimit``: importing rl_zoo3 (another test, in the same process) replaces it
    for the whole process with one that reports a ball lost on the last step as terminated only."""
    own = next(c for c in gymnasium.wrappers.TimeLimit.__mro__ if c.__module__ == "gymnasium.wrappers.common")
    monkeypatch.setattr(gymnasium.wrappers, "TimeLimit", own)


@pytest.fixture
def giving_up():
    """The backend name of analytic worlds wrapped in ``GivesUpWhenABallLeaves`` (every env kind)."""
    analytic = backend("analytic")

    def world(config, balls):
        return GivesUpWhenABallLeaves(analytic.world(config, balls))

    def batch(config, balls, num_worlds, **_):
        return DisplayList([world(config, balls) for _ in range(num_worlds)])

    BACKENDS["giving_up"] = Backend(world, batch)
    yield "giving_up"
    del BACKENDS["giving_up"]


def _episodes(n_balls: int, config: dict, limit: int | None, steps: int = 60) -> dict[str, list[tuple[bool, bool]]]:
    """(terminated, truncated) per step of one seeded episode in each env kind, until it ends (the
    PettingZoo env: of ball 0's agent, the ball that rolls off)."""
    start, goal = START[:n_balls], GOAL[:n_balls]
    options = {"start": start, "goal": goal}
    limit_kw = {} if limit is None else {"max_episode_steps": limit}
    kinds: dict[str, list[tuple[bool, bool]]] = {}
    if n_balls == 1:
        single = gym.make("ShapeBall-v2", config=config, **limit_kw)
        vec_id, vec_kw = "ShapeBall-v2", {}
    else:
        single = gym.make("ShapeBallMulti-v2", n_balls=n_balls, config=config, **limit_kw)
        vec_id, vec_kw = "ShapeBallMulti-v2", {"n_balls": n_balls}
    single.reset(seed=3, options=options)
    kinds["gym"] = []
    for _ in range(steps):
        _, _, term, trunc, _ = single.step(WALL_OFF_X0)
        kinds["gym"].append((term, trunc))
        if term or trunc:
            break
    single.close()

    vec = gym.make_vec(vec_id, num_envs=2, vectorization_mode="vector_entry_point", config=config, **vec_kw, **limit_kw)
    vec.reset(seed=3, options=options)
    kinds["vector"] = []
    for _ in range(steps):
        _, _, term, trunc, _ = vec.step(np.stack([WALL_OFF_X0] * 2))
        kinds["vector"].append((bool(term[0]), bool(trunc[0])))
        if term[0] or trunc[0]:
            break
    vec.close()

    if n_balls > 1:
        pz = parallel_env(task="position", n_balls=n_balls, config=config, max_cycles=limit or 10_000)
        pz.reset(seed=3, options=options)
        kinds["pettingzoo"] = []
        for _ in range(steps):
            _, _, terms, truncs, _ = pz.step({a: WALL_OFF_X0 for a in pz.agents})
            kinds["pettingzoo"].append((terms["ball_0"], truncs["ball_0"]))
            if terms["ball_0"] or truncs["ball_0"]:
                break
        pz.close()
    return kinds


@pytest.mark.parametrize("n_balls", [1, 2])
def test_a_display_giving_up_on_the_step_a_ball_is_lost_reads_the_same_in_every_env_kind(giving_up, n_balls):
    kinds = _episodes(n_balls, {"backend": giving_up, "preset": "fast"}, limit=None)
    first = next(iter(kinds.values()))
    assert len(first) < 60 and first[-1] == (True, True), kinds  # the loss and the give-up, both reported
    assert all(t == (False, False) for t in first[:-1])
    for kind, seq in kinds.items():
        assert seq == first, f"{kind} differs from gym: {seq} vs {first}"


@pytest.mark.parametrize("n_balls", [1, 2])
def test_a_ball_lost_on_the_last_step_of_the_time_limit_reads_the_same_in_every_env_kind(n_balls):
    config = {"backend": "analytic", "preset": "fast"}
    free = _episodes(n_balls, config, limit=None)["gym"]
    lost_at = len(free)
    assert free[-1] == (True, False) and lost_at > 1  # the wall rolls ball 0 off at step lost_at
    kinds = _episodes(n_balls, config, limit=lost_at)  # gym.make's TimeLimit, make_vec's, max_cycles
    for kind, seq in kinds.items():
        assert seq == [(False, False)] * (lost_at - 1) + [(True, True)], f"{kind}: {seq}"
    cut = _episodes(n_balls, config, limit=lost_at - 1)
    for kind, seq in cut.items():
        assert seq == [(False, False)] * (lost_at - 2) + [(False, True)], f"{kind}: {seq}"


def test_the_transition_is_arrays_with_a_leading_b_and_validates_the_batch():
    from shapeball_env.envs.build import build_core

    core = build_core("position", 2, {"backend": "analytic", "preset": "fast"}, num_worlds=3, max_episode_steps=2).core
    core.seed(range(3), [np.random.default_rng(s) for s in range(3)])
    core.reset(range(3), None)
    actions = np.full((3, 10, 10), 5.0)
    actions[1, 0, :3] = 25.0  # mm, above the 20 mm range: clipped in world 1 only
    t = core.transition(actions)
    assert t.rewards.shape == (3, 2) and t.lost.shape == t.lost_now.shape == (3, 2)
    assert t.clipped.tolist() == [0, 3, 0] and t.info["action_clipped"] is t.clipped
    assert t.terminated.shape == t.truncated.shape == (3,) and not t.truncated.any()
    assert core.transition(np.zeros((3, 10, 10))).truncated.all()  # the core's 2-step limit
    actions[2, 4, 4] = np.nan
    with pytest.raises(ValueError, match=r"NaN in world\(s\) \[2\] at actuator\(s\) \[\[4, 4\]\]"):
        core.transition(actions)
    with pytest.raises(ValueError, match="an unbatched action needs a core of one world"):
        core.transition(np.zeros((10, 10)), batched=False)
    with pytest.raises(ValueError, match=r"shape \(3, 10, 10\)"):
        core.transition(np.zeros((10, 10)))
