"""A flood of HTTP clients on loopback, run as its own process (so its own work does not load the
process under test): ``python view_flood.py PORT SECONDS [SLOW] [HAMMERS]``, at nice 10
(``VIEW_FLOOD_NICE``).

SLOW connections each trickle a request's header a byte every ``TRICKLE_S`` s and never finish it
(reconnecting when the server drops them); HAMMERS clients fetch ``/``, ``/state.json`` and
``/frame.jpg`` back to back. It prints ``ready`` once the slow connections are open and the
flood's ``SECONDS`` start, and one JSON line at the end: how many connections it opened,
how many the server refused or dropped, and how many requests the hammers completed.
"""

from __future__ import annotations

import json
import os
import selectors
import socket
import sys
import threading
import time
import urllib.request

TRICKLE_S = 0.05
HEADER = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: slow-loris\r\nX-Pad: " + b"a" * 4000


def _hammer(url: str, until: float, done: list) -> None:
    paths = ["", "state.json", "frame.jpg"]
    k = 0
    while time.monotonic() < until:
        try:
            with urllib.request.urlopen(url + paths[k % 3], timeout=2.0) as r:
                r.read()
            done[0] += 1
        except OSError:
            done[1] += 1
            time.sleep(0.01)
        k += 1


def main(port: int, seconds: float, slow: int = 300, hammers: int = 2) -> dict:
    os.nice(int(os.environ.get("VIEW_FLOOD_NICE", "10")))  # a client, not the run's rival for the CPU
    url = f"http://127.0.0.1:{port}/"
    done = [0, 0]
    sel = selectors.DefaultSelector()
    conns: dict[socket.socket, int] = {}
    opened = dropped = 0

    def connect():
        nonlocal opened, dropped
        s = socket.socket()
        s.setblocking(False)
        s.connect_ex(("127.0.0.1", port))
        conns[s] = 0
        sel.register(s, selectors.EVENT_READ)
        opened += 1

    for _ in range(slow):
        connect()
    until = time.monotonic() + seconds
    threads = [threading.Thread(target=_hammer, args=(url, until, done), daemon=True) for _ in range(hammers)]
    for t in threads:
        t.start()
    print("ready", flush=True)
    while time.monotonic() < until:
        for key, _ in sel.select(0):
            s = key.fileobj
            try:
                data = s.recv(4096)
            except OSError:
                data = b""
            if not data:  # closed (or refused) by the server: come back
                sel.unregister(s)
                s.close()
                del conns[s]
                dropped += 1
                connect()
        for s in list(conns):
            k = conns[s]
            try:
                s.send(HEADER[k : k + 1])
                conns[s] = (k + 1) % len(HEADER)
            except BlockingIOError:
                pass
            except OSError:
                pass
        time.sleep(TRICKLE_S)
    for s in conns:
        s.close()
    for t in threads:
        t.join(3.0)
    return {"opened": opened, "dropped": dropped, "requests": done[0], "failed": done[1]}


if __name__ == "__main__":
    args = sys.argv[1:]
    print(json.dumps(main(int(args[0]), float(args[1]), *(int(a) for a in args[2:]))), flush=True)
