"""The live view under load and attack: a flood of clients on loopback does not delay the control
loop (clients and drawing live in the view's own process), connections are capped and a header
trickled byte by byte runs out of time, and a request naming another host (DNS rebinding) is refused."""

import json
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from shapeball_env.display import BallSpec
from shapeball_env.hardware.hardware_display import HardwareDisplay
from shapeball_env.hardware.http_guard import HEADER_TIMEOUT_S, MAX_CONNECTIONS
from shapeball_env.hardware.live_view import LiveView
from shapeball_env.hardware.view_server import ViewState, make_server

FLOOD = Path(__file__).with_name("view_flood.py")


@pytest.fixture
def viewed(make_emulator, emulator_host_config):
    """(emulator, display, view) in lock-step, one ball at (3, 6) after reset; the view also answers viewer.lan."""
    emu = make_emulator(start_px=[[3.0, 6.0]], lockstep=True)
    d = HardwareDisplay(emulator_host_config(emu, reset={"mode": "none"}), [BallSpec("orange")])
    view = LiveView(d, allowed_hosts=["viewer.lan"])
    d.reset(np.array([[3.0, 6.0]]))
    yield emu, d, view
    view.close()
    d.close()


@pytest.fixture
def server():
    """A view server in this process (no run behind it): (host, port)."""

    view = ViewState(15.0, lambda message: None, {})
    httpd = make_server(view, 0)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05})
    thread.start()
    yield httpd.server_address[:2]
    view.stop()
    httpd.shutdown()
    httpd.server_close()
    thread.join(2.0)


def _steps(d, n):
    for _ in range(n):
        d.command(np.zeros((10, 10)))
        d.advance()


def _get(url, host=None, timeout=3.0):
    req = urllib.request.Request(url, headers={"Host": host} if host else {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


@pytest.mark.realtime
def test_a_client_flood_does_not_delay_the_control_loop(viewed):
    emu, d, view = viewed
    period = d.config.control_period_s
    _steps(d, 3)
    threads_before = threading.active_count()
    # 300 connections trickling header bytes and 2 clients fetching page, state and frames back to back
    flood = subprocess.Popen(
        [sys.executable, str(FLOOD), str(view.port), "3.5", "300", "2"], stdout=subprocess.PIPE, text=True
    )
    try:
        assert flood.stdout.readline().strip() == "ready"
        _steps(d, 10)  # the loop back on its schedule after the wait for the flood
        d.scheduler.reset_counters()
        times, most_threads = [time.monotonic()], 0
        for _ in range(60):  # 60 control periods, 2.3 s
            _steps(d, 1)
            times.append(time.monotonic())
            most_threads = max(most_threads, threading.active_count())
        out = json.loads(flood.communicate(timeout=20)[0].strip().splitlines()[-1])
    finally:
        flood.kill()
        flood.wait()
    dt = np.diff(times)
    assert most_threads <= threads_before, (threads_before, most_threads)  # no client thread in the run
    # the loop's period stays within its deadline (a loaded test machine gets some slack on the worst)
    assert np.median(dt) < 1.05 * period and dt.mean() < 1.1 * period and dt.max() < 3 * period, (
        np.median(dt),
        dt.mean(),
        dt.max(),
    )
    assert out["dropped"] > 0 and out["requests"] > 0, out  # the flood was served, and bounded


@pytest.mark.realtime
def test_connections_beyond_the_cap_wait_without_a_thread_until_idle_ones_run_out_of_time(server):
    base = threading.active_count()
    socks = [socket.create_connection(server, timeout=3.0) for _ in range(MAX_CONNECTIONS + 60)]  # silent
    try:
        time.sleep(0.5)
        assert threading.active_count() <= base + MAX_CONNECTIONS, threading.active_count() - base
        t = time.monotonic()
        assert _get_status(server, timeout=HEADER_TIMEOUT_S + 3.0) == 200  # answered once the idle ones are dropped
        assert time.monotonic() - t < HEADER_TIMEOUT_S + 2.0
    finally:
        for s in socks:
            s.close()


def _get_status(server, timeout=1.0):
    try:
        return _get(f"http://{server[0]}:{server[1]}/", timeout=timeout)[0]
    except OSError:
        return None


def test_a_header_trickled_byte_by_byte_runs_out_of_time(server):
    header = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Pad: " + b"a" * 1000
    with socket.create_connection(server, timeout=0.1) as s:
        t = time.monotonic()
        for k in range(len(header)):
            if time.monotonic() - t > HEADER_TIMEOUT_S + 3.0:
                break
            try:
                s.sendall(header[k : k + 1])
                if s.recv(1) == b"":
                    break
            except TimeoutError:
                continue
            except OSError:
                break
        held = time.monotonic() - t
    assert HEADER_TIMEOUT_S - 0.2 < held < HEADER_TIMEOUT_S + 1.0, held  # s, though a byte came every 0.1 s


@pytest.mark.parametrize("host", ["rebound.example.com:{port}", "rebound.example.com", "127.0.0.1:1"])
def test_the_live_view_refuses_another_host(viewed, host):
    emu, d, view = viewed
    host = host.format(port=view.port)
    for path in ["", "state.json", "frame.jpg"]:
        code, body = _get(view.url + path, host)
        assert code == 421 and b"Host" in body, (path, code, body[:200])


def test_the_live_view_answers_its_local_names_and_allowed_hosts(viewed):
    emu, d, view = viewed
    for host in ["127.0.0.1:{port}", "localhost:{port}", "[::1]:{port}", "viewer.lan:{port}", "Viewer.LAN:{port}"]:
        code, body = _get(view.url + "state.json", host.format(port=view.port))
        assert code == 200 and json.loads(body)["running"], (host, code)
