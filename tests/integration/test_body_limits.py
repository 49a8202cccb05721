"""Errors answered before the request has arrived (413, 408, 431) reach clients that send their
whole request before they read, as Python's urllib does: the daemon's lingering close (docs/api.md,
Limits) reads and drops what the client still sends, for at most limits.linger_ms and
limits.linger_bytes, before it closes. Without it, urllib reports "Connection reset by peer" or
"Broken pipe" instead of the answer.

Only the standard library (urllib, http.client, socket) and curl talk to the daemon here, so the
requests are what those clients send.
"""
from __future__ import annotations

import json
import os
import socket
import subprocess
import time
import unittest
import urllib.error
import urllib.request
from typing import Any, Dict, Iterator, Optional

from harness import TIMEOUT_SCALE, Daemon

MIB = 1 << 20
BODY_LIMIT = 1 * MIB  # limits.max_body_bytes (the default), asserted against /api/v1/info
# The request timeout these tests give the daemon (the 408), and the lingering close's time bound
# (well past the slow body's end, so only the client's close ends it there).
REQUEST_TIMEOUT_S = 1.0 * TIMEOUT_SCALE
LINGER_MS = int(5000 * TIMEOUT_SCALE)
# How long a test waits for the daemon to have closed a connection (not a bound the daemon is held
# to: the daemon's are linger_ms and request_timeout_ms; this only keeps a broken one from hanging).
PATIENCE_S = 60.0 * TIMEOUT_SCALE


def metric(daemon: Daemon, name: str) -> float:
    with urllib.request.urlopen(daemon.url + "/metrics", timeout=30) as resp:
        for line in resp.read().decode().splitlines():
            if line.startswith(name + " "):
                return float(line.split()[1])
    raise AssertionError(f"no metric {name} in /metrics")


class LingerAssertions(unittest.TestCase):
    """A daemon per class, started with the class's `config` (no Python client: the requests
    here are urllib's, http.client's and curl's own)."""
    daemon: Daemon
    config: Dict[str, Any] = {}

    @classmethod
    def setUpClass(cls) -> None:
        cls.daemon = Daemon(config=cls.config)
        try:
            cls.daemon.start()
        except BaseException:
            cls.daemon.close()
            raise

    @classmethod
    def tearDownClass(cls) -> None:
        cls.daemon.close()

    def assertUrllibError(self, req: urllib.request.Request, status: int, code: str,
                          timeout: float = 120) -> Dict[str, Any]:
        """urlopen(req) raises HTTPError with this status and a JSON error of this code (not a
        URLError or ConnectionResetError); the error's JSON."""
        try:
            with urllib.request.urlopen(req, timeout=timeout) as resp:
                self.fail(f"{resp.status} instead of {status}: {resp.read()[:300]!r}")
        except urllib.error.HTTPError as e:
            body = e.read()
            e.close()
            self.assertEqual(e.code, status, body[:300])
            self.assertIn("application/json", e.headers.get("Content-Type", ""))
            err = json.loads(body)["error"]
            self.assertEqual(err["code"], code, err)
            return err
        raise AssertionError("unreachable")

    def assertConnectionsBack(self, expected: int = 1) -> None:
        """The daemon is healthy and its open connections come back to `expected` (the /metrics
        request itself): every lingering connection was closed and left the connection count."""
        with urllib.request.urlopen(self.daemon.url + "/healthz", timeout=30) as resp:
            self.assertEqual(json.loads(resp.read())["status"], "ok")
        deadline = time.monotonic() + PATIENCE_S
        while True:
            open_now = metric(self.daemon, "rapid_connections")
            if open_now == expected or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        self.assertEqual(open_now, expected, "connections still open after the lingering close")


class LingeringCloseTest(LingerAssertions):
    config = {"limits": {"request_timeout_ms": int(REQUEST_TIMEOUT_S * 1000),
                         "linger_ms": LINGER_MS}}

    def setUp(self) -> None:
        with urllib.request.urlopen(self.daemon.url + "/api/v1/info", timeout=30) as resp:
            limits = json.loads(resp.read())["limits"]
        self.assertEqual(limits["max_body_bytes"], BODY_LIMIT)
        self.assertEqual(limits["linger_ms"], LINGER_MS)
        self.assertGreater(limits["linger_bytes"], 64 * MIB, "the 64 MiB bodies need more")

    def races(self) -> str:
        return self.daemon.url + "/api/v1/races"

    def test_413_urllib_64_mib(self):
        err = self.assertUrllibError(
            urllib.request.Request(self.races(), data=b"x" * (64 * MIB),
                                   headers={"Content-Type": "application/json"}),
            413, "body_too_large")
        self.assertIn(str(BODY_LIMIT), err["message"], "the message names the limit")
        self.assertConnectionsBack()

    def test_413_urllib_chunked_64_mib(self):
        # An iterable body without a length: urllib sends it chunked, and the daemon finds the
        # body too large only once 1 MiB of it has arrived.
        def chunks() -> Iterator[bytes]:
            for _ in range(64):
                yield b"x" * MIB

        err = self.assertUrllibError(
            urllib.request.Request(self.races(), data=chunks(),
                                   headers={"Content-Type": "application/json"}),
            413, "body_too_large")
        self.assertIn(str(BODY_LIMIT), err["message"])
        self.assertConnectionsBack()

    def test_413_curl_expect_100_continue(self):
        # curl asks `Expect: 100-continue` of large bodies: the daemon answers 413 before the body
        # (by its Content-Length), or, chunked, after 100 Continue and the first MiB.
        path = os.path.join(self.daemon.workdir, "big.bin")
        with open(path, "wb") as f:
            f.write(b"x" * (8 * MIB))
        for name, extra in (("Content-Length", []),
                            ("chunked", ["-H", "Transfer-Encoding: chunked"])):
            with self.subTest(name):
                out = subprocess.run(
                    ["curl", "-sS", "-o", "-", "-w", "\n%{http_code}", "--max-time", "120",
                     "-H", "Expect: 100-continue", "-H", "Content-Type: application/json",
                     *extra, "--data-binary", "@" + path, self.races()],
                    capture_output=True, text=True, timeout=180)
                self.assertEqual(out.returncode, 0, f"curl: {out.stderr}")
                text, _, code = out.stdout.rpartition("\n")
                self.assertEqual(code, "413", text[:300])
                self.assertEqual(json.loads(text)["error"]["code"], "body_too_large")
        self.assertConnectionsBack()

    def test_408_urllib_slow_body(self):
        # Headers, then a body whose pieces arrive too slowly: at 3x the request timeout the last
        # piece is sent; the daemon answered 408 at 1x and has been dropping what came since.
        pieces = 6
        size = 100

        def slow() -> Iterator[bytes]:
            for _ in range(pieces):
                yield b"x" * size
                time.sleep(REQUEST_TIMEOUT_S * 3 / pieces)

        req = urllib.request.Request(self.races(), data=slow(),
                                     headers={"Content-Type": "application/json",
                                              "Content-Length": str(pieces * size)})
        self.assertUrllibError(req, 408, "request_timeout", timeout=PATIENCE_S)
        self.assertConnectionsBack()

    def test_431_urllib_large_header(self):
        # Headers over 16 KiB, and a body behind them: both still arriving when the daemon answers.
        for name, data in (("GET", None), ("POST, 8 MiB body", b"x" * (8 * MIB))):
            with self.subTest(name):
                req = urllib.request.Request(self.daemon.url + "/healthz", data=data,
                                             headers={"X-Pad": "p" * (20 << 10)})
                self.assertUrllibError(req, 431, "header_too_large")
        self.assertConnectionsBack()

    def test_linger_ends_by_time(self):
        # A client that reads its 413 but neither sends nor closes: the daemon closes its end after
        # linger_ms (the connection leaves the count) while the client still holds its socket.
        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=PATIENCE_S) as s:
            s.sendall(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 67108864\r\n\r\n" + b"x" * 4096)
            got = b""
            while True:
                chunk = s.recv(65536)
                if not chunk:
                    break
                got += chunk
            self.assertTrue(got.startswith(b"HTTP/1.1 413"), got[:300])
            self.assertConnectionsBack()


class LingerByteBoundTest(LingerAssertions):
    """limits.linger_bytes ends the reading of a client that sends without end (here 1 MiB, and a
    time bound far away): the daemon closes, and the client's sending fails soon after."""

    config = {"limits": {"linger_bytes": MIB, "linger_ms": int(600000 * TIMEOUT_SCALE)}}

    def test_linger_ends_by_bytes(self):
        sent = 0
        failure: Optional[BaseException] = None
        piece = b"x" * (256 << 10)
        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=PATIENCE_S) as s:
            s.sendall(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 1073741824\r\n\r\n")
            try:
                while sent < 512 * MIB:
                    s.sendall(piece)
                    sent += len(piece)
            except (ConnectionResetError, BrokenPipeError) as e:
                failure = e
        self.assertIsNotNone(failure, f"the daemon read {sent} bytes and did not close")
        # What the daemon dropped (1 MiB) plus what the two sockets' buffers held.
        self.assertLess(sent, 64 * MIB, "the daemon read far past linger_bytes")
        self.assertConnectionsBack()


class LingerAtStopTest(unittest.TestCase):
    def test_sigterm_ends_a_linger(self):
        # A lingering connection whose time bound is far away does not hold up the daemon's stop.
        with Daemon(config={"limits": {"linger_ms": int(600000 * TIMEOUT_SCALE)}}) as daemon:
            with socket.create_connection(("127.0.0.1", daemon.port), timeout=PATIENCE_S) as s:
                s.sendall(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\n"
                          b"Content-Length: 67108864\r\n\r\n")
                got = b""
                while b"\r\n\r\n" not in got:
                    chunk = s.recv(65536)
                    self.assertTrue(chunk, got)
                    got += chunk
                self.assertTrue(got.startswith(b"HTTP/1.1 413"), got[:300])
                self.assertEqual(metric(daemon, "rapid_connections"), 2, "the lingering one and this")
                self.assertEqual(daemon.terminate(timeout=PATIENCE_S), 0, daemon.describe())


if __name__ == "__main__":
    unittest.main()
