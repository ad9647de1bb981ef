"""The compiled whole-batch step (``analytic.fused``): it equals the numpy path, and each world's numbers
do not depend on the batch size or the number of threads."""

import numpy as np
import pytest

from shapeball_env.envs.vector import MultiBallVectorEnv, ShapeBallVectorEnv

numba = pytest.importorskip("numba")

CASES = [
    (ShapeBallVectorEnv, {"task": "position"}),
    (ShapeBallVectorEnv, {"task": "position", "config": {"task_params": {"reward_type": "sparse"}}}),
    (ShapeBallVectorEnv, {"task": "obstacle"}),
    (
        ShapeBallVectorEnv,
        {
            "task": "obstacle",
            "config": {"display": {"dissipation": {"low_speed_resistance_mm": 0.3, "breakaway_slope_deg": 2.0}}},
        },
    ),
    (ShapeBallVectorEnv, {"task": "velocity_field"}),
    (ShapeBallVectorEnv, {"task": "limit_cycle"}),
    (ShapeBallVectorEnv, {"task": "limit_cycle", "config": {"task_params": {"reward_type": "band"}}}),
    (MultiBallVectorEnv, {"task": "position", "n_balls": 3}),
    (MultiBallVectorEnv, {"task": "formation", "n_balls": 3}),
    (MultiBallVectorEnv, {"task": "formation", "n_balls": 3, "config": {"task_params": {"reward_type": "side_error"}}}),
    # camera sensing: noisy samples at 260 Hz, 2 frames late, velocities from the paper's filter; the static
    # obstacles are sensed too
    (
        ShapeBallVectorEnv,
        {
            "task": "obstacle",
            "config": {"sensing": {"noise_px": 0.02, "latency_s": 2 / 260, "velocity_filter": True}},
        },
    ),
    # true velocities of the delivered frame at 52 Hz, each world's latency drawn from its seed
    (
        MultiBallVectorEnv,
        {
            "task": "position",
            "n_balls": 3,
            "config": {
                "sensing": {"camera_hz": 52.0, "noise_px": 0.01},
                "display": {"randomization": {"latency_s": [0.0, 0.1]}},
            },
        },
    ),
]


def _run(cls, kwargs, backend, n_worlds=5, steps=110, seed=3, worlds=None):
    """Observations, rewards, flags and info of ``steps`` random steps (heights beyond the range too,
    so some are clipped and balls fall off: losses and autoresets)."""
    env = cls(n_worlds, **kwargs, analytic={"backend": backend}, max_episode_steps=40)
    assert (env.core._compiled is not None) == (backend == "numba")
    seeds = [seed + i for i in (range(n_worlds) if worlds is None else worlds)]
    env.reset(seed=seeds)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        actions = rng.uniform(-3.0, 25.0, (70, 10, 10))[np.asarray(worlds or range(n_worlds))]
        obs, reward, term, trunc, info = env.step(actions.astype(np.float32))
        vec = obs["observation"] if isinstance(obs, dict) else obs
        full = env.core.observations()  # every world rebuilt by ObservationSpec.build
        np.testing.assert_array_equal(vec, full["observation"] if isinstance(full, dict) else full)
        out.append((vec.copy(), reward.copy(), term.copy(), trunc.copy(), info))
    env.close()
    return out


@pytest.mark.parametrize("cls, kwargs", CASES, ids=[f"{c.__name__}-{k['task']}-{len(k)}" for c, k in CASES])
def test_compiled_step_equals_the_numpy_path(cls, kwargs):
    numpy_run, compiled = _run(cls, kwargs, "numpy"), _run(cls, kwargs, "numba")
    lost = 0
    for (v0, r0, te0, tr0, i0), (v1, r1, te1, tr1, i1) in zip(numpy_run, compiled):
        np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-5)  # float32 observations
        np.testing.assert_allclose(r1, r0, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(te1, te0)
        np.testing.assert_array_equal(tr1, tr0)
        assert sorted(i1) == sorted(i0)
        for key in i0:
            if i0[key].dtype.kind == "f":
                np.testing.assert_allclose(i1[key], i0[key], rtol=0, atol=1e-9, err_msg=key)
            else:
                np.testing.assert_array_equal(i1[key], i0[key], err_msg=key)
        lost += int(np.sum(i0["balls_lost"]))
        clipped = i0["action_clipped"]
    assert lost > 0 and clipped.sum() > 0  # the run exercised losses and clipping


def test_each_world_is_bit_identical_for_any_batch_size_and_thread_count():
    cls, kwargs = MultiBallVectorEnv, {"task": "position", "n_balls": 3}
    threads = numba.get_num_threads()
    try:
        # 70 worlds take the parallel kernel, a part of 6 the serial twin (under PARALLEL_MIN_WORLDS = 64)
        numba.set_num_threads(1)
        alone = _run(cls, kwargs, "numba", n_worlds=70, steps=40)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        together = _run(cls, kwargs, "numba", n_worlds=70, steps=40)
        parts = [_run(cls, kwargs, "numba", len(w), steps=40, worlds=w) for w in (list(range(64)), list(range(64, 70)))]
    finally:
        numba.set_num_threads(threads)
    for k, (a, b) in enumerate(zip(alone, together)):
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a[4]["ball_positions"], b[4]["ball_positions"])
        split = np.concatenate([parts[0][k][0], parts[1][k][0]])
        np.testing.assert_array_equal(split, a[0])


@pytest.mark.parametrize("cls, kwargs", [CASES[7], CASES[-1]], ids=["three balls", "three balls, camera"])
def test_a_world_is_bit_identical_in_any_block_of_worlds(cls, kwargs):
    """The compiled step runs the worlds in blocks of ``fused.BLOCK``, their substeps interleaved: the last 20
    worlds of a batch of BLOCK + 8 (in two blocks) run bit for bit as a batch of those 20 worlds (one block),
    camera noise and latency included (drawn from each world's own seed)."""
    from shapeball_env.analytic import fused

    n = fused.BLOCK + 8
    assert 12 < fused.BLOCK and n < 64  # a block boundary inside the subset; the serial twin
    whole = _run(cls, kwargs, "numba", n_worlds=n, steps=30)
    part = _run(cls, kwargs, "numba", n_worlds=20, steps=30, worlds=list(range(n - 20, n)))
    for a, b in zip(whole, part):
        np.testing.assert_array_equal(a[0][n - 20 :], b[0])
        np.testing.assert_array_equal(a[1][n - 20 :], b[1])
        np.testing.assert_array_equal(a[4]["ball_positions"][n - 20 :], b[4]["ball_positions"])


def test_a_nan_action_raises_naming_the_world_and_moves_nothing():
    env = ShapeBallVectorEnv(3, "position")
    env.reset(seed=0)
    env.step(np.full((3, 10, 10), 5.0, np.float32))
    before = env.core.display.true_state()[0].copy(), env.core.display.heights_mm()
    bad = np.full((3, 10, 10), 5.0)
    bad[2, 4, 4] = np.nan
    with pytest.raises(ValueError, match=r"NaN in world\(s\) \[2\]"):
        env.step(bad)
    np.testing.assert_array_equal(env.core.display.true_state()[0], before[0])
    np.testing.assert_array_equal(env.core.display.heights_mm(), before[1])
    env.step(np.full((3, 10, 10), 5.0))  # and it goes on


def test_compiled_step_runs_the_footprint_contact_on_any_skin_as_the_numpy_path():
    """The footprint contact and the rolling transfer inside the compiled step (``g_prev`` carried
    between calls and reset with a world) match the numpy reference on a membrane skin."""
    runs = []
    for backend in ("numpy", "numba"):
        env = ShapeBallVectorEnv(
            4,
            task="position",
            config={"display": {"skin_interpolation": "membrane", "skin_membrane_length_px": 0.5}},
            analytic={"backend": backend, "contact": "footprint"},
            max_episode_steps=30,
        )
        assert (env.core._compiled is not None) == (backend == "numba")
        env.reset(seed=[11, 12, 13, 14])
        rng = np.random.default_rng(1)
        out = []
        for _ in range(45):
            _, _, _, _, info = env.step(rng.uniform(0.0, 20.0, (4, 10, 10)).astype(np.float32))
            out.append(info["ball_positions"].copy())
        env.close()
        runs.append(np.array(out))
    moved = np.abs(runs[0] - runs[0][0]).max()
    assert moved > 0.05  # the balls rolled (pixel)
    # the footprint search's numpy and numba twins agree to rounding (1e-12 m per call), which grows along a path
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-6)


def test_actuators_beyond_the_first_order_keep_the_staged_path():
    """The compiled step models the lag, delay and rate limit only: a second-order response or a dead
    band (``display.actuator_response``) sends the core back to the staged path, whose actuators have them."""
    env = ShapeBallVectorEnv(
        2,
        task="position",
        config={"display": {"actuator_response": {"natural_frequency_hz": 8.0, "damping_ratio": 0.4}}},
    )
    assert env.core._compiled is None
    env.close()
    assert ShapeBallVectorEnv(2, task="position").core._compiled is not None


def test_the_parallel_and_serial_kernels_are_cached_apart():
    """numba names a cache file after the function, not its ``parallel`` flag: were the serial twin the same
    function, whichever compiled first would be loaded for both and the parallel step would run on one thread."""
    from numba.core.caching import FunctionCache

    from shapeball_env.analytic import fused, kernel_numba

    for parallel, serial in (
        (fused.transition, fused.transition_serial),
        (kernel_numba.roll, kernel_numba.roll_serial),
    ):
        assert parallel.targetoptions.get("parallel") and not serial.targetoptions.get("parallel")
        names = {FunctionCache(d.py_func)._impl.filename_base for d in (parallel, serial)}
        assert len(names) == 2, names
