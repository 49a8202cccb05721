"""Starts the real `rapid serve` binary for the integration tests, as a user would.

The binary: $RAPID_BIN, else the first of build/release, build/dev, build-lead (under the
repository root) whose `rapid serve --help` works. Each Daemon gets a free loopback port and a
fresh temporary --state-dir (or a given one, to restart on the same state), and writes the
daemon's stderr to a file whose tail goes into failure messages.
"""
from __future__ import annotations

import atexit
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import unittest
import urllib.error
import urllib.request
from typing import Any, Dict, List, Optional, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))

# The installed client package: run.sh installs clients/python into its venv and runs the tests
# with that venv's python.
try:
    from rapid_client import RapidClient, RapidError, Track  # noqa: F401
except ImportError as exc:
    raise ImportError("the integration tests need the installed Python client: run "
                      "tests/integration/run.sh (it installs clients/python into a venv), or "
                      "pip install ./clients/python into the python running them") from exc

CANDIDATES = [
    "build/release/apps/rapid/rapid",
    "build/dev/apps/rapid/rapid",
    "build-lead/apps/rapid/rapid",
    "build-py/apps/rapid/rapid",
]

_binary_cache: Dict[str, Optional[str]] = {}

# RAPID_TIMEOUT_SCALE (default 1): how many times longer timing-sensitive tests allow for the
# daemon's timeouts, for slow builds (scripts/test_asan.sh sets it for ASan + UBSan).
TIMEOUT_SCALE = max(1.0, float(os.environ.get("RAPID_TIMEOUT_SCALE", "1") or 1))


def _has_serve(path: str) -> bool:
    try:
        out = subprocess.run([path, "serve", "--help"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    text = out.stdout + out.stderr
    return out.returncode == 0 and "--listen" in text


def find_binary() -> Optional[str]:
    """The daemon binary, or None when none with a `serve` subcommand exists."""
    if "bin" in _binary_cache:
        return _binary_cache["bin"]
    env = os.environ.get("RAPID_BIN")
    found: Optional[str] = None
    if env:
        found = env if os.path.exists(env) else None
    else:
        for rel in CANDIDATES:
            path = os.path.join(REPO, rel)
            if os.path.exists(path) and _has_serve(path):
                found = path
                break
    _binary_cache["bin"] = found
    return found


def serve_help() -> str:
    """`rapid serve --help` of the binary under test ("" if none)."""
    path = find_binary()
    if not path:
        return ""
    out = subprocess.run([path, "serve", "--help"], capture_output=True, text=True, timeout=20)
    return out.stdout + out.stderr


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DaemonError(RuntimeError):
    pass


_started: "List[Daemon]" = []


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the test process dies (Linux prctl), so a killed
    test run leaves no daemon behind."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@atexit.register
def _stop_all() -> None:
    for d in list(_started):
        if d.proc is not None and d.proc.poll() is None:
            d.proc.kill()
            d.proc.wait()


class Daemon:
    """One `rapid serve` process on 127.0.0.1:PORT with --state-dir DIR.

    ``config``: a dict written to DIR/../config.json and passed as ``--config``; ``args``: extra
    command-line arguments. ``restart()`` starts again on the same state dir (a new port unless
    ``same_port``)."""

    def __init__(self, state_dir: Optional[str] = None, config: Optional[Dict[str, Any]] = None,
                 args: Sequence[str] = (), binary: Optional[str] = None,
                 env: Optional[Dict[str, str]] = None) -> None:
        self.binary = binary or find_binary()
        if not self.binary:
            raise unittest.SkipTest("no rapid binary with `serve` (set RAPID_BIN)")
        self.workdir = tempfile.mkdtemp(prefix="rapid-it-")
        self.state_dir = state_dir or os.path.join(self.workdir, "state")
        self.config = config
        self.args = list(args)
        self.env = dict(os.environ)
        self.env.pop("RAPID_TOKEN", None)
        self.env.update(env or {})
        self.port = 0
        self.proc: Optional[subprocess.Popen] = None
        self.stderr_path = ""
        self.stdout_path = ""
        self.runs = 0
        self.returncode: Optional[int] = None

    # -- lifecycle ------------------------------------------------------------------------------

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def command(self) -> List[str]:
        cmd = [self.binary, "serve", "--listen", f"127.0.0.1:{self.port}",
               "--state-dir", self.state_dir]
        if self.config is not None:
            path = os.path.join(self.workdir, "config.json")
            with open(path, "w") as f:
                json.dump(self.config, f)
            cmd += ["--config", path]
        return cmd + self.args

    def start(self, timeout: float = 30.0, port: Optional[int] = None) -> "Daemon":
        self.port = port or free_port()
        self.runs += 1
        self.stderr_path = os.path.join(self.workdir, f"stderr.{self.runs}.log")
        self.stdout_path = os.path.join(self.workdir, f"stdout.{self.runs}.log")
        err = open(self.stderr_path, "wb")
        out = open(self.stdout_path, "wb")
        try:
            self.proc = subprocess.Popen(self.command(), stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, env=self.env,
                                         preexec_fn=_die_with_parent)
        finally:
            err.close()
            out.close()
        self.returncode = None
        if self not in _started:
            _started.append(self)
        self.wait_healthy(timeout)
        return self

    def wait_healthy(self, timeout: float = 30.0) -> Dict[str, Any]:
        deadline = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < deadline:
            if self.proc is not None and self.proc.poll() is not None:
                raise DaemonError(f"daemon exited with {self.proc.returncode} before /healthz "
                                  f"answered\n{self.describe()}")
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=2) as resp:
                    body = json.loads(resp.read())
                    if resp.status == 200 and body.get("status") == "ok":
                        return body
                    last = body
            except (OSError, ValueError) as exc:
                last = exc
            time.sleep(0.05)
        raise DaemonError(f"/healthz not ok after {timeout} s (last: {last!r})\n{self.describe()}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def terminate(self, timeout: float = 20.0) -> int:
        """SIGTERM and wait: the exit code (DaemonError if it does not exit in time)."""
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise DaemonError(f"daemon did not exit {timeout} s after SIGTERM\n"
                                  f"{self.describe()}")
        self.returncode = self.proc.returncode
        return self.returncode

    def kill9(self) -> None:
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()
        self.returncode = self.proc.returncode

    def restart(self, timeout: float = 30.0, same_port: bool = False) -> "Daemon":
        if self.alive():
            self.terminate()
        return self.start(timeout, self.port if same_port else None)

    def close(self) -> None:
        """Stops the daemon (SIGTERM, then kill) and removes the temporary directory."""
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.terminate(10)
            except DaemonError:
                pass
        shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> "Daemon":
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- diagnostics ----------------------------------------------------------------------------

    def stderr_tail(self, lines: int = 40) -> str:
        try:
            with open(self.stderr_path, "rb") as f:
                text = f.read().decode("utf-8", "replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def describe(self) -> str:
        code = self.proc.poll() if self.proc else None
        return (f"[daemon {' '.join(self.command()) if self.binary else '?'}; exit {code}; "
                f"stderr tail ({self.stderr_path}):]\n{self.stderr_tail()}")

    def client(self, **kwargs: Any) -> RapidClient:
        return RapidClient(self.url, **kwargs)


def curl(daemon: Daemon, method: str, path: str, body: Optional[str] = None,
         content_type: str = "application/json", headers: Sequence[str] = (),
         data_file: Optional[str] = None) -> "tuple[int, str, Dict[str, str]]":
    """curl -X METHOD URL: (status, body text, lower-case response headers)."""
    hdr_file = os.path.join(daemon.workdir, "curl-headers.txt")
    cmd = ["curl", "-sS", "-X", method, "-o", "-", "-D", hdr_file, "-w", "\n%{http_code}",
           "--max-time", "60", daemon.url + path]
    for h in headers:
        cmd += ["-H", h]
    if body is not None or data_file is not None:
        cmd += ["-H", f"Content-Type: {content_type}"]
        cmd += ["--data-binary", "@" + data_file if data_file else body]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    text, _, code = out.stdout.rpartition("\n")
    # A daemon that answers before reading a whole (too large) body and closes makes curl report
    # a send error after the answer: the answer counts.
    if out.returncode != 0 and (not code.strip().isdigit() or int(code) == 0):
        raise DaemonError(f"curl failed ({out.returncode}): {out.stderr}\n{daemon.describe()}")
    resp_headers: Dict[str, str] = {}
    try:
        with open(hdr_file) as f:
            for line in f:
                if ":" in line:
                    k, _, v = line.partition(":")
                    resp_headers[k.strip().lower()] = v.strip()
    except OSError:
        pass
    return int(code), text, resp_headers


def have_websocket() -> bool:
    try:
        import websocket  # type: ignore
    except ImportError:
        return False
    return hasattr(websocket, "create_connection")


class DaemonTestCase(unittest.TestCase):
    """A daemon shared by the tests of one class (started in setUpClass); its stderr tail is
    added to failure messages."""

    daemon: Daemon
    client: RapidClient
    config: Optional[Dict[str, Any]] = None
    daemon_args: Sequence[str] = ()

    @classmethod
    def setUpClass(cls) -> None:
        cls.daemon = Daemon(config=cls.config, args=cls.daemon_args)
        try:
            cls.daemon.start()
        except BaseException:
            cls.daemon.close()
            raise
        cls.client = cls.daemon.client()

    @classmethod
    def tearDownClass(cls) -> None:
        cls.client.close()
        cls.daemon.close()

    def run(self, result: Any = None) -> Any:
        self._daemon_for_messages = getattr(type(self), "daemon", None)
        return super().run(result)

    def _formatMessage(self, msg: Optional[str], standardMsg: str) -> str:  # noqa: N802
        text = super()._formatMessage(msg, standardMsg)
        d = getattr(self, "_daemon_for_messages", None)
        if d is not None and d.stderr_path:
            text += "\n" + d.describe()
        return text
