"""Rendering and closing as the outside tools use them: a pygame window for render_mode='human'
(headless here through SDL's dummy video driver), PettingZoo's render_test, SB3's check_env with its
render check (which closes the env, then resets and steps it again)."""

import copy
import sys

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from gymnasium.error import DependencyNotInstalled

from shapeball_env import ENV_IDS
from shapeball_env.config import display_config
from shapeball_env.display import BallSpec
from shapeball_env.envs.multi_ball import MultiBallEnv
from shapeball_env.envs.parallel import env as aec_env
from shapeball_env.envs.parallel import parallel_env
from shapeball_env.sim.sim_display import SimDisplay

SMALL = {"preset": "fast", "render_scale": 8}  # 80 x 80 pixel frames


@pytest.fixture
def pygame(monkeypatch):
    pygame = pytest.importorskip("pygame", reason="pygame is not installed (viewer extra)")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    yield pygame
    pygame.display.quit()


def _window_image(pygame) -> np.ndarray:
    """What the window shows now, as an RGB (height, width, 3) image."""
    return np.transpose(pygame.surfarray.array3d(pygame.display.get_surface()), (1, 0, 2))


@pytest.mark.parametrize(
    "make",
    [
        lambda mode: gym.make("ShapeBall-v2", config=SMALL, render_mode=mode),
        lambda mode: gym.make("ShapeBallFormation-v2", config=SMALL, render_mode=mode),
        lambda mode: parallel_env(n_balls=2, config=SMALL, render_mode=mode),
    ],
    ids=["single", "multi", "pettingzoo"],
)
def test_human_mode_shows_the_top_view_in_a_window_at_every_reset_and_step(pygame, make):
    shown, reference = make("human"), make("rgb_array")
    assert shown.unwrapped.render_mode == "human"  # the env's own window, not gymnasium's HumanRendering
    for env in (shown, reference):
        env.reset(seed=3)
    assert pygame.display.get_surface().get_size() == (80, 80)
    np.testing.assert_array_equal(_window_image(pygame), reference.render())
    wall = np.zeros((10, 10), np.float32)
    wall[2:4, :] = 15.0
    for _ in range(3):
        for env in (shown, reference):
            env.step(wall if isinstance(env, gym.Env) else dict.fromkeys(env.agents, wall))
    np.testing.assert_array_equal(_window_image(pygame), reference.render())  # drawn by step, no render()
    assert shown.render() is None
    shown.close()
    assert pygame.display.get_surface() is None  # the window went with the env


def test_human_mode_without_pygame_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame raises ImportError
    for make in (
        lambda: gym.make("ShapeBall-v2", config=SMALL, render_mode="human"),
        lambda: MultiBallEnv(config=SMALL, render_mode="human"),
        lambda: parallel_env(config=SMALL, render_mode="human"),
    ):
        with pytest.raises(DependencyNotInstalled, match=r"pip install 'shapeball\[viewer\]'"):
            make()
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        MultiBallEnv(config=SMALL, render_mode="ansi")


def test_pettingzoo_render_test_passes_in_every_mode(pygame):
    from pettingzoo.test import render_test

    render_test(lambda render_mode=None: aec_env(n_balls=2, config=SMALL, render_mode=render_mode))


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_sb3_check_env_with_its_render_check_passes(env_id):
    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed (rl extra)")
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, config=SMALL, render_mode="rgb_array")
    with pytest.warns(UserWarning):  # SB3 advises a symmetric action space; the heights are 0 .. max mm
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_sb3_check_env_in_human_mode(pygame):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make("ShapeBall-v2", config=SMALL, render_mode="human")
    with pytest.warns(UserWarning):
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_close_frees_the_pybullet_client_and_reset_builds_a_new_display():
    env = gym.make("ShapeBallMulti-v2", config=SMALL)
    env.reset(seed=1)
    first = env.unwrapped.display
    env.close()
    assert not p.isConnected(physicsClientId=first.client_id)
    with pytest.raises(RuntimeError, match=r"the env is closed; reset\(\) opens it again"):
        env.step(np.zeros((10, 10), np.float32))
    obs, _ = env.reset(seed=1)
    again = env.unwrapped.display
    assert again is not first and p.isConnected(physicsClientId=again.client_id)
    fresh = gym.make("ShapeBallMulti-v2", config=SMALL)
    np.testing.assert_array_equal(obs, fresh.reset(seed=1)[0])  # the same seeded episode as a new env
    env.step(np.zeros((10, 10), np.float32))
    env.close()
    assert not p.isConnected(physicsClientId=again.client_id)
    fresh.close()


def test_a_display_given_to_the_env_stays_closed():
    display = SimDisplay(display_config("fast"), [BallSpec("orange"), BallSpec("blue")])
    env = parallel_env(n_balls=2, config=SMALL, display=display)
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="the env is closed; make a new one"):
        env.reset(seed=0)


def test_a_copy_of_a_human_env_has_a_window_of_its_own(pygame):
    env = gym.make("ShapeBall-v2", config=SMALL, render_mode="human")
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    twin.step(np.zeros((10, 10), np.float32))
    assert twin.unwrapped._viewer is not env.unwrapped._viewer and twin.unwrapped._viewer.is_open
    twin.close()
    env.close()


def test_closing_the_window_by_hand_stops_the_frames_until_the_env_is_closed(pygame):
    env = MultiBallEnv(config=SMALL, render_mode="human")
    env.reset(seed=0)
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    env.step(np.zeros((10, 10), np.float32))
    assert pygame.display.get_surface() is None  # closed, and not opened again by the next frames
    env.step(np.zeros((10, 10), np.float32))
    assert pygame.display.get_surface() is None
    env.close()
    env.reset(seed=0)  # a new display and a new window
    assert pygame.display.get_surface() is not None
    env.close()
