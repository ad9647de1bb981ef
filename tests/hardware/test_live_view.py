"""The live view: frames are served and decode, the overlay follows the ball, the numbers are
served, ``shapeball run --view`` serves it only while running, and (where Debian's chromium is
installed) the page renders in a headless browser."""

import json
import os
import shutil
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from shapeball_env.display import BallSpec
from shapeball_env.hardware.hardware_display import HardwareDisplay
from shapeball_env.hardware.live_view import LiveView
from shapeball_env.hardware.view_overlay import SurfaceToImage

SHOTS = os.environ.get("SHAPEBALL_TEST_SHOTS")  # a folder: the headless browser's screenshot is kept there


@pytest.fixture
def viewed(make_emulator, emulator_host_config):
    """(emulator, display, view) in lock-step, one ball at (3, 6) after reset."""
    emu = make_emulator(start_px=[[3.0, 6.0]], lockstep=True, k1=-0.1)
    d = HardwareDisplay(emulator_host_config(emu, reset={"mode": "none"}), [BallSpec("orange")])
    view = LiveView(d)
    d.reset(np.array([[3.0, 6.0]]))
    yield emu, d, view
    view.close()
    d.close()


def _get(url, timeout=5.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.read()


def _frame(view) -> np.ndarray:
    time.sleep(1.5 / view.max_fps)  # past the view's rate limit: a fresh drawing
    img = cv2.imdecode(np.frombuffer(_get(view.url + "frame.jpg"), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[0] > 400 and img.shape[1] > 480
    return img


def _tracked_marker(img, width=480) -> np.ndarray:
    """Centre (u, v) of the magenta tracked-ball marker on the camera part of the view."""
    b, g, r = (img[:, :width, k].astype(int) for k in range(3))
    v, u = np.nonzero((b > 180) & (r > 180) & (g < 90))
    assert len(u) > 20, "no tracked-ball marker in the view"
    return np.array([u.mean(), v.mean()])


def _steps(d, n):
    for _ in range(n):
        d.command(np.zeros((10, 10)))
        d.advance()


def test_frames_decode_and_the_overlay_moves_with_the_ball(viewed):
    emu, d, view = viewed
    to_image = SurfaceToImage(d.hw)
    z = d.config.ball_diameter_mm / 2
    view.set_goals([[6.5, 3.5]])
    _steps(d, 3)
    first = _tracked_marker(_frame(view))
    assert np.linalg.norm(first - to_image([3.0, 6.0], z)[0]) < 1.5  # image pixels
    emu.place([[7.0, 4.0]])
    _steps(d, 3)
    second = _tracked_marker(_frame(view))
    assert np.linalg.norm(second - to_image([7.0, 4.0], z)[0]) < 1.5
    assert np.linalg.norm(second - first) > 80  # it moved with the ball (4 x 2 pixels on the surface)
    state = json.loads(_get(view.url + "state.json"))
    assert np.linalg.norm(np.array(state["balls"][0]["position"]) - [7.0, 4.0]) < 0.1
    assert state["goals"] == [[6.5, 3.5]] and state["steps"] == 6 and len(state["command_mm"]) == 10
    timing = {"deadline_misses", "worst_lateness_s", "round_trip_s", "frame_age_s", "camera_fps", "view_fps"}
    assert timing <= set(state)


@pytest.mark.realtime
def test_the_mjpeg_stream_serves_decodable_frames_at_the_view_rate(viewed):
    emu, d, view = viewed
    stop = threading.Event()
    stepper = threading.Thread(target=lambda: [_steps(d, 1) for _ in iter(stop.is_set, True)])
    stepper.start()
    try:
        with urllib.request.urlopen(view.url + "stream.mjpg", timeout=5.0) as r:
            t, data, frames, times = time.monotonic(), b"", [], []
            while time.monotonic() - t < 2.0:
                data += r.read1(65536)
                while (end := data.find(b"\xff\xd9")) >= 0:
                    start = data.find(b"\xff\xd8")
                    frames.append(cv2.imdecode(np.frombuffer(data[start : end + 2], np.uint8), cv2.IMREAD_COLOR))
                    times.append(time.monotonic())
                    data = data[end + 2 :]
            rate = (len(frames) - 1) / (times[-1] - times[0])  # Hz, from the first frame on
    finally:
        stop.set()
        stepper.join()
    assert all(f is not None for f in frames) and rate > 5.0, (len(frames), rate)  # Hz; at most max_fps (15)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_run_with_view_serves_while_running_and_stops_with_the_run(make_emulator, emulator_host_config, tmp_path):
    from shapeball_env.cli import main

    emu = make_emulator(start_px=[[3.5, 6.5]], lockstep=True)
    cfg = tmp_path / "hw.json"
    cfg.write_text(json.dumps(emulator_host_config(emu, reset={"mode": "none"})))
    port = _free_port()
    seen = {}

    def watch():  # a person's browser while the run goes on (main() must run in the main thread)
        deadline = time.monotonic() + 20.0
        while "state" not in seen and time.monotonic() < deadline:
            try:
                seen["page"] = _get(f"http://127.0.0.1:{port}/").decode()
                time.sleep(0.5)
                req = urllib.request.Request(
                    f"http://127.0.0.1:{port}/state.json", headers={"Host": f"viewer.lan:{port}"}
                )
                with urllib.request.urlopen(req, timeout=5.0) as r:  # a name allowed with --view-allow-host
                    seen["state"] = json.loads(r.read())
            except (urllib.error.URLError, ConnectionError):
                time.sleep(0.05)

    watcher = threading.Thread(target=watch)
    watcher.start()
    try:
        rc = main(
            [
                "run",
                "--hardware",
                str(cfg),
                "--policy",
                "apf",
                "--task-params",
                json.dumps({"start": [[3.5, 6.5]], "goal": [[6.5, 3.5]]}),
                "--steps",
                "40",
                "--view",
                "--view-port",
                str(port),
                "--view-allow-host",
                "viewer.lan",
            ]
        )
    finally:
        watcher.join(25.0)
    assert rc == 0
    assert "shapeball live view" in seen["page"] and "/frame.jpg" in seen["page"]
    assert seen["state"]["goals"] == [[6.5, 3.5]] and seen["state"]["steps"] > 0
    with pytest.raises((urllib.error.URLError, ConnectionError)):
        _get(f"http://127.0.0.1:{port}/", timeout=1.0)


def _chromium(tmp_path, *args, timeout=25, tries=3):
    """Headless Chromium on the page; a start that hangs (seen now and then on a busy machine, before
    the page is even requested) is killed and tried once more with a fresh profile."""
    for attempt in range(tries):
        base = [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--virtual-time-budget=3000",
            f"--user-data-dir={tmp_path / f'profile{attempt}'}",
        ]
        try:
            return subprocess.run([*base, *args], capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            if attempt == tries - 1:
                raise
    raise AssertionError("unreachable")


def _yellow(img) -> np.ndarray:
    """Pixels near the top of viridis (the height limit on the colour scale), BGR."""
    return np.abs(img.astype(int) - [37, 231, 253]).sum(axis=2) < 60


needs_chromium = pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium package")


@needs_chromium
def test_the_page_renders_in_headless_chromium(viewed, tmp_path):
    emu, d, view = viewed
    view.set_goals([[6.5, 3.5]])
    _steps(d, 3)
    emu.place([[5.0, 5.0]])
    _steps(d, 20)  # the ball moved: the strip has a speed and a distance to show
    shot = tmp_path / "page.png"
    out = _chromium(tmp_path, "--window-size=1000,900", f"--screenshot={shot}", view.url)
    assert out.returncode == 0 and shot.exists(), out.stderr[-2000:]
    if SHOTS:
        shutil.copy(shot, Path(SHOTS) / "live_view_page.png")
    img = cv2.imread(str(shot))
    _tracked_marker(img, width=1000)  # the view image was loaded and drawn
    assert _yellow(img).sum() > 50  # the colour scale (a flat command has no yellow of its own)
    dom = _chromium(tmp_path, "--dump-dom", view.url).stdout
    frames = int(dom.split('data-frames="')[1].split('"')[0])
    assert frames >= 2 and 'data-status="running"' in dom and "ball 0 (orange) at " in dom, dom[:3000]
    assert "deadline misses " in dom and "px to goal" in dom, dom[:3000]


@needs_chromium
def test_the_page_says_running_before_the_ball_is_seen(unseen, tmp_path):
    d, view = unseen
    dom = _chromium(tmp_path, "--dump-dom", view.url).stdout
    assert 'data-status="waiting"' in dom and "waiting to see the ball" in dom, dom[:3000]
    assert "run ended" not in dom.split("<script>")[0]


@pytest.fixture
def unseen(make_emulator, emulator_host_config):
    """(display, view) before any ball state: no reset yet."""
    emu = make_emulator(start_px=[[3.0, 6.0]], lockstep=True)
    d = HardwareDisplay(emulator_host_config(emu, reset={"mode": "none"}), [BallSpec("orange")])
    view = LiveView(d)
    yield d, view
    view.close()
    d.close()


def test_state_json_is_strict_json_before_the_ball_is_seen(unseen):
    d, view = unseen
    assert d.latest_state is None

    def refuse(constant):
        raise AssertionError(f"/state.json holds {constant}, which is not JSON")

    s = json.loads(_get(view.url + "state.json"), parse_constant=refuse)
    ball = s["balls"][0]
    assert ball["position"] is None and ball["velocity"] is None and ball["speed_px_s"] is None
    assert ball["visible"] is False and ball["distance_to_goal_px"] is None
    assert s["running"] is True and s["steps"] == 0
