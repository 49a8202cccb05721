"""A fleet: two daemons behind HAProxy with deploy/haproxy.cfg as shipped (issue 17, "Past one
machine"; docs/deploy.md, "A fleet of daemons").

What it shows, on loopback, through the balancer:

- a race is created with PUT /api/v1/races/{id} and every request of it goes to one daemon, the
  one CRC-32(id) mod 2 names (the X-Rapid-Daemon header says which answered); the other daemon
  does not hold it. POST /api/v1/races (the daemon's id) is refused with a 400 naming `id`; the
  race list, the metrics and track uploads are refused with a 501 (per daemon, not merged);
- PUT again with the same definition is 200, with another 409; a bad id is a 400 naming `id`;
- races plan in closed loops through the balancer; one daemon is killed (-9): from then on every
  request of its races is answered 503 with Retry-After and the daemon's error shape
  (daemon_unavailable), never a 404, while the other daemon's races keep planning, every request
  answered 200, before, during and after the outage;
- the killed daemon is started again on its state directory (same port, as systemd would): its
  races answer again through the balancer, with their definitions and every logged plan, and
  plan on (log seqs go on); PUT of one of them is still 200.

Skipped, with the reason, when haproxy is not installed (scripts/install_deps.sh --tests installs
it).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
import unittest
import zlib
from typing import Any, Dict, List, Optional, Tuple

from checks import HAIRPIN_GRID
from harness import (REPO, Daemon, DaemonError, RapidClient, RapidError, _die_with_parent,
                     free_port, have_websocket)

CONFIG = os.path.join(REPO, "deploy", "haproxy.cfg")
FLEET = 2  # daemons: the `mod(2)` and the backends rapid_0, rapid_1 of deploy/haproxy.cfg
AGENTS = [{"id": "a0", "model": "dubins", "v_max": 2.4},
          {"id": "a1", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]
DEFINITION = {"track": "hairpin", "agents": AGENTS}
STEPS = 12  # closed-loop plans per race before the kill, and again after the restart
# Closed-loop plans a race drives at most (the hairpin is open, 34 m: 90 steps at 2.5 m/s stay
# on it); past them daemon 0's races read themselves (GET) instead, still through the balancer.
MAX_PLANS = 90
DT = 0.1  # the planner's default dt [s]


def daemon_of(race_id: str) -> int:
    """Which daemon holds a race: what deploy/haproxy.cfg computes (crc32, mod 2)."""
    return zlib.crc32(race_id.encode()) % FLEET


def ids_on(k: int, n: int, prefix: str) -> List[str]:
    out: List[str] = []
    i = 0
    while len(out) < n:
        rid = f"{prefix}-{i}"
        if daemon_of(rid) == k:
            out.append(rid)
        i += 1
    return out


class Balancer:
    """haproxy -db -f deploy/haproxy.cfg, the addresses from the environment."""

    def __init__(self, daemons: List[Daemon]) -> None:
        self.port = free_port()
        self.workdir = tempfile.mkdtemp(prefix="rapid-fleet-")
        self.log_path = os.path.join(self.workdir, "haproxy.log")
        env = dict(os.environ)
        env["RAPID_FLEET_LISTEN"] = f"127.0.0.1:{self.port}"
        for k, d in enumerate(daemons):
            env[f"RAPID_DAEMON_{k}"] = f"127.0.0.1:{d.port}"
        log = open(self.log_path, "wb")
        try:
            self.proc = subprocess.Popen(["haproxy", "-db", "-f", CONFIG], stdout=log,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         env=env, preexec_fn=_die_with_parent)
        finally:
            log.close()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def log(self) -> str:
        try:
            with open(self.log_path, "rb") as f:
                return f.read().decode("utf-8", "replace")[-3000:]
        except OSError:
            return ""

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.workdir, ignore_errors=True)


def answer(client: RapidClient, method: str, path: str,
           body: Any = None) -> Tuple[int, Dict[str, str], Any]:
    data = json.dumps(body) if body is not None else None
    status, headers, payload = client.request_raw(method, path, data,
                                                  "application/json" if data else None)
    try:
        doc = json.loads(payload) if payload else None
    except ValueError:
        doc = payload[:300]
    return status, headers, doc


class Loop:
    """A race's closed loop through the balancer (hairpin grid; each agent's next state is its
    planned one): `step()` sends one plan and returns (status, headers, answer)."""

    def __init__(self, url: str, race_id: str) -> None:
        self.client = RapidClient(url, timeout=20)
        self.race_id = race_id
        self.states = {"a0": list(HAIRPIN_GRID[0]), "a1": list(HAIRPIN_GRID[1])}
        self.k = 0
        self.answered: List[float] = []  # the stamps of the plans answered 200

    def step(self) -> Tuple[int, Dict[str, str], Any]:
        stamp = round(self.k * DT, 9)
        body = {"states": self.states, "ego": "a0", "stamp": stamp}
        status, headers, doc = answer(self.client, "POST", f"/api/v1/races/{self.race_id}/plan",
                                      body)
        if status == 200:
            self.states = {i: list(doc["plans"][i]["states"][1]) if i in doc["plans"] else x
                           for i, x in self.states.items()}
            self.answered.append(stamp)
            self.k += 1
        return status, headers, doc


@unittest.skipUnless(shutil.which("haproxy"),
                     "haproxy is not installed (Debian: apt-get install haproxy; "
                     "scripts/install_deps.sh --tests installs it)")
class FleetTest(unittest.TestCase):
    def setUp(self) -> None:
        self.daemons = [Daemon(args=["--demo", "off"]) for _ in range(FLEET)]
        self.balancer: Optional[Balancer] = None
        try:
            for d in self.daemons:
                d.start()
            self.balancer = Balancer(self.daemons)
            self.client = RapidClient(self.balancer.url, timeout=20)
            self.wait_routed()
        except BaseException:
            self.tearDown()
            raise

    def tearDown(self) -> None:
        if getattr(self, "client", None) is not None:
            self.client.close()
        if self.balancer is not None:
            self.balancer.close()
        for d in self.daemons:
            d.close()

    def describe(self) -> str:
        out = "\n[haproxy log]\n" + (self.balancer.log() if self.balancer else "")
        for k, d in enumerate(self.daemons):
            out += f"\n[daemon {k}] " + d.describe()
        return out

    def wait_routed(self, timeout: float = 20.0) -> None:
        """Until the balancer reaches every daemon: a race id of each answers the daemon's 404
        (HAProxy's first health checks may run before a daemon listens)."""
        deadline = time.monotonic() + timeout
        pending = set(range(FLEET))
        while pending and time.monotonic() < deadline:
            if self.balancer.proc.poll() is not None:
                raise DaemonError(f"haproxy exited with {self.balancer.proc.returncode}"
                                  f"{self.describe()}")
            for k in list(pending):
                try:
                    status, headers, _ = answer(self.client, "GET",
                                                f"/api/v1/races/{ids_on(k, 1, 'probe')[0]}")
                except ConnectionError:
                    continue
                if status == 404 and headers.get("x-rapid-daemon") == f"daemon{k}":
                    pending.discard(k)
            time.sleep(0.05)
        if pending:
            raise DaemonError(f"the balancer does not reach daemons {sorted(pending)}"
                              f"{self.describe()}")

    def test_routing_outage_and_restart(self) -> None:
        t_start = time.monotonic()
        b = self.client
        on = {k: ids_on(k, 2, "arm") for k in range(FLEET)}
        # -- creation through the balancer: PUT, routed by the id -------------------------------
        for k, ids in on.items():
            for rid in ids:
                status, headers, doc = answer(b, "PUT", f"/api/v1/races/{rid}", DEFINITION)
                self.assertEqual(status, 201, f"PUT {rid}: {doc}{self.describe()}")
                self.assertEqual(doc, {"race_id": rid})
                self.assertEqual(headers.get("x-rapid-daemon"), f"daemon{k}", rid)
                holder = self.daemons[k].client()
                other = self.daemons[1 - k].client()
                self.assertEqual(holder.race(rid)["race_id"], rid)
                with self.assertRaises(RapidError) as ctx:
                    other.race(rid)
                self.assertEqual(ctx.exception.status, 404)
                holder.close()
                other.close()
        rid = on[0][0]
        status, _, doc = answer(b, "PUT", f"/api/v1/races/{rid}", DEFINITION)
        self.assertEqual((status, doc), (200, {"race_id": rid}), "the same definition again")
        other_def = {"track": "hairpin", "agents": [dict(AGENTS[0], v_max=2.0), AGENTS[1]]}
        status, _, doc = answer(b, "PUT", f"/api/v1/races/{rid}", other_def)
        self.assertEqual(status, 409, doc)
        self.assertEqual((doc["error"]["code"], doc["error"]["field"]), ("race_exists", "id"))
        for bad in ("no.dots", "x" * 65, "a%62"):
            status, _, doc = answer(b, "PUT", f"/api/v1/races/{bad}", DEFINITION)
            self.assertEqual(status, 400, f"{bad}: {doc}")
            self.assertEqual((doc["error"]["code"], doc["error"]["field"]), ("invalid_id", "id"),
                             bad)
        # -- what the balancer refuses ----------------------------------------------------------
        status, _, doc = answer(b, "POST", "/api/v1/races", DEFINITION)
        self.assertEqual(status, 400, doc)
        self.assertEqual((doc["error"]["code"], doc["error"]["field"]), ("race_id_required", "id"))
        for method, path in (("GET", "/api/v1/races"), ("GET", "/metrics"),
                             ("POST", "/api/v1/tracks?name=t")):
            status, _, doc = answer(b, method, path, {} if method == "POST" else None)
            self.assertEqual(status, 501, f"{method} {path}: {doc}")
            self.assertEqual(doc["error"]["code"], "not_in_fleet")
        # What every daemon answers alike goes to any of them.
        self.assertEqual(b.health()["status"], "ok")
        self.assertIn("hairpin", [t["name"] for t in b.tracks()])
        # -- closed loops through the balancer --------------------------------------------------
        loops = {rid: Loop(self.balancer.url, rid) for ids in on.values() for rid in ids}
        for loop in loops.values():
            self.addCleanup(loop.client.close)
        for _ in range(STEPS):
            for rid, loop in loops.items():
                status, headers, doc = loop.step()
                self.assertEqual(status, 200, f"{rid}: {doc}{self.describe()}")
                self.assertEqual(headers.get("x-rapid-daemon"), f"daemon{daemon_of(rid)}")
        if have_websocket():  # the stream through the balancer (HAProxy's tunnel)
            loop = loops[on[1][0]]
            ws_client = RapidClient(self.balancer.url, timeout=20)
            with ws_client.stream(loop.race_id) as ws:
                ans = ws.plan(loop.states, ego="a0", stamp=-1.0)
            ws_client.close()
            self.assertIn("a0", ans["plans"], ans)
            loop.answered.append(-1.0)  # logged like any plan
        # -- daemon 1 killed: its races 503, daemon 0's go on -----------------------------------
        survivors = [loops[r] for r in on[0]]
        victims = [loops[r] for r in on[1]]
        stop = threading.Event()
        survivor_errors: List[str] = []
        survivor_plans = [0]  # answers 200 (plans, then GETs) during the kill window

        def drive_survivors() -> None:
            while not stop.is_set():
                for loop in survivors:
                    if loop.k < MAX_PLANS:
                        status, _, doc = loop.step()
                    else:
                        status, _, doc = answer(loop.client, "GET",
                                                f"/api/v1/races/{loop.race_id}")
                    if status != 200:
                        survivor_errors.append(f"{loop.race_id}: {status} {doc}")
                    else:
                        survivor_plans[0] += 1
                time.sleep(0.01)

        thread = threading.Thread(target=drive_survivors, daemon=True)
        thread.start()
        try:
            logged = {loop.race_id: list(loop.answered) for loop in victims}
            self.daemons[1].kill9()
            outage: Dict[int, int] = {}
            t_kill = time.monotonic()
            # Every request of a victim while its daemon is down: 503, never 404.
            while time.monotonic() - t_kill < 3.0:
                for loop in victims:
                    for method, path, body in (
                            ("POST", f"/api/v1/races/{loop.race_id}/plan",
                             {"states": loop.states, "ego": "a0"}),
                            ("GET", f"/api/v1/races/{loop.race_id}", None),
                            ("PUT", f"/api/v1/races/{loop.race_id}", DEFINITION)):
                        status, headers, doc = answer(b, method, path, body)
                        outage[status] = outage.get(status, 0) + 1
                        self.assertEqual(status, 503, f"{method} {path} with its daemon down: "
                                                      f"{doc}{self.describe()}")
                        self.assertEqual(headers.get("retry-after"), "2")
                        self.assertEqual(headers.get("content-type"), "application/json")
                        self.assertEqual(set(doc["error"]), {"code", "message", "field",
                                                             "retry_after_ms"})
                        self.assertEqual(doc["error"]["code"], "daemon_unavailable")
                        self.assertEqual(doc["error"]["retry_after_ms"], 2000)
                time.sleep(0.05)
            plans_during = survivor_plans[0]
            # -- daemon 1 back on its state, same port -----------------------------------------
            t_restart = time.monotonic()
            self.daemons[1].start(port=self.daemons[1].port)
            back = None
            while time.monotonic() - t_restart < 15:
                status, _, doc = answer(b, "GET", f"/api/v1/races/{victims[0].race_id}")
                if status == 200:
                    back = time.monotonic() - t_restart
                    break
                self.assertEqual(status, 503, f"while daemon 1 comes back: {doc}")
                time.sleep(0.05)
            self.assertIsNotNone(back, f"daemon 1's races do not answer again{self.describe()}")
            time.sleep(0.2)
        finally:
            stop.set()
            thread.join(30)
        self.assertEqual(survivor_errors, [], f"daemon 0's races noticed{self.describe()}")
        self.assertGreater(plans_during, 0, "daemon 0's races planned during the outage")
        for loop in victims:
            race = b.race(loop.race_id)
            self.assertEqual(race["definition"]["agents"][0]["v_max"], 2.4)
            records = [r for r in b.log(loop.race_id) if r["kind"] == "plan"]
            self.assertEqual([r["request"]["stamp"] for r in records], logged[loop.race_id],
                             "every plan answered before the kill is in the log")
            last_seq = records[-1]["seq"]
            status, _, doc = answer(b, "PUT", f"/api/v1/races/{loop.race_id}", DEFINITION)
            self.assertEqual((status, doc), (200, {"race_id": loop.race_id}))
            for _ in range(STEPS):
                status, headers, doc = loop.step()
                self.assertEqual(status, 200, f"{loop.race_id} after the restart: {doc}")
                self.assertEqual(headers.get("x-rapid-daemon"), "daemon1")
            seqs = [r["seq"] for r in b.log(loop.race_id, from_seq=last_seq + 1)
                    if r["kind"] == "plan"]
            self.assertEqual(seqs, list(range(last_seq + 1, last_seq + 1 + STEPS)))
        print(f"\n  fleet: {sum(outage.values())} requests of daemon 1's races during its outage, "
              f"answered {outage}; daemon 0 served {plans_during} plans meanwhile, all 200; "
              f"daemon 1's races answered again {back:.2f} s after its restart began; "
              f"test {time.monotonic() - t_start:.1f} s", flush=True)


@unittest.skipUnless(shutil.which("haproxy"),
                     "haproxy is not installed (Debian: apt-get install haproxy; "
                     "scripts/install_deps.sh --tests installs it)")
class FleetConfigTest(unittest.TestCase):
    """`haproxy -c` on the file alone (as the test runs it) and after Debian's own haproxy.cfg (as
    docs/deploy.md installs it: EXTRAOPTS adds a second -f), from another directory: the error
    files are found beside the config, not in the current directory."""

    def test_config_checks(self) -> None:
        runs = [["haproxy", "-c", "-f", CONFIG]]
        debian = "/etc/haproxy/haproxy.cfg"
        if os.path.exists(debian):
            runs.append(["haproxy", "-c", "-f", debian, "-f", CONFIG])
        for cmd in runs:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=30, cwd="/")
            self.assertEqual(out.returncode, 0, f"{' '.join(cmd)}:\n{out.stdout}{out.stderr}")
            self.assertNotIn("ALERT", out.stdout + out.stderr)


if __name__ == "__main__":
    unittest.main()
