"""An MJPEG-over-HTTP server on 127.0.0.1 that ``cv2.VideoCapture`` opens like an IP camera.

GET /stream.mjpg: multipart/x-mixed-replace JPEG stream, one part per published frame;
GET /snapshot.jpg: the newest frame; GET /status: JSON from ``status()``; POST /fault, /place:
JSON bodies passed to ``control(path, body)`` (the emulator's fault injection and ball placement).
"""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Callable

BOUNDARY = b"shapeballframe"


class MjpegServer:
    def __init__(self, status: Callable[[], dict], control: Callable[[str, dict], dict], host: str = "127.0.0.1", port: int = 0):
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._index = 0
        self._stopping = False
        self.status, self.control = status, control
        server_self = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def log_message(self, *args):
                pass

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
                try:
                    body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
                    out = server_self.control(self.path, body)
                    self._reply(200, "application/json", json.dumps(out).encode())
                except (ValueError, KeyError, TypeError) as e:
                    self._reply(400, "application/json", json.dumps({"error": str(e)}).encode())

            def _reply(self, code, ctype, data):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self._httpd = ThreadingHTTPServer((host, port), Handler)
        self._httpd.daemon_threads = True
        self.host, self.port = self._httpd.server_address[:2]
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.1}, name="mjpeg", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def publish(self, jpeg: bytes) -> None:
        with self._cond:
            self._jpeg = jpeg
            self._index += 1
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
            index = new
            try:
                handler.wfile.write(b"--" + BOUNDARY + b"\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(jpeg) + jpeg + b"\r\n")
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
