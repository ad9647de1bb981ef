"""The emulator's HTTP control endpoint (POST /fault, /place) accepts only well-formed JSON requests:
a web page cannot forge one (text/plain needs no CORS preflight), every field is checked, the body
is bounded, a slow or stalled client cannot hold the server, and a request naming another host
(DNS rebinding: a page from another name that resolves to 127.0.0.1) is refused."""

import json
import math
import socket
import time
import urllib.error
import urllib.request

import pytest


def _post(emu, path, body, ctype="application/json", timeout=3.0, host=None):
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    headers = {"Content-Type": ctype} | ({"Host": host} if host else {})
    req = urllib.request.Request(emu.server.url + path, data=data, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def test_valid_requests_are_applied(make_emulator):
    emu = make_emulator()
    assert _post(emu, "/fault", {"kind": "stall_reply", "duration_s": 0.5}) == (200, {"ok": True})
    assert _post(emu, "/place", {"positions": [[3.0, 4.0]]}) == (200, {"ok": True})
    assert _post(emu, "/fault", {"kind": "clear"}, "application/json; charset=utf-8")[0] == 200


def test_text_plain_is_refused(make_emulator):
    emu = make_emulator()
    code, out = _post(emu, "/fault", {"kind": "disconnect"}, ctype="text/plain")
    assert code == 415 and "application/json" in out["error"]
    assert not emu.status()["disconnected"]


@pytest.mark.parametrize(
    "path, body, why",
    [
        ("/place", {"positions": [[math.nan, 4.0]]}, "finite"),
        ("/place", {"positions": [[3.0, math.inf]]}, "finite"),
        ("/place", {"positions": [[-1.0, 4.0]]}, "on the surface"),
        ("/place", {"positions": [[3.0, 10.5]]}, "on the surface"),
        ("/place", {"positions": [[3.0, 4.0], [5.0, 5.0]]}, "1 ball"),
        ("/place", {"positions": "here"}, "positions"),
        ("/place", {}, "positions"),
        ("/fault", {"kind": "drop_bytes", "count": -5}, "count"),
        ("/fault", {"kind": "corrupt_bytes", "count": 2.5}, "count"),
        ("/fault", {"kind": "corrupt_bytes", "count": True}, "count"),
        ("/fault", {"kind": "stall_reply", "duration_s": -1.0}, "duration_s"),
        ("/fault", {"kind": "stall_reply", "duration_s": math.nan}, "duration_s"),
        ("/fault", {"kind": "hide_ball", "index": 3, "duration_s": 1.0}, "index"),
        ("/fault", {"kind": "hide_ball", "index": -1, "duration_s": 1.0}, "index"),
        ("/fault", {"kind": "melt"}, "unknown fault"),
        ("/fault", {"count": 3}, "kind"),
        ("/fault", {"kind": "clear", "colour": "red"}, "unknown field"),
        ("/fault", [1, 2], "JSON object"),
        ("/nowhere", {}, "unknown control path"),
    ],
)
def test_invalid_fields_are_refused(make_emulator, path, body, why):
    emu = make_emulator()
    before = emu.status()
    code, out = _post(emu, path, json.dumps(body, allow_nan=True).encode())
    assert code in (400, 404) and why in out["error"], out
    after = emu.status()
    assert after["ball_positions"] == before["ball_positions"] and not after["disconnected"]


def test_non_json_body_is_refused(make_emulator):
    emu = make_emulator()
    code, out = _post(emu, "/fault", b"{kind: clear")
    assert code == 400 and "JSON" in out["error"]


def test_large_body_is_refused_without_reading_it(make_emulator):
    emu = make_emulator()
    with socket.create_connection((emu.server.host, emu.server.port), timeout=3.0) as s:
        s.sendall(b"POST /fault HTTP/1.0\r\nContent-Type: application/json\r\nContent-Length: 1000000000\r\n\r\n")
        t = time.monotonic()
        reply = s.recv(4096)
        assert reply.startswith(b"HTTP/1.0 413") and time.monotonic() - t < 1.0, reply


def test_a_stalled_client_does_not_block_others_and_is_dropped(make_emulator):
    emu = make_emulator()
    slow = socket.create_connection((emu.server.host, emu.server.port), timeout=10.0)
    try:
        slow.sendall(b"POST /fault HTTP/1.0\r\nContent-Type: application/json\r\nContent-Length: 20\r\n\r\n{")
        t = time.monotonic()
        assert _post(emu, "/fault", {"kind": "clear"}, timeout=1.0)[0] == 200
        assert time.monotonic() - t < 1.0
        reply = slow.recv(4096)  # the server gives up on the body it never gets
        assert time.monotonic() - t < 5.0 and (reply == b"" or reply.startswith(b"HTTP/1.0 408")), reply
    finally:
        slow.close()


def _raw_get(host, port, path, host_header) -> bytes:
    with socket.create_connection((host, port), timeout=3.0) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host_header}\r\nConnection: close\r\n\r\n".encode())
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
            if b"\r\n\r\n" in reply and not path.startswith("/stream"):
                break
        return reply


@pytest.mark.parametrize("host", ["rebound.example.com:{port}", "rebound.example.com", "127.0.0.1:1", "evil:{port}"])
def test_a_request_naming_another_host_is_refused(make_emulator, host):
    emu = make_emulator()
    host = host.format(port=emu.server.port)
    code, out = _post(emu, "/fault", {"kind": "disconnect"}, host=host)
    assert code == 421 and "Host" in out["error"], out
    assert not emu.status()["disconnected"]
    code, out = _post(emu, "/place", {"positions": [[3.0, 4.0]]}, host=host)
    assert code == 421 and emu.status()["ball_positions"] != [[3.0, 4.0]]
    assert _raw_get(emu.server.host, emu.server.port, "/status", host).startswith(b"HTTP/1.0 421")


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST:{port}", "[::1]:{port}"])
def test_the_local_names_are_answered(make_emulator, host):
    emu = make_emulator()
    host = host.format(port=emu.server.port)
    assert _post(emu, "/fault", {"kind": "clear"}, host=host) == (200, {"ok": True})
    reply = _raw_get(emu.server.host, emu.server.port, "/status", host)
    assert reply.startswith(b"HTTP/1.0 200"), reply[:200]
