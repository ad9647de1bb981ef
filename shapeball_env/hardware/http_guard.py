"""What the loopback HTTP servers (the live view, the emulator's stream and control endpoint) accept.

``local_hosts(port, allowed)``: the ``Host`` header values a server on 127.0.0.1:``port`` answers:
``127.0.0.1:PORT``, ``localhost:PORT``, ``[::1]:PORT`` and the ``allowed`` extras (``name:port``, or
a bare ``name`` for this port). A page served from another name that resolves to 127.0.0.1 (DNS
rebinding) sends its own name as ``Host`` and gets 421 (``host_refusal``); a request without a
``Host`` header (HTTP/1.0 tools; browsers always send one) is answered.

``GuardedHandler``: a request handler that applies both (``server.allowed_hosts``; its
``refuse(code, why)`` answers, plain text unless a server overrides it).

``BoundedHTTPServer``: a threading server with at most ``max_connections`` connections at once (it
accepts no more until one ends: the rest wait in the kernel's backlog, costing no thread and no CPU)
and ``header_timeout_s`` (s) for a whole request header:
a client trickling header bytes is dropped when it runs out, however often it sends a byte.
"""

from __future__ import annotations

import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

HEADER_TIMEOUT_S = 2.0
MAX_CONNECTIONS = 32
ACCEPT_WAIT_S = 0.05  # s


def local_hosts(port: int, allowed=()) -> frozenset[str]:
    names = {f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"}
    for a in allowed:
        a = str(a).strip().lower()
        if not a:
            continue
        names.add(a if a.rsplit(":", 1)[-1].isdigit() and not a.endswith("]") else f"{a}:{port}")
    return frozenset(names)


def host_refusal(handler: BaseHTTPRequestHandler, hosts: frozenset[str]) -> str | None:
    """None when the request's Host header is one of ``hosts`` (or absent), else why not."""
    host = handler.headers.get("Host")
    if host is None or host.strip().lower() in hosts:
        return None
    return f"this server answers only Host {', '.join(sorted(hosts))}, not {host!r}"


class BoundedHTTPServer(ThreadingHTTPServer):
    daemon_threads = True

    allowed_hosts: frozenset[str] = frozenset()  # set once bound (local_hosts(port, ...))

    def __init__(
        self,
        address,
        handler,
        max_connections: int = MAX_CONNECTIONS,
        header_timeout_s: float = HEADER_TIMEOUT_S,
    ):
        self.max_connections, self.header_timeout_s = max_connections, header_timeout_s
        self._slots = threading.BoundedSemaphore(max_connections)
        self._reading: dict[socket.socket, float] = {}  # connections still reading a header: since (monotonic s)
        self._reading_lock = threading.Lock()
        super().__init__(address, handler)

    def get_request(self):
        """Accept only with a free slot (waiting ``ACCEPT_WAIT_S`` at most, so that serve_forever
        still drops late headers and can shut down)."""
        if not self._slots.acquire(timeout=ACCEPT_WAIT_S):
            raise OSError("all connection slots taken")
        try:
            request, client_address = super().get_request()
        except BaseException:
            self._slots.release()
            raise
        with self._reading_lock:
            self._reading[request] = time.monotonic()
        return request, client_address

    def process_request(self, request, client_address):
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._done(request)
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._done(request)

    def header_read(self, request) -> None:
        """The handler has the whole header: the header deadline no longer applies."""
        with self._reading_lock:
            self._reading.pop(request, None)

    def service_actions(self):
        """Drop connections whose header did not arrive in time (serve_forever calls this each poll)."""
        now = time.monotonic()
        with self._reading_lock:
            late = [s for s, t in self._reading.items() if now - t > self.header_timeout_s]
            for s in late:
                del self._reading[s]
        for s in late:
            try:
                s.shutdown(socket.SHUT_RDWR)  # the handler's blocked read returns; its thread ends
            except OSError:
                pass

    def _done(self, request):
        with self._reading_lock:
            self._reading.pop(request, None)
        self._slots.release()

    def handle_error(self, request, client_address):
        pass  # a client that went away mid-reply is not the server's error


class GuardedHandler(BaseHTTPRequestHandler):
    def parse_request(self) -> bool:
        if not super().parse_request():
            return False
        header_read = getattr(self.server, "header_read", None)
        if header_read is not None:
            header_read(self.connection)
        why = host_refusal(self, getattr(self.server, "allowed_hosts", frozenset()))
        if why is not None:
            self.close_connection = True
            self.refuse(421, why)
            return False
        return True

    def refuse(self, code: int, why: str) -> None:
        data = why.encode()
        self.send_response(code)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass
