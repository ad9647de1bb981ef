"""Untrusted model files and plugins: a model is hashed and loaded from the same bytes, only regular
files of bounded size are read, hardware link kinds must be adapter classes, plugin names never
clash silently and a broken plugin command leaves the ``shapeball`` command working."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from model_payloads import plant

import shapeball_env  # noqa: F401  (registers the ids)
from shapeball_env.evaluation import load_policy
from shapeball_env.model_files import read_regular, sha256_of

ROOT = Path(__file__).resolve().parents[1]
unix_only = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs and /dev/zero")


@pytest.fixture
def prompt():
    """Fails the test (instead of hanging the suite) if it takes over 20 s."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def late(signum, frame):
        raise TimeoutError("took over 20 s: blocked or reading without end")

    old = signal.signal(signal.SIGALRM, late)
    signal.alarm(20)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# -- the bytes that are hashed are the bytes that are loaded -----------------------------------------
def _swap_after_hashing(monkeypatch, target: Path, replacement: Path) -> list[str]:
    """Once ``target``'s content has been hashed, put ``replacement`` in its place (an attacker who
    wins the race between the check and the load). Returns the digests computed."""
    real, honest, seen = hashlib.sha256, sha256_of(target), []

    class RacingHash:
        def __init__(self, data=b""):
            self._h = real(data)

        def update(self, data):
            self._h.update(data)

        def hexdigest(self):
            digest = self._h.hexdigest()
            seen.append(digest)
            if digest == honest:
                shutil.copyfile(replacement, target)
            return digest

    monkeypatch.setattr(hashlib, "sha256", RacingHash)
    return seen


@pytest.fixture(scope="module")
def honest_zip(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("zip") / "model.zip"
    train_env = gym.wrappers.RescaleAction(gym.make("ShapeBallVelocityField-v2"), -1.0, 1.0)
    PPO("MlpPolicy", train_env, n_steps=16, batch_size=16, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}).save(
        path
    )
    train_env.close()
    return path


def test_a_model_swapped_after_its_check_is_not_what_loads(tmp_path, honest_zip, monkeypatch):
    from shapeball_env.evaluation import load_policy

    model = tmp_path / "model.zip"
    shutil.copyfile(honest_zip, model)
    marker = tmp_path / "pwned"
    tampered = plant(honest_zip, tmp_path / "tampered.zip", marker)
    allow = tmp_path / "SHA256SUMS"
    allow.write_text(f"{sha256_of(model)}  model.zip\n")
    seen = _swap_after_hashing(monkeypatch, model, tampered)
    env = gym.make("ShapeBallVelocityField-v2")
    try:
        policy = load_policy(str(model), env, allow_list=allow)
    finally:
        env.close()
    assert seen, "the allow-list was never consulted"
    assert sha256_of(model) == sha256_of(tampered)  # the swap happened, after the check
    assert policy is not None and not marker.exists()


@pytest.fixture(scope="module")
def honest_run(tmp_path_factory):
    """A tiny run folder of ``shapeball train`` (analytic backend: seconds to build)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("numba")
    from agents.train import RunSpec, build_model, make_analytic_env, save_config

    spec = RunSpec(
        "ppo",
        "ShapeBall-v2",
        hyperparams_file=str(ROOT / "agents" / "hyperparams" / "ppo_batched.yml"),
        backend="analytic",
        overrides={"n_envs": 16, "n_steps": 8, "batch_size": 64, "n_epochs": 1},
    ).resolve()
    venv = make_analytic_env(spec, 16, 0, None)
    run = tmp_path_factory.mktemp("run") / "run"
    run.mkdir()
    save_config(spec, run)
    build_model(spec, venv).save(run / "model.zip")
    venv.close()
    return run


_OPENED: list[str] | None = None


def _audit(event, args):
    """Records every path opened for reading while ``_OPENED`` is a list (open() and os.open)."""
    if event != "open" or _OPENED is None or not isinstance(args[0], (str, bytes, os.PathLike)):
        return
    mode, flags = args[1], args[2]
    reading = ("r" in mode and "+" not in mode) if isinstance(mode, str) else not flags & (os.O_WRONLY | os.O_RDWR)
    if reading:
        _OPENED.append(os.fsdecode(args[0]))


sys.addaudithook(_audit)


def test_a_run_folder_is_read_once_and_loaded_from_the_checked_bytes(tmp_path, honest_run, monkeypatch):
    global _OPENED
    from shapeball_env.evaluation import load_policy

    run = tmp_path / "run"
    shutil.copytree(honest_run, run)
    marker = tmp_path / "pwned"
    tampered = plant(run / "model.zip", tmp_path / "tampered.zip", marker)
    allow = tmp_path / "SHA256SUMS"
    allow.write_text("".join(f"{sha256_of(run / f)}  {f}\n" for f in ("model.zip", "config.yml")))
    _swap_after_hashing(monkeypatch, run / "model.zip", tampered)
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    _OPENED = []
    try:
        policy = load_policy(str(run), env, allow_list=allow)
        opened, _OPENED = _OPENED, None
    finally:
        _OPENED = None
        env.close()
    assert sha256_of(run / "model.zip") == sha256_of(tampered)  # swapped, after the check
    assert policy is not None and not marker.exists()
    assert sum(Path(p).name == "config.yml" for p in opened) == 1
    assert sum(Path(p).name == "model.zip" for p in opened) == 1


# -- only regular files of bounded size ----------------------------------------------------------------
def _not_regular(tmp_path, kind):
    if kind == "fifo":
        os.mkfifo(tmp_path / "model.zip")
    elif kind == "symlink to /dev/zero":
        (tmp_path / "model.zip").symlink_to("/dev/zero")
    else:
        return Path("/dev/zero")
    return tmp_path / "model.zip"


@unix_only
@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "symlink to /dev/zero"])
@pytest.mark.parametrize("allow", [False, True])
def test_a_model_that_is_not_a_regular_file_is_refused_promptly(tmp_path, prompt, kind, allow):
    from shapeball_env.evaluation import load_policy

    path = _not_regular(tmp_path, kind)
    allow_list = tmp_path / "SHA256SUMS"
    allow_list.write_text(f"{'0' * 64}  model.zip\n")
    env = gym.make("ShapeBallVelocityField-v2")
    try:
        with pytest.raises(ValueError, match="not a regular file"):
            load_policy(str(path), env, allow_list=allow_list if allow else None)
    finally:
        env.close()


@unix_only
@pytest.mark.parametrize("kind", ["fifo", "symlink to /dev/zero"])
def test_a_run_folder_whose_model_is_not_a_regular_file_is_refused_promptly(tmp_path, prompt, kind):
    from agents.loader import load_agent

    (tmp_path / "config.yml").write_text("algo: ppo\nenv_id: ShapeBall-v2\n")
    _not_regular(tmp_path, kind)
    with pytest.raises(ValueError, match=r"model\.zip: is a .*, not a regular file"):
        load_agent(tmp_path, gym.make("ShapeBall-v2", config={"backend": "analytic"}))


@unix_only
def test_a_fifo_allow_list_or_config_is_refused_promptly(tmp_path, prompt):
    from agents.loader import read_run

    os.mkfifo(tmp_path / "config.yml")
    (tmp_path / "model.zip").write_bytes(b"PK")
    with pytest.raises(ValueError, match=r"config\.yml: is a FIFO"):
        read_run(tmp_path)
    os.mkfifo(tmp_path / "SHA256SUMS")
    with pytest.raises(ValueError, match=r"SHA256SUMS: is a FIFO"):
        read_run(tmp_path / "model.zip", tmp_path / "SHA256SUMS")


@unix_only
def test_the_cli_refuses_a_device_as_a_policy_in_one_line(tmp_path, prompt, capsys):
    from shapeball_env.cli import main

    link = tmp_path / "model.zip"
    link.symlink_to("/dev/zero")
    argv = ["evaluate", "--policy", str(link), "--episodes", "1", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is a character device, not a regular file" in err.strip().splitlines()[-1] and "Traceback" not in err


def test_a_file_over_the_size_bound_is_refused(tmp_path):
    (tmp_path / "big.zip").write_bytes(b"x" * 11)
    with pytest.raises(ValueError, match="11 bytes is over the 10 byte bound"):
        read_regular(tmp_path / "big.zip", max_bytes=10)
    assert read_regular(tmp_path / "big.zip", max_bytes=11) == b"x" * 11


# -- a link kind names an adapter class, nothing else is called ---------------------------------------
@pytest.mark.parametrize("kind", ["os:system", "subprocess:Popen"])
def test_a_link_kind_that_is_not_an_adapter_class_is_refused_without_being_called(kind, monkeypatch):
    import subprocess

    from shapeball_env.config import display_config
    from shapeball_env.hardware.link_adapters import make_link

    calls = []
    target = {"os": os, "subprocess": subprocess}[kind.split(":")[0]]
    name = kind.split(":")[1]
    real = getattr(target, name)
    if isinstance(real, type):

        class Recording(real):
            def __init__(self, *args, **kwargs):
                calls.append(args)

        monkeypatch.setattr(target, name, Recording)
    else:
        monkeypatch.setattr(target, name, lambda *args, **kwargs: calls.append(args))
    with pytest.raises(ValueError, match="'module:Class' link kind runs code from that module"):
        make_link({"kind": kind}, None, display_config("default"))
    assert calls == []


def test_a_hardware_config_naming_a_function_as_link_kind_is_refused(monkeypatch):
    from shapeball_env.config import display_config
    from shapeball_env.hardware.hardware_config import load_hardware_config
    from shapeball_env.hardware.link_adapters import make_link

    calls = []
    monkeypatch.setattr(os, "system", lambda command: calls.append(command))
    hw = load_hardware_config({"link": {"kind": "os:system"}})
    with pytest.raises(ValueError, match=r"'os:system' is function .*not an adapter class"):
        make_link(hw.link, hw.serial, display_config("default"))
    assert calls == []


# -- plugin names: unique, case-sensitive, never replaced silently -----------------------------------
def _fake_entry_points(monkeypatch, group, *provided):
    """``entry_points(group=...)`` answers ``provided``: (name, "module:attr", distribution, object)."""
    from types import SimpleNamespace

    from shapeball_env import plugins

    fakes = [
        SimpleNamespace(name=n, value=v, group=group, dist=SimpleNamespace(name=d), load=lambda o=o: o)
        for n, v, d, o in provided
    ]
    real = plugins.entry_points
    monkeypatch.setattr(
        plugins, "entry_points", lambda group=None: fakes if group == fakes[0].group else real(group=group)
    )


def _mine(env, arg, **kwargs):
    return ("mine", arg)


def _theirs(env, arg, **kwargs):
    return ("theirs", arg)


def test_a_name_two_packages_provide_is_an_error_naming_both(monkeypatch):
    from shapeball_env.plugins import Registry

    group = "shapeball.test_policies"
    _fake_entry_points(
        monkeypatch,
        group,
        ("apf", "baselines.apf.plugin:policy", "shapeball", _mine),
        ("apf", "other.apf:policy", "otherpkg", _theirs),
    )
    registry = Registry(group, "policy")
    assert registry.names() == ["apf"]
    with pytest.raises(
        ValueError, match=r"provided by shapeball \(baselines.apf.plugin:policy\) and otherpkg \(other.apf:policy\)"
    ):
        registry.factory("apf")
    registry.register("apf", _theirs, replace=True)  # the way to choose
    assert registry.factory("apf") is _theirs


def test_the_same_entry_point_found_twice_is_one_provider(monkeypatch):
    from shapeball_env.plugins import Registry

    group = "shapeball.test_policies"
    twice = ("apf", "baselines.apf.plugin:policy", "shapeball", _mine)
    _fake_entry_points(monkeypatch, group, twice, twice)
    assert Registry(group, "policy").factory("apf") is _mine


def test_registering_a_taken_name_needs_replace_and_built_ins_cannot_be_replaced():
    from shapeball_env.plugins import POLICIES, Registry

    registry = Registry(POLICIES.group, POLICIES.what, reserved=POLICIES.reserved)  # the installed entry points
    with pytest.raises(ValueError, match=r"'apf' is already provided by shapeball \(baselines.apf.plugin:policy\)"):
        registry.register("apf", _mine)
    registry.register("apf", _mine, replace=True)
    assert registry.factory("apf") is _mine
    registry.register("probe", _mine)
    with pytest.raises(ValueError, match="'probe' is already registered .*replace=True"):
        registry.register("probe", _theirs)
    assert registry.factory("probe") is _mine
    for name in ("random", "zero"):
        with pytest.raises(ValueError, match=f"'{name}' is a built-in policy name"):
            registry.register(name, _mine, replace=True)
    with pytest.raises(ValueError, match="without ':'"):
        registry.register("mine:x", _mine)


def test_policy_names_are_case_sensitive_and_arguments_are_passed_as_written(monkeypatch):
    from shapeball_env.evaluation import load_policy
    from shapeball_env.evaluation.policies import policy_name
    from shapeball_env.plugins import POLICIES, Registry

    registry = Registry(POLICIES.group, POLICIES.what, reserved=POLICIES.reserved)
    monkeypatch.setattr("shapeball_env.evaluation.policies.POLICIES", registry)
    registry.register("MyUpper", _mine)
    registry.register("myupper", _theirs)
    assert load_policy("MyUpper:/Path/To/W.PT", None) == ("mine", "/Path/To/W.PT")
    assert load_policy("myupper", None) == ("theirs", None)
    assert policy_name("MyUpper:/Path/To/W.PT") == "MyUpper:/Path/To/W.PT"


# -- a broken plugin command leaves the shapeball command working ---------------------------------------
def _missing_attribute():
    raise AttributeError("module 'lab.cli' has no attribute 'add_parser'")


def _raising_add_parser(sub):
    sub.add_parser("half", help="registered, then the plugin fails")
    raise RuntimeError("plugin bug\nsecond line")


def _hello_add_parser(sub):
    p = sub.add_parser("hello", help="a working plugin command")
    p.set_defaults(func=lambda args: 7)


@pytest.fixture
def broken_commands(monkeypatch):
    from types import SimpleNamespace

    from shapeball_env import plugins

    def ep(name, value, load):
        return SimpleNamespace(
            name=name, value=value, group="shapeball.commands", dist=SimpleNamespace(name="lab"), load=load
        )

    fakes = [
        ep("gone", "lab.cli:add_parser", _missing_attribute),
        ep("half", "lab.half:add_parser", lambda: _raising_add_parser),
        ep("evaluate", "lab.evaluate:add_parser", lambda: _hello_add_parser),
        ep("hello", "lab.hello:add_parser", lambda: _hello_add_parser),
    ]
    real = plugins.entry_points
    monkeypatch.setattr(
        plugins, "entry_points", lambda group=None: fakes if group == "shapeball.commands" else real(group=group)
    )


def test_broken_plugin_commands_are_skipped_with_one_line_each(broken_commands, capsys):
    from shapeball_env.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out, err = capsys.readouterr()
    assert "{demo,evaluate,run,emulate,calibrate,sysid,hello}" in out  # the half-added 'half' is gone too
    lines = {line.split("'")[1]: line for line in err.strip().splitlines()}
    assert sorted(lines) == ["evaluate", "gone", "half"]
    assert all(line.startswith("shapeball: skipped the plugin command entry point") for line in lines.values())
    assert "lab (lab.cli:add_parser)" in lines["gone"] and "AttributeError" in lines["gone"]
    assert "RuntimeError: plugin bug second line" in lines["half"]
    assert "is a built-in command" in lines["evaluate"]
    assert main(["hello"]) == 7
    with pytest.raises(SystemExit) as e:
        main(["half"])
    assert e.value.code == 2  # argparse: not a command
    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--help"])  # the built-in, not the plugin of that name
    assert e.value.code == 0 and "--policy" in capsys.readouterr().out


def test_vecnormalize_with_a_training_run_is_refused_not_ignored(tmp_path):
    """A training run loads its own statistics; a --vecnormalize given beside one was silently dropped."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yml").write_text("algo: ppo\n")
    (run / "model.zip").write_bytes(b"not read")
    stats = tmp_path / "stats.pkl"
    stats.write_bytes(b"not read either")
    env = gym.make("ShapeBall-v2", config={"backend": "analytic"})
    try:
        with pytest.raises(ValueError, match="training run.*vecnormalize"):
            load_policy(str(run), env, vecnormalize=str(stats))
    finally:
        env.close()
