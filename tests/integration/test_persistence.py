"""State survives the daemon: kill -9 and restart on the same --state-dir keeps races, uploaded
tracks and every race's log up to the last answered plan; SIGTERM shuts down gracefully (exit 0)
with the state flushed."""
from __future__ import annotations

import json
import math
import os
import re
import threading
import time
import unittest
from typing import Any, Dict, List

from checks import HAIRPIN_GRID, RaceInfo, diff, drive, same
from harness import REPO, Daemon, RapidClient, RapidError, curl

KIDNEY = os.path.join(REPO, "tests", "data", "kidney.csv")
CHICANE = os.path.join(REPO, "tests", "data", "chicane_open.csv")


class PersistenceTest(unittest.TestCase):

    def setUp(self) -> None:
        self.daemon = Daemon()
        self.daemon.start()
        self.client = self.daemon.client()

    def tearDown(self) -> None:
        self.client.close()
        self.daemon.close()

    def _fail(self, msg: str) -> None:
        self.fail(msg + "\n" + self.daemon.describe())

    def _populate(self) -> Dict[str, Any]:
        """Uploads two tracks, creates races, plans on them; returns what was answered."""
        c = self.client
        c.upload_track_file(KIDNEY, "kidney_up")
        with open(CHICANE) as f:
            code, text, _ = curl(self.daemon, "POST", "/api/v1/tracks?name=chicane_up", f.read(),
                                 content_type="text/csv")
        self.assertEqual(code, 201, text)
        self.assertEqual(json.loads(text), {"name": "chicane_up"})
        tracks_before = {t["name"]: t for t in c.tracks()}
        kidney_before = c.track("kidney_up")
        race_a = c.create_race(track="hairpin", agents=[
            {"id": "ego", "model": "dubins", "v_max": 2.4, "initial_state": HAIRPIN_GRID[0]},
            {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive",
             "initial_state": HAIRPIN_GRID[1]}])
        race_b = c.create_race(track="kidney_up", agents=[
            {"id": "x", "model": "dubins"}, {"id": "y", "model": "dubins"}],
            planner={"horizon": 6})
        answered: Dict[str, List[Dict[str, Any]]] = {}
        for race_id in (race_a, race_b):
            info = RaceInfo(c, race_id)
            states = {}
            for k, i in enumerate(info.order):
                x0 = info.agents[i].get("initial_state")
                states[i] = list(x0) if x0 else info.track.grid(len(info.order))[k]
            out = drive(c, info, states, 12)
            answered[race_id] = [{"request": req, "response": ans} for req, ans, _ in out]
        return {"tracks": tracks_before, "kidney": kidney_before, "races": [race_a, race_b],
                "race_docs": {r: c.race(r) for r in (race_a, race_b)},
                "list": c.races(), "answered": answered}

    def _check_restored(self, before: Dict[str, Any]) -> None:
        c = self.daemon.client()
        try:
            tracks = {t["name"]: t for t in c.tracks()}
            for name in ("kidney_up", "chicane_up"):
                self.assertIn(name, tracks, f"uploaded track {name} lost: {sorted(tracks)}")
                self.assertTrue(same(tracks[name], before["tracks"][name]), diff(tracks[name], before["tracks"][name]))
            kidney = c.track("kidney_up")
            self.assertTrue(same(kidney, before["kidney"]), diff(kidney, before["kidney"]))
            ids = [r["race_id"] for r in c.races()]
            ids_before = [r["race_id"] for r in before["list"]]
            self.assertEqual(ids, ids_before, "race list (creation order) changed")
            for race_id in before["races"]:
                doc = c.race(race_id)
                self.assertTrue(same(doc["definition"], before["race_docs"][race_id]["definition"]),
                                diff(doc["definition"], before["race_docs"][race_id]["definition"]))
                log = list(c.log(race_id))
                plans = [r for r in log if r["kind"] == "plan"]
                answered = before["answered"][race_id]
                self.assertEqual(len(plans), len(answered),
                                 f"{race_id}: {len(plans)} plan records after restart, "
                                 f"{len(answered)} plans were answered")
                seqs = [r["seq"] for r in log]
                self.assertEqual(seqs, sorted(seqs))
                self.assertEqual(len(set(seqs)), len(seqs), "duplicate seqs")
                for k, (rec, ans) in enumerate(zip(plans, answered)):
                    self.assertTrue(same(rec["response"], ans["response"]),
                                    f"{race_id} plan #{k}: " + diff(rec["response"], ans["response"]))
                    for key in ("states", "ego", "stamp"):
                        self.assertTrue(same(rec["request"].get(key), ans["request"].get(key)),
                                        f"{race_id} plan #{k} request.{key}: "
                                        + diff(rec["request"].get(key), ans["request"].get(key)))
                # The race plans again after the restart (cold or warm, consistent either way).
                info = RaceInfo(c, race_id)
                last = answered[-1]["request"]["states"]
                out = drive(c, info, {k: list(v) for k, v in last.items()}, 2)
                problems = [p for _, _, p in out if p]
                self.assertFalse(problems, problems)
        finally:
            c.close()

    def test_kill9_restart_keeps_races_tracks_and_log(self):
        before = self._populate()
        log_before = {r: list(self.client.log(r)) for r in before["races"]}
        self.client.close()
        self.daemon.kill9()
        self.assertEqual(self.daemon.returncode, -9)
        self.daemon.start()
        self._check_restored(before)
        # The log read back is the log written, record for record.
        for race_id, records in log_before.items():
            after = list(self.daemon.client().log(race_id))[:len(records)]
            self.assertEqual([r["seq"] for r in after], [r["seq"] for r in records])
            for a, b in zip(after, records):
                self.assertTrue(same(a, b), diff(a, b))
        # Seqs go on after the restart: a new plan gets a larger seq.
        race_id = before["races"][0]
        self.client = self.daemon.client()
        last_seq = list(self.client.log(race_id))[-1]["seq"]
        self.client.plan(race_id, before["answered"][race_id][-1]["request"]["states"], ego="ego")
        new = list(self.client.log(race_id, from_seq=last_seq + 1))
        self.assertEqual(len(new), 1, new)
        self.assertGreater(new[0]["seq"], last_seq)

    def test_kill9_during_planning_keeps_answered_plans(self):
        """Plans keep being answered while the daemon is killed: every answered plan is in the
        log after the restart (at most the one in flight is missing)."""
        c = self.client
        race_id = c.create_race(track="hairpin", agents=[
            {"id": "ego", "model": "dubins", "initial_state": HAIRPIN_GRID[0]},
            {"id": "opp", "model": "dubins", "initial_state": HAIRPIN_GRID[1]}])
        info = RaceInfo(c, race_id)
        answered: List[Dict[str, Any]] = []
        stop = threading.Event()

        def loop() -> None:
            w = RapidClient(self.daemon.url, timeout=10)
            states = {"ego": list(HAIRPIN_GRID[0]), "opp": list(HAIRPIN_GRID[1])}
            k = 0
            try:
                while not stop.is_set():
                    ans = w.plan(race_id, states, ego="ego", stamp=k * 0.1)
                    answered.append(ans)
                    k += 1
                    states = {i: ans["plans"][i]["states"][1] for i in ("ego", "opp")}
            except (OSError, RapidError, ConnectionError, KeyError):
                pass
            finally:
                w.close()

        t = threading.Thread(target=loop)
        t.start()
        deadline = time.monotonic() + 30
        while len(answered) < 15 and time.monotonic() < deadline and t.is_alive():
            time.sleep(0.02)
        self.daemon.kill9()
        stop.set()
        t.join(30)
        self.assertGreaterEqual(len(answered), 15, "the planning loop did not get going")
        del info
        self.daemon.start()
        c2 = self.daemon.client()
        try:
            plans = [r for r in c2.log(race_id) if r["kind"] == "plan"]
        finally:
            c2.close()
        self.assertGreaterEqual(len(plans), len(answered),
                                f"answered {len(answered)} plans, the log kept {len(plans)}")
        self.assertLessEqual(len(plans), len(answered) + 1)
        for k, ans in enumerate(answered):
            self.assertTrue(same(plans[k]["response"], ans), f"plan #{k}: " + diff(plans[k]["response"], ans))

    def test_sigterm_graceful_exit_0_and_state_flushed(self):
        before = self._populate()
        self.client.close()
        code = self.daemon.terminate(timeout=20)
        self.assertEqual(code, 0, f"exit code after SIGTERM\n{self.daemon.describe()}")
        self.daemon.start()
        self._check_restored(before)

    def test_sigterm_while_simulating(self):
        c = self.client
        race_id = c.create_race(track="oval", agents=[{"id": "a", "model": "dubins"},
                                                      {"id": "b", "model": "dubins"}],
                                simulation={"max_steps": 20000})
        c.start(race_id, realtime=True)
        # An open keep-alive connection and a long log read must not hold the shutdown.
        c.health()
        time.sleep(0.5)
        t0 = time.monotonic()
        code = self.daemon.terminate(timeout=20)
        self.assertEqual(code, 0, self.daemon.describe())
        self.assertLess(time.monotonic() - t0, 15)
        self.daemon.start()
        c = self.client = self.daemon.client()
        self.assertIn(race_id, [r["race_id"] for r in c.races()])
        log = list(c.log(race_id))
        self.assertTrue(any(r["kind"] == "sim_step" for r in log), [r["kind"] for r in log][:10])
        sim = c.simulation(race_id)
        self.assertIn(sim["state"], ("idle", "running", "paused", "finished", "stopped"), sim)

    def test_a_second_daemon_on_the_same_state_dir_is_refused(self):
        race_id = self.client.create_race(track="hairpin", agents=[
            {"id": "a", "model": "dubins"}, {"id": "b", "model": "dubins"}])
        second = Daemon(state_dir=self.daemon.state_dir)
        try:
            with self.assertRaises(Exception):
                second.start(timeout=20)
            self.assertFalse(second.alive())
            self.assertNotEqual(second.returncode or second.proc.returncode, 0)
            with open(second.stderr_path, encoding="utf-8", errors="replace") as f:
                self.assertIn("in use by another process", f.read())
        finally:
            second.close()
        # The first one is untouched.
        self.assertEqual(self.client.race(race_id)["race_id"], race_id)

    def test_deleted_race_stays_deleted(self):
        c = self.client
        race_id = c.create_race(track="hairpin", agents=[{"id": "a", "model": "dubins"}])
        c.plan(race_id, {"a": HAIRPIN_GRID[0]})
        self.assertEqual(c.delete_race(race_id), {"deleted": race_id})
        with self.assertRaises(RapidError) as ctx:
            list(c.log(race_id))
        self.assertEqual(ctx.exception.status, 404)
        c.close()
        self.daemon.kill9()
        self.daemon.start()
        c = self.client = self.daemon.client()
        self.assertNotIn(race_id, [r["race_id"] for r in c.races()])
        with self.assertRaises(RapidError) as ctx:
            c.race(race_id)
        self.assertEqual(ctx.exception.status, 404)


class WorkerRestartTest(unittest.TestCase):
    """docs/api.md, How it runs: races solved with Ipopt live in solver worker processes (started
    with the first such race); a worker that dies is restarted and its races reopened (planners
    cold; a running simulation is lost and reported as idle). Races planned on the daemon's own
    threads (ipm) need no worker."""

    def test_killed_worker_is_restarted(self):
        with Daemon(args=["--workers", "2"]) as d:
            c = d.client()
            try:
                agents = [{"id": "a", "model": "dubins"}, {"id": "b", "model": "dubins"}]
                states = {"a": HAIRPIN_GRID[0], "b": HAIRPIN_GRID[1]}
                local = c.create_race(track="hairpin", agents=agents)
                c.plan(local, states)
                self.assertEqual(children(d.proc.pid), [], "an ipm race started a worker")
                races = [c.create_race(track="hairpin", agents=agents,
                                       planner={"solver": "ipopt"}) for _ in range(2)]
                for r in races:
                    c.plan(r, states)
                workers = children(d.proc.pid)
                self.assertEqual(len(workers), 2, f"worker processes: {workers}")
                os.kill(workers[0], 9)
                deadline = time.monotonic() + 30
                while time.monotonic() < deadline:
                    now = children(d.proc.pid)
                    if len(now) == 2 and workers[0] not in now:
                        break
                    time.sleep(0.1)
                self.assertNotIn(workers[0], children(d.proc.pid))
                self.assertEqual(len(children(d.proc.pid)), 2, "the worker was not restarted")
                # Every race plans again (a request racing the restart may fail once).
                plan_errors: List[str] = []
                for r in races:
                    for attempt in range(3):
                        try:
                            ans = c.plan(r, states)
                            break
                        except RapidError as exc:
                            plan_errors.append(f"{exc.status} {exc.code}: {exc.message} (POST /plan)")
                            time.sleep(0.5)
                    else:
                        self.fail(f"race {r} does not plan after its worker died\n{d.describe()}")
                    self.assertEqual(len(ans["plans"]["a"]["states"]), 6)
                self.assertEqual(c.plan(local, states)["solver"], "ipm")
                m = re.search(r"(?m)^rapid_worker_restarts_total(?:\{[^}]*\})? (\d+)", c.metrics())
                self.assertTrue(m and int(m.group(1)) >= 1, "rapid_worker_restarts_total")
                self.assertEqual(c.health()["workers"], 2)
                with self.subTest("plans after the worker was restarted: no 500"):
                    self.assertFalse([e for e in plan_errors if e.startswith("500")], plan_errors)
                # A running simulation on a worker that dies is lost and reported as idle.
                for r in races:
                    c.start(r, realtime=True)
                time.sleep(0.3)
                victim = children(d.proc.pid)[0]
                os.kill(victim, 9)
                deadline = time.monotonic() + 30
                sims: List[str] = []
                transient: List[str] = []
                while time.monotonic() < deadline:
                    try:
                        sims = [c.simulation(r)["state"] for r in races]
                    except RapidError as exc:
                        transient.append(f"{exc.status} {exc.code}: {exc.message} (GET /simulation)")
                        time.sleep(0.1)
                        continue
                    if "idle" in sims:
                        break
                    time.sleep(0.1)
                self.assertIn("idle", sims, "no simulation reported idle after its worker died")
                # A 503 "retry" during the restart is an answer a client can act on; a 500 is
                # documented as a bug.
                with self.subTest("no 500 from GET /simulation while the worker restarts"):
                    self.assertFalse([e for e in transient if e.startswith("500")], transient[:3])
                with self.subTest("errors during the restart are 503 retry answers"):
                    self.assertFalse([e for e in transient + plan_errors
                                      if not re.match(r"503 (overloaded|worker_restarted):", e)],
                                     transient + plan_errors)
                for r in races:
                    try:
                        c.stop(r)
                    except RapidError:
                        pass
            finally:
                c.close()


def children(pid: int) -> List[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid and fields[0] != "Z":
                    out.append(int(entry))
            except (OSError, IndexError, ValueError):
                pass
    return sorted(out)


if __name__ == "__main__":
    unittest.main()
