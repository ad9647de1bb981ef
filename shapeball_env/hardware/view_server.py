"""The live view's own process: it serves the page and draws the view, so that neither its clients
nor its drawing share the run's process (its interpreter lock, its threads) with the control loop.

``python -m shapeball_env.hardware.view_server FD`` is that process (``live_view.LiveView`` starts
it, with one end of a socket pair as FD; the run's own ``__main__`` is never imported again there).
``serve(conn)`` reads ``("start", port, max_fps, allowed_hosts, static, first state)``, answers
``("ready", port)`` (or ``("error", why)``), then reads ``("state", dict)`` and ``("frame", index,
image)`` messages from the run (until ``("stop",)`` or the pipe closes). It answers ``/``,
``/state.json``, ``/frame.jpg`` and ``/stream.mjpg`` on 127.0.0.1:``port`` (``http_guard``: Host
checked, at most ``MAX_CONNECTIONS`` clients, a header in ``HEADER_TIMEOUT_S``); its drawing thread
draws a view of each new frame while clients ask for views (at most ``max_fps`` a second; the
answers never draw), and it tells the run ``("want", until)`` (time.monotonic s) while views are
asked for, so the run sends camera frames only then. It runs at a lower priority (``NICE``) than
the run.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from collections import deque

import cv2
import numpy as np

from .http_guard import BoundedHTTPServer, GuardedHandler, local_hosts
from .view_overlay import HISTORY_S, draw_view

BOUNDARY = "shapeballview"
TIMEOUT_S = 5.0  # s, a stalled read or write on an answered connection
WANTED_S = 2.0  # s, camera frames keep coming this long after a view was asked for
FIRST_FRAME_S = 1.0  # s
STALE_S = 1.0  # s without a state from the run: it is no longer running
NICE = 5

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>shapeball live view</title>
<style>body{background:#111;color:#ddd;font:13px monospace;margin:12px} img{max-width:100%;display:block}
#status{font-size:15px;margin:4px 0 8px} .running{color:#7c7} .ended{color:#e77} .waiting{color:#ec6}</style>
</head><body data-frames="0" data-status="waiting">
<h3>shapeball live view</h3>
<div id="status" class="waiting">connecting to the run</div>
<img id="view" alt="camera view with the tracked balls, velocities and goals; the commanded surface (mm)
 on axes in surface pixels; speed and distance to goal over the last seconds">
<pre id="state"></pre>
<script>
const img = document.getElementById("view"), pre = document.getElementById("state");
const status = document.getElementById("status");
let frames = 0;
function next() { img.src = "/frame.jpg?n=" + frames; }
img.onload = () => { document.body.dataset.frames = ++frames; setTimeout(next, 50); };
img.onerror = () => setTimeout(next, 500);
next();
function show(kind, text) { status.className = kind; status.textContent = text; document.body.dataset.status = kind; }
const num = (v, scale, digits) => v === null ? "?" : (scale * v).toFixed(digits);
async function poll() {
  let r;
  try { r = await fetch("/state.json", {cache: "no-store"}); }
  catch (e) { show("ended", "run ended (the run's live view no longer answers)"); setTimeout(poll, 1000); return; }
  try {
    const s = await r.json();
    if (!r.ok) throw new Error(s.error || r.status);
    const seen = s.balls.some(b => b.visible);
    if (!s.running) show("ended", `run ended or stalled: no news from it for ${num(s.state_age_s, 1, 1)} s`);
    else show(seen ? "running" : "waiting", `running, step ${s.steps}` + (seen ? "" : ", waiting to see the ball"));
    const balls = s.balls.map((b, i) => `ball ${i} (${b.colour}) ` + (b.position === null ? "not seen yet" :
      `at ${b.position.map(v => v.toFixed(2))} px, v ${b.velocity.map(v => v.toFixed(2))} px/s, ` +
      `${num(b.speed_px_s, 1, 2)} px/s, ${num(b.distance_to_goal_px, 1, 2)} px to goal` +
      (b.visible ? "" : ", NOT SEEN"))).join("\\n");
    pre.textContent = `step ${s.steps}   deadline misses ${s.deadline_misses}   worst late ` +
      `${num(s.worst_lateness_s, 1e3, 1)} ms   round trip ${num(s.round_trip_s, 1e3, 1)} ms   ` +
      `frame age ${num(s.frame_age_s, 1e3, 1)} ms   camera ${num(s.camera_fps, 1, 1)} Hz   ` +
      `view ${num(s.view_fps, 1, 1)} Hz\\n` + balls + (s.goals ? `\\ngoals ${JSON.stringify(s.goals)} px` : "");
  } catch (e) { show("waiting", "could not read the run's state (" + e + ")"); }
  setTimeout(poll, 250);
}
poll();
</script></body></html>
"""


def _ms(v) -> str:
    return "?" if v is None else f"{1e3 * v:.1f}"


class ViewState:
    """What the process knows of the run: the newest state and frame, the history, the drawn view."""

    def __init__(self, max_fps: float, tell, static: dict):
        """``tell(message)`` sends a message to the run (thread-safe)."""
        self.max_fps, self.tell, self.static = max_fps, tell, static
        self.wanted_until = 0.0  # time.monotonic s: views are asked for until then
        self.lock = threading.Lock()
        self.changed = threading.Condition(self.lock)  # a new frame, a new view, an ask or a stop
        self.stopping = threading.Event()
        self.state: dict | None = None
        self.state_at = 0.0
        self.frame: np.ndarray | None = None
        self.frame_index = -1
        self.history: deque[tuple[float, list, list]] = deque()
        self.jpeg: bytes | None = None
        self.drawn_index = -1
        self.rendered_at = 0.0
        self.times: deque[float] = deque(maxlen=30)

    def receive(self, message) -> None:
        kind = message[0]
        with self.lock:
            if kind == "state":
                s, now = message[1], time.monotonic()
                self.state, self.state_at = s, now
                self.history.append(
                    (now, [b["speed_px_s"] for b in s["balls"]], [b["distance_to_goal_px"] for b in s["balls"]])
                )
                while self.history and now - self.history[0][0] > HISTORY_S:
                    self.history.popleft()
            elif kind == "frame":
                self.frame_index, self.frame = message[1], message[2]
                self.changed.notify_all()

    def public_state(self) -> dict:
        with self.lock:
            s = dict(self.state or {"steps": 0, "balls": [], "goals": None})
            age = time.monotonic() - self.state_at
            times = list(self.times)
        s["running"] = self.state is not None and age < STALE_S
        s["state_age_s"] = age if self.state is not None else None
        s["view_fps"] = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        return s

    def view(self, after: float = 0.0, wait_s: float = FIRST_FRAME_S) -> tuple[float, bytes | None]:
        """(when drawn, JPEG) of the newest view, waiting up to ``wait_s`` for one drawn after ``after``
        (time.monotonic s), up to ``FIRST_FRAME_S`` on the first ask after none for ``WANTED_S``.
        Asking keeps frames coming for ``WANTED_S``."""
        now = time.monotonic()
        if self.wanted_until <= now:
            wait_s = max(wait_s, FIRST_FRAME_S)
        if now + WANTED_S - self.wanted_until > WANTED_S / 4:  # tell the run now and then, not on every ask
            self.wanted_until = now + WANTED_S
            self.tell(("want", self.wanted_until))
        with self.lock:
            self.changed.notify_all()
            self.changed.wait_for(lambda: self.rendered_at > after or self.stopping.is_set(), wait_s)
            return self.rendered_at, self.jpeg

    def draw_forever(self) -> None:
        """The drawing thread: a view of each new frame while asked for, at most ``max_fps`` a second."""
        while not self.stopping.is_set():
            with self.lock:
                self.changed.wait_for(
                    lambda: (
                        self.stopping.is_set()
                        or (self.frame_index != self.drawn_index and self.wanted_until > time.monotonic())
                    ),
                    0.5,
                )
                wait = self.rendered_at + 1.0 / self.max_fps - time.monotonic()
            if self.stopping.is_set() or self.frame_index == self.drawn_index:
                continue
            if wait > 0:
                self.stopping.wait(wait)
            with self.lock:
                frame, index, state, history = self.frame, self.frame_index, self.state, list(self.history)
            if frame is None or state is None:
                continue
            jpeg = self._draw(frame, state, history)
            with self.lock:
                self.jpeg, self.drawn_index = jpeg, index
                self.rendered_at = time.monotonic()
                self.times.append(self.rendered_at)
                self.changed.notify_all()

    def _draw(self, frame: np.ndarray, s: dict, history: list) -> bytes:
        st = self.static
        now = time.monotonic()

        def arr(key, fill):
            return np.array([fill if b[key] is None else b[key] for b in s["balls"]], float).reshape(-1, 2)

        def series(k):
            return np.array([[np.nan if v is None else v for v in h[k]] for h in history], float)

        lines = [
            f"step {s['steps']}  deadline misses {s['deadline_misses']}  worst late {_ms(s['worst_lateness_s'])} ms  "
            f"round trip {_ms(s['round_trip_s'])} ms  frame age {_ms(s['frame_age_s'])} ms  "
            f"camera {s['camera_fps'] or 0:.1f} Hz"
        ]
        strip = None
        if history:
            strip = (np.array([h[0] for h in history]) - now, series(1), series(2))
        img = draw_view(
            frame,
            st["to_image"],
            st["ball_z_mm"],
            arr("position", np.nan),
            arr("velocity", 0.0),
            np.array([b["visible"] for b in s["balls"]], bool),
            None if s["goals"] is None else np.array(s["goals"], float).reshape(-1, 2),
            np.array(s["command_mm"], float),
            st["max_height_mm"],
            lines,
            strip,
        )
        return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes()

    def stream(self, handler) -> None:
        handler.send_response(200)
        handler.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        handler.send_header("Cache-Control", "no-store")
        handler.end_headers()
        last = 0.0
        while not self.stopping.is_set():
            drawn, jpeg = self.view(last)
            if jpeg is None or drawn <= last:
                continue
            last = drawn
            try:
                handler.wfile.write(
                    f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                    + jpeg
                    + b"\r\n"
                )
                handler.wfile.flush()
            except OSError:
                return

    def stop(self) -> None:
        with self.lock:
            self.stopping.set()
            self.changed.notify_all()


def make_server(view: ViewState, port: int, allowed_hosts=()) -> BoundedHTTPServer:
    class Handler(GuardedHandler):
        protocol_version = "HTTP/1.0"
        timeout = TIMEOUT_S

        def do_GET(self):
            path = self.path.split("?")[0]
            if path == "/":
                return self._reply(200, "text/html; charset=utf-8", PAGE.encode())
            if path == "/state.json":
                return self._reply(200, "application/json", json.dumps(view.public_state(), allow_nan=False).encode())
            if path == "/frame.jpg":
                # a view drawn after the ask, or the newest if none comes within two view periods
                jpeg = view.view(time.monotonic(), 2.0 / view.max_fps)[1]
                return self._reply(
                    200 if jpeg else 503, "image/jpeg" if jpeg else "text/plain", jpeg or b"no camera frame yet"
                )
            if path == "/stream.mjpg":
                return view.stream(self)
            self._reply(404, "text/plain", b"not found")

        def _reply(self, code, ctype, data):
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(data)

    httpd = BoundedHTTPServer(("127.0.0.1", port), Handler)
    httpd.allowed_hosts = local_hosts(httpd.server_address[1], allowed_hosts)
    return httpd


def serve(conn) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run handles Ctrl-C and then stops this process
    with contextlib.suppress(OSError):
        os.nice(NICE)
    _, port, max_fps, allowed_hosts, static, state = conn.recv()
    sending = threading.Lock()

    def tell(message):
        with sending, contextlib.suppress(OSError, ValueError):
            conn.send(message)

    view = ViewState(max_fps, tell, static)
    view.receive(("state", state))  # the first request already has the numbers
    try:
        httpd = make_server(view, port, allowed_hosts)
    except OSError as e:
        tell(("error", f"{type(e).__name__}: {e}"))
        return
    tell(("ready", httpd.server_address[1]))
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
    thread.start()
    drawer = threading.Thread(target=view.draw_forever, daemon=True)
    drawer.start()
    try:
        while True:
            message = conn.recv()
            if message[0] == "stop":
                break
            view.receive(message)
    except (EOFError, OSError):  # the run went away
        pass
    finally:
        view.stop()
        httpd.shutdown()
        httpd.server_close()
        thread.join(2.0)
        drawer.join(2.0)


if __name__ == "__main__":
    from multiprocessing.connection import Connection

    serve(Connection(int(sys.argv[1])))
