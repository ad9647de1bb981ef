import numpy as np
import pytest

from shapeball_env.config import SensingConfig
from shapeball_env.sensing import PAPER_WEIGHTS, CameraSensor, WeightedVelocityFilter


def test_paper_weights_are_eq28_newest_first():
    assert PAPER_WEIGHTS[0] == 1.0 and PAPER_WEIGHTS[-1] == 0.25 and len(PAPER_WEIGHTS) == 10
    assert np.all(np.diff(PAPER_WEIGHTS) < 0)


def test_filter_is_exact_on_uniform_motion():
    f = WeightedVelocityFilter(260.0)
    v = np.array([[3.0, -1.5]])
    for k in range(15):
        out = f.update(v * k / 260.0)
    np.testing.assert_allclose(out, v)


def test_filter_weights_newest_differences_most():
    f = WeightedVelocityFilter(1.0)
    xs = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0]  # one step of 1 pixel in the newest difference
    for x in xs:
        out = f.update(np.array([[x, 0.0]]))
    assert out[0, 0] == pytest.approx(1.0 / PAPER_WEIGHTS.sum())
    f.reset()
    for x in [1.0] + [1.0] * 9 + [1.0]:
        out = f.update(np.array([[x, 0.0]]))
    assert out[0, 0] == 0.0


def test_filter_before_ten_samples_uses_the_ones_it_has():
    f = WeightedVelocityFilter(10.0)
    assert np.all(f.update(np.zeros((1, 2))) == 0)
    np.testing.assert_allclose(f.update(np.array([[0.1, 0.0]])), [[1.0, 0.0]])


def test_camera_latency_delivers_older_samples():
    cam = CameraSensor(SensingConfig(camera_hz=100.0, latency_s=0.03))
    cam.reset(np.random.default_rng(0), 0.0, np.zeros((1, 2)), np.zeros((1, 2)))
    for k in range(1, 6):
        cam.sample(k / 100.0, np.array([[k, 0.0]]), np.zeros((1, 2)))
    pos, _, t = cam.read()
    assert t == pytest.approx(0.02) and pos[0, 0] == 2.0
