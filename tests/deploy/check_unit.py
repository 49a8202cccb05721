#!/usr/bin/env python3
"""deploy_unit: deploy/rapid.service is a unit systemd accepts, and its command line starts the
daemon with deploy/rapid.json.

    python3 tests/deploy/check_unit.py RAPID_BIN

1. `systemd-analyze verify` on a copy of the unit whose ExecStart names RAPID_BIN instead of the
   install path /usr/local/bin/rapid (verify refuses an ExecStart that is not an executable).
   Only that path changes: what is verified is the file shipped, which keeps the real install
   path for `install -m 0644 deploy/rapid.service /etc/systemd/system/` (docs/deploy.md).
   verify reports an unknown directive, a bad value or an unknown section as a warning and still
   exits 0, so any output fails this test, as does a non-zero exit. It needs no running systemd
   (checked in a debootstrap chroot without /proc, and as nobody).
2. The unit's ExecStart, with RAPID_BIN, the repository's deploy/rapid.json and a temporary state
   directory for the install paths and `--listen 127.0.0.1:0` added (the command line overrides
   the config file's address), starts a daemon that answers /healthz and exits 0 on SIGTERM: the
   flags and the config file are ones the daemon takes.
3. LimitNOFILE covers the config's max_connections at 4 descriptors a connection (docs/deploy.md).
"""
from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
UNIT = os.path.join(REPO, "deploy", "rapid.service")
CONFIG = os.path.join(REPO, "deploy", "rapid.json")
INSTALLED_BIN = "/usr/local/bin/rapid"
INSTALLED_CONFIG = "/etc/rapid/rapid.json"
STATE_DIR = "/var/lib/rapid"
FDS_PER_CONNECTION = 4  # a socket and its own event loop's epoll, eventfd and timerfd (measured)
FDS_BASE = 64
SCALE = max(1.0, float(os.environ.get("RAPID_TIMEOUT_SCALE", "1") or 1))

failures: list = []


def fail(msg: str) -> None:
    failures.append(msg)
    print("FAIL: " + msg, file=sys.stderr)


def directives(text: str) -> dict:
    """[Service]-and-all directives: name -> list of values (comments and sections dropped)."""
    out: dict = {}
    for line in text.splitlines():
        line = line.strip()
        if not line or line[0] in "#;[":
            continue
        key, _, value = line.partition("=")
        out.setdefault(key.strip(), []).append(value.strip())
    return out


def exec_start(d: dict) -> list:
    starts = d.get("ExecStart", [])
    if len(starts) != 1:
        fail(f"the unit has {len(starts)} ExecStart= lines, want 1")
        return []
    argv = shlex.split(starts[0])
    if not argv or argv[0] != INSTALLED_BIN:
        fail(f"ExecStart runs {argv[:1]}, want {INSTALLED_BIN} (where docs/deploy.md installs it)")
        return []
    return argv


def verify(unit_text: str, binary: str, tmp: str) -> None:
    analyze = shutil.which("systemd-analyze")
    if not analyze:
        fail("systemd-analyze not found: apt-get install systemd (scripts/install_deps.sh --tests)")
        return
    copy = os.path.join(tmp, "rapid.service")
    with open(copy, "w") as f:
        f.write(re.sub(r"(?m)^ExecStart=" + re.escape(INSTALLED_BIN) + " ",
                       "ExecStart=" + binary + " ", unit_text))
    out = subprocess.run([analyze, "verify", copy], capture_output=True, text=True,
                         timeout=120 * SCALE)
    text = (out.stdout + out.stderr).strip()
    if out.returncode != 0 or text:
        fail(f"systemd-analyze verify {copy}: exit {out.returncode}\n{text}")
    else:
        print(f"ok: systemd-analyze verify (ExecStart={binary} ...): no complaint")


def start_daemon(argv: list, binary: str, tmp: str) -> None:
    state = os.path.join(tmp, "state")
    cmd = [binary]
    for a in argv[1:]:
        cmd.append({INSTALLED_CONFIG: CONFIG, STATE_DIR: state}.get(a, a))
    for path in (INSTALLED_CONFIG, STATE_DIR):
        if path not in argv:
            fail(f"ExecStart does not pass {path} (the unit's config file and StateDirectory)")
    cmd += ["--listen", "127.0.0.1:0"]
    out_path, err_path = os.path.join(tmp, "stdout"), os.path.join(tmp, "stderr")
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                env={k: v for k, v in os.environ.items() if k != "RAPID_TOKEN"})
    try:
        url = None
        deadline = time.monotonic() + 60 * SCALE
        while time.monotonic() < deadline and proc.poll() is None and url is None:
            with open(out_path) as f:
                m = re.search(r"listening on (http://\S+)", f.read())
            if m:
                url = m.group(1)
            else:
                time.sleep(0.05)
        if url is None:
            fail(f"{shlex.join(cmd)}: no 'listening on' line (exit {proc.poll()})\n"
                 + open(err_path).read()[-2000:])
            return
        with urllib.request.urlopen(url + "/healthz", timeout=20 * SCALE) as resp:
            health = json.loads(resp.read())
        if health.get("status") != "ok":
            fail(f"/healthz: {health}")
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(60 * SCALE)
        if code != 0:
            fail(f"{shlex.join(cmd)}: exit {code} after SIGTERM, want 0\n"
                 + open(err_path).read()[-2000:])
        else:
            print(f"ok: {shlex.join(cmd)} answered /healthz and exited 0 on SIGTERM")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def limits(d: dict) -> None:
    with open(CONFIG) as f:
        config = json.load(f)
    conns = config.get("limits", {}).get("max_connections", 512)  # the daemon's default
    nofile = d.get("LimitNOFILE", [""])[-1].split(":")[0]
    want = FDS_PER_CONNECTION * conns + FDS_BASE
    if not nofile.isdigit() or int(nofile) < want:
        fail(f"LimitNOFILE={nofile}: max_connections {conns} needs at least {want} "
             f"({FDS_PER_CONNECTION} a connection + {FDS_BASE})")
    else:
        print(f"ok: LimitNOFILE={nofile} >= {want} for max_connections {conns}")


def main() -> int:
    if len(sys.argv) != 2 or not os.access(sys.argv[1], os.X_OK):
        print("usage: check_unit.py RAPID_BIN (an executable rapid binary)", file=sys.stderr)
        return 2
    binary = os.path.abspath(sys.argv[1])
    with open(UNIT) as f:
        text = f.read()
    d = directives(text)
    tmp = tempfile.mkdtemp(prefix="rapid-deploy-")
    try:
        verify(text, binary, tmp)
        argv = exec_start(d)
        if argv:
            start_daemon(argv, binary, tmp)
        limits(d)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if failures:
        print(f"deploy_unit: {len(failures)} failure(s)", file=sys.stderr)
        return 1
    print("deploy_unit: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
