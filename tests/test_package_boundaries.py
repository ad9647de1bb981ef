"""shapeball_env imports neither baselines nor agents: they reach it through shapeball_env.plugins."""

import ast
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.evaluation import load_policy, policy_name
from shapeball_env.plugins import POLICIES, Registry, policy_factory

PACKAGE = Path(shapeball_env.__file__).resolve().parent
FORBIDDEN = ("baselines", "agents")


def _imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in the file, those inside functions included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def test_shapeball_env_imports_neither_baselines_nor_agents():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 50  # the walk found the package
    bad = [
        f"{path.relative_to(PACKAGE.parent)}:{line} imports {module}"
        for path in files
        for line, module in _imported_modules(path)
        if module.split(".")[0] in FORBIDDEN
    ]
    assert not bad, "shapeball_env must reach baselines/agents through shapeball_env.plugins:\n" + "\n".join(bad)


def test_the_registry_resolves_apf_to_a_policy_that_drives_the_ball_to_the_goal():
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    policy = policy_factory("apf")(env, None)
    obs, info = env.reset(seed=0, options={"start": [[2.0, 8.0]], "goal": [[8.0, 2.0]]})
    start = float(np.asarray(info["distance_to_goal"]).max())
    for _ in range(52):  # 2 s at 26 Hz
        obs, _, terminated, truncated, info = env.step(policy.predict(obs, deterministic=True)[0])
        assert not terminated
    env.close()
    assert float(np.asarray(info["distance_to_goal"]).max()) < 0.5 * start


def test_load_policy_takes_a_plugin_name_with_its_argument(monkeypatch):
    registry = Registry(POLICIES.group, POLICIES.what)  # the same entry points, this test's registrations
    monkeypatch.setattr("shapeball_env.evaluation.policies.POLICIES", registry)
    seen = []
    registry.register("probe", lambda env, arg, **kw: seen.append((arg, kw)) or load_policy("zero", env))
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    assert load_policy("probe:Table2", env, extra=1).predict(env.observation_space.sample())[0].max() == 0.0
    assert seen == [("Table2", {"extra": 1})]  # the argument as written
    assert policy_name("probe:x") == "probe:x" and policy_name("apf") == "apf"
    env.close()


def test_an_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown policy 'no-such'; known: .*apf") as e:
        policy_factory("no-such")
    assert "shapeball.policies" in str(e.value)
    with pytest.raises(ValueError, match=r"unknown reset driver 'x'; known: none\."):
        Registry("shapeball.no_such_group", "reset driver").factory("x")
    with pytest.raises(FileNotFoundError, match=r"not one of random, zero, apf"):
        load_policy("no-such", gym.make("ShapeBall-v2", config={"backend": "analytic"}))


def test_the_hardware_reset_drives_with_the_driver_it_is_given(monkeypatch):
    pytest.importorskip("cv2")
    pytest.importorskip("serial")
    from shapeball_env.display import BallSpec
    from shapeball_env.hardware.emulator.device import DeviceEmulator, EmulatorConfig, host_config
    from shapeball_env.hardware.hardware_config import load_hardware_config
    from shapeball_env.hardware.hardware_display import HardwareDisplay
    from shapeball_env.plugins import RESET_DRIVERS

    emu = DeviceEmulator(EmulatorConfig(start_px=[[6.0, 6.0]], lockstep=True))
    try:
        cfg = host_config(emu)  # reset mode "apf"
        apf = RESET_DRIVERS.factory("apf")(load_hardware_config(cfg).display_config())
        shapes = []

        def driver(*args):
            shapes.append([np.shape(a) for a in args])
            return apf(*args)

        d = HardwareDisplay(cfg, [BallSpec("orange")], reset_driver=driver)
        try:
            state = d.reset(np.array([[5.0, 5.0]]))
        finally:
            d.close()
        assert shapes and shapes[0] == [(1, 2), (1, 2), (1, 2), (1,)]
        assert np.linalg.norm(state.positions[0] - [5.0, 5.0]) < 0.5

        monkeypatch.setattr(
            "shapeball_env.hardware.hardware_display.RESET_DRIVERS", Registry("shapeball.no_such_group", "reset driver")
        )
        with pytest.raises(ValueError, match=r"unknown reset driver 'apf'; known: none\..*shapeball.no_such_group"):
            HardwareDisplay(cfg, [BallSpec("orange")])  # fails before it opens the link
    finally:
        emu.close()


def test_the_hardware_envs_pass_the_reset_driver_they_are_given():
    from shapeball_env.hardware.emulator.device import DeviceEmulator, EmulatorConfig, host_config
    from shapeball_env.hardware.envs import make_hardware_env

    emu = DeviceEmulator(EmulatorConfig(start_px=[[6.0, 6.0]], lockstep=True))
    try:

        def driver(positions, velocities, targets, moving):
            return np.zeros((10, 10))

        env = make_hardware_env(hardware=host_config(emu), task="position", reset_driver=driver)
        try:
            assert env.display.reset_driver is driver
        finally:
            env.close()
    finally:
        emu.close()


def test_the_cli_finds_train_through_an_entry_point_not_an_import():
    from shapeball_env.cli import SUBCOMMANDS, build_parser
    from shapeball_env.plugins import COMMANDS

    assert all(module.startswith("shapeball_env.") for module in SUBCOMMANDS.values())
    assert "train" in COMMANDS.names()
    args = build_parser().parse_args(["train", "--task", "ShapeBall-v2"])
    assert callable(args.func)
