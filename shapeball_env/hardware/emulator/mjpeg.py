"""An MJPEG-over-HTTP server on 127.0.0.1 that ``cv2.VideoCapture`` opens like an IP camera.

GET /stream.mjpg: multipart/x-mixed-replace JPEG stream: the newest frame whenever one is published
(a slow reader skips frames), or, with ``every_frame=True`` (the emulator's lock-step mode), every
published frame in order (up to ``RING_FRAMES`` behind);
GET /snapshot.jpg: the newest frame; GET /status: JSON from ``status()``; POST /fault, /place:
JSON bodies passed to ``control(path, body)`` (the emulator's fault injection and ball placement).

The control endpoint takes only ``Content-Type: application/json`` (a web page can send text/plain
cross-origin without a CORS preflight; JSON needs one, which this server never grants), bodies of
at most ``MAX_BODY_BYTES`` with a Content-Length, and answers 400 (``control`` raised ValueError or
TypeError), 404 (KeyError), 408, 411, 413 or 415 with ``{"error": why}``. Every connection has a
socket timeout of ``TIMEOUT_S`` (s) and its own thread, so a slow or stalled client is dropped and
never holds up another; at most ``http_guard.MAX_CONNECTIONS`` at once, a request header within
``http_guard.HEADER_TIMEOUT_S``. Every request must name the server as ``Host`` (127.0.0.1:PORT,
localhost:PORT, [::1]:PORT or one of ``allowed_hosts``), else 421: a page served from another name
that resolves to 127.0.0.1 (DNS rebinding) is refused.
"""

from __future__ import annotations

import json
import threading
from collections import deque
from collections.abc import Callable
from urllib.parse import urlsplit

from ..http_guard import BoundedHTTPServer, GuardedHandler, local_hosts

BOUNDARY = b"shapeballframe"
MAX_BODY_BYTES = 4096
TIMEOUT_S = 2.0
RING_FRAMES = 16


class MjpegServer:
    def __init__(
        self,
        status: Callable[[], dict],
        control: Callable[[str, dict], dict],
        host: str = "127.0.0.1",
        port: int = 0,
        every_frame: bool = False,
        allowed_hosts=(),
    ):
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self.every_frame = every_frame
        self._ring: deque[tuple[int, bytes]] = deque(maxlen=RING_FRAMES)
        self._index = 0
        self._stopping = False
        self.status, self.control = status, control
        server_self = self

        class Handler(GuardedHandler):
            protocol_version = "HTTP/1.0"
            timeout = TIMEOUT_S

            def do_GET(self):
                if self.path.startswith("/stream.mjpg"):
                    return server_self._stream(self)
                if self.path.startswith("/snapshot.jpg"):
                    jpeg = server_self.wait_frame(0, 2.0)[1]
                    return self._reply(200 if jpeg else 503, "image/jpeg", jpeg or b"")
                if self.path.startswith("/status"):
                    return self._reply(200, "application/json", json.dumps(server_self.status()).encode())
                self._reply(404, "text/plain", b"not found")

            def do_POST(self):
                ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
                if ctype != "application/json":
                    return self._error(415, f"Content-Type must be application/json, got {ctype or 'none'!r}")
                length = self.headers.get("Content-Length", "")
                if not length.isdigit():
                    return self._error(411, "a Content-Length (bytes) is required")
                if int(length) > MAX_BODY_BYTES:
                    return self._error(413, f"the body must be at most {MAX_BODY_BYTES} bytes, got {length}")
                try:
                    raw = self.rfile.read(int(length))
                except TimeoutError:
                    return self._error(408, f"the body did not arrive within {TIMEOUT_S:.1f} s")
                try:
                    body = json.loads(raw)
                except ValueError as e:
                    return self._error(400, f"the body is not JSON ({e})")
                try:
                    out = server_self.control(urlsplit(self.path).path, body)
                except KeyError as e:
                    return self._error(404, e.args[0] if e.args else "not found")
                except (ValueError, TypeError) as e:
                    return self._error(400, str(e))
                self._reply(200, "application/json", json.dumps(out).encode())

            def refuse(self, code, why):
                self._error(code, why)

            def _error(self, code, why):
                self._reply(code, "application/json", json.dumps({"error": why}).encode())

            def _reply(self, code, ctype, data):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self._httpd = BoundedHTTPServer((host, port), Handler)
        address = self._httpd.server_address
        self.host, self.port = str(address[0]), int(address[1])  # an IPv4 server's (host, port)
        self._httpd.allowed_hosts = local_hosts(self.port, (f"{self.host}:{self.port}", *allowed_hosts))
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.1}, name="mjpeg", daemon=True
        )
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def publish(self, jpeg: bytes) -> None:
        with self._cond:
            self._jpeg = jpeg
            self._index += 1
            self._ring.append((self._index, jpeg))
            self._cond.notify_all()

    def wait_frame(self, after: int, timeout_s: float) -> tuple[int, bytes | None]:
        with self._cond:
            self._cond.wait_for(lambda: self._index > after or self._stopping, timeout_s)
            return self._index, self._jpeg

    def _stream(self, handler) -> None:
        handler.send_response(200)
        handler.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}")
        handler.send_header("Cache-Control", "no-cache")
        handler.end_headers()
        index = 0
        while not self._stopping:
            new, jpeg = self.wait_frame(index, 0.25)
            if new == index or jpeg is None:
                continue
            with self._cond:
                parts = [(i, j) for i, j in self._ring if i > index] if self.every_frame and index else [(new, jpeg)]
            index = parts[-1][0]
            try:
                for _, part in parts:
                    handler.wfile.write(
                        b"--"
                        + BOUNDARY
                        + b"\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(part)
                        + part
                        + b"\r\n"
                    )
                handler.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, OSError):
                return

    def close(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(2.0)
