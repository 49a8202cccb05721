"""The WebSocket /api/v1/races/{id}/stream: the plan exchange (answers in order, errors by id)
and watch mode (replay from a seq, plan_served for plans of other clients over HTTP, sim_step and
sim_state during a simulation, race_deleted). Needs the websocket module (/usr/bin/python3 with
python3-websocket)."""
from __future__ import annotations

import json
import threading
import time
import unittest
from typing import Any, Dict, List

from checks import HAIRPIN_GRID, RaceInfo, drive, plan_problems, same, diff
from harness import DaemonTestCase, RapidClient, RapidError, have_websocket

AGENTS = [{"id": "a0", "model": "dubins", "v_max": 2.4, "initial_state": HAIRPIN_GRID[0]},
          {"id": "a1", "model": "dubins", "v_max": 2.5, "initial_state": HAIRPIN_GRID[1]}]
STATES = {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}


def sync(ws: Any) -> None:
    """Waits until the daemon has read everything sent on ``ws`` so far (a watch included): a
    request on the same connection, answered in order (an error answer here)."""
    try:
        ws.wait_answer(ws.send_plan({}, ego="nobody", id=987654))
    except RapidError:
        pass


@unittest.skipUnless(have_websocket(), "no websocket module (use /usr/bin/python3)")
class StreamTest(DaemonTestCase):

    def new_race(self, **kw: Any) -> str:
        return self.client.create_race(track="hairpin", agents=AGENTS, **kw)

    def test_plan_exchange_closed_loop(self):
        race_id = self.new_race()
        info = RaceInfo(self.client, race_id)
        with self.client.stream(race_id) as ws:
            out = drive(self.client, info, {k: list(v) for k, v in STATES.items()}, 30,
                        stream=ws, certify_every=10)
        bad = [p for _, _, p in out if p]
        self.assertFalse(bad, bad[:3])
        for req, ans, _ in out:
            self.assertEqual(ans["type"], "plan")
            self.assertIn("id", ans)
        # WebSocket plans are logged like HTTP ones.
        plans = [r for r in self.client.log(race_id) if r["kind"] == "plan"]
        self.assertEqual(len(plans), len(out))
        for rec, (_, ans, _) in zip(plans, out):
            body = {k: v for k, v in ans.items() if k not in ("type", "id")}
            self.assertTrue(same(rec["response"], body), diff(rec["response"], body))

    def test_pipelined_requests_answered_in_order_and_errors_by_id(self):
        race_id = self.new_race()
        with self.client.stream(race_id) as ws:
            ids = [ws.send_plan(STATES, ego="a0", stamp=0.0, id=7),
                   ws.send_plan({"a0": [2.5, 0.35, 1.0]}, id=8),
                   ws.send_plan(STATES, ego="a1", stamp=0.0, id=9),
                   ws.send_plan(STATES, ego="nobody", id=10)]
            got = [ws.recv(timeout=30) for _ in ids]
            self.assertEqual([m.get("id") for m in got], ids, got)
            self.assertEqual([m["type"] for m in got], ["plan", "error", "plan", "error"])
            self.assertEqual(got[0]["ego"], "a0")
            self.assertEqual(got[2]["ego"], "a1")
            self.assertEqual(got[1]["error"]["code"], "wrong_size")
            self.assertEqual(got[1]["error"]["field"], "states.a0")
            self.assertEqual(got[3]["error"]["code"], "unknown_agent")
            self.assertEqual(got[3]["error"]["field"], "ego")
            for m in (got[0], got[2]):
                info = RaceInfo(self.client, race_id)
                body = {k: v for k, v in m.items() if k not in ("type", "id")}
                self.assertFalse(plan_problems(body, STATES, body["ego"], info))
            # Still usable after errors.
            with self.assertRaises(RapidError) as ctx:
                ws.plan({"a0": [1e3, 0, 1, 0], "a1": HAIRPIN_GRID[1]})
            self.assertEqual(ctx.exception.code, "implausible_state")
            self.assertEqual(ws.plan(STATES)["ego"], "a0")

    def test_malformed_message_gets_an_error(self):
        race_id = self.new_race()
        with self.client.stream(race_id) as ws:
            ws.ws.send("this is not json")
            msg = ws.recv(timeout=10)
            self.assertEqual(msg["type"], "error", msg)
            self.assertEqual(msg["error"]["code"], "malformed_json", msg)
            ws.send({"type": "fly", "id": 3})
            msg = ws.recv(timeout=10)
            self.assertEqual(msg["type"], "error", msg)
            self.assertEqual(msg["error"]["code"], "invalid_argument", msg)
            # Still answers plans.
            self.assertEqual(ws.plan(STATES)["type"], "plan")

    def test_ill_typed_type_is_an_error_not_a_crash(self):
        # {"type": 5} used to throw out of the session's thread and abort the daemon (found by
        # fuzz_ws_messages; corpus regression-type-not-string.json). Watching needs no token.
        race_id = self.new_race()
        for bad in ({"type": 5, "id": 1}, {"type": ["plan"], "id": 2}, {"type": None, "id": 3},
                    {"type": {"t": "watch"}, "id": 4}):
            with self.client.stream(race_id) as ws:
                ws.send(bad)
                msg = ws.recv(timeout=10)
                self.assertEqual((msg["type"], msg["id"]), ("error", bad["id"]), msg)
                self.assertEqual(msg["error"]["code"], "invalid_argument", msg)
                self.assertEqual(ws.plan(STATES)["type"], "plan")
        self.assertEqual(self.client.health()["status"], "ok")

    def test_unknown_race_is_refused(self):
        with self.assertRaises(RapidError) as ctx:
            self.client.stream("r000000000000").close()
        self.assertEqual(ctx.exception.status, 404)

    def test_watch_sees_http_plans_replay_sim_and_delete(self):
        race_id = self.new_race(simulation={"max_steps": 30})
        # Two plans before the watcher: replayed from seq 0.
        early = [self.client.plan(race_id, STATES, ego=e, stamp=0.0) for e in ("a0", "a1")]
        seen: List[Dict[str, Any]] = []
        watching = threading.Event()
        errors: List[BaseException] = []

        def watcher() -> None:
            try:
                with self.client.stream(race_id, timeout=60) as ws:
                    it = ws.watch(from_seq=1, timeout=30)
                    watching.set()
                    for msg in it:
                        seen.append(msg)
                        if msg.get("type") == "race_deleted":
                            break
            except BaseException as exc:  # noqa: BLE001 - reported by the test thread
                errors.append(exc)
            finally:
                watching.set()

        t = threading.Thread(target=watcher)
        t.start()
        self.assertTrue(watching.wait(30))
        self.assertFalse(errors, errors)
        deadline = time.monotonic() + 5
        while len(seen) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        n0 = len(seen)
        replay = seen[:n0]
        self.assertEqual([m["type"] for m in replay], ["plan_served", "plan_served"], replay)
        for m, ans in zip(replay, early):
            self.assertIn("seq", m)
            self.assertIs(m.get("replay"), True, "replayed messages carry replay: true")
            self.assertTrue(same(m["response"], ans), diff(m["response"], ans))
        # A plan from another HTTP client.
        other = RapidClient(self.daemon.url)
        try:
            live = other.plan(race_id, STATES, ego="a0", stamp=0.5)
        finally:
            other.close()
        deadline = time.monotonic() + 20
        while len(seen) < n0 + 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        self.assertGreaterEqual(len(seen), n0 + 1, seen)
        self.assertEqual(seen[n0]["type"], "plan_served")
        self.assertTrue(same(seen[n0]["response"], live), diff(seen[n0]["response"], live))
        self.assertEqual(seen[n0]["request"]["stamp"], 0.5)
        self.assertNotIn("replay", seen[n0])
        if n0:
            self.assertGreater(seen[n0]["seq"], seen[n0 - 1]["seq"])
        # A simulation: sim_state changes and sim_step messages.
        self.client.start(race_id, realtime=False)
        self.client.wait_simulation(race_id, timeout=120)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and \
                not any(m.get("type") == "sim_state" and m.get("state") == "finished" for m in seen):
            time.sleep(0.05)
        steps = [m for m in seen if m["type"] == "sim_step"]
        states = [m for m in seen if m["type"] == "sim_state"]
        self.assertEqual(len(steps), 30, [m["type"] for m in seen])
        self.assertEqual([m["step"] for m in steps], list(range(steps[0]["step"], steps[0]["step"] + 30)))
        for m in steps:
            self.assertEqual(set(m["states"]), {"a0", "a1"})
        keys = {"seq", "step", "time", "states", "controls", "plans", "joint_plans", "status",
                "reason", "solve_ms", "iterations", "alpha", "next", "done"}
        for m in steps:
            self.assertFalse(keys - set(m), f"sim_step lacks {sorted(keys - set(m))}")
            self.assertFalse({"time", "states", "progress", "offtrack", "collisions", "finished"}
                             - set(m["next"]), sorted(m["next"]))
        for m in states:
            self.assertFalse({"seq", "state", "step", "time", "realtime"} - set(m), m)
        self.assertTrue(states, "no sim_state message")
        self.assertIn("running", [m.get("state") for m in states], states)
        self.assertEqual(states[-1].get("state"), "finished", states)
        seqs = [m["seq"] for m in seen if "seq" in m]
        self.assertEqual(seqs, sorted(seqs))
        # Deletion ends the watch.
        self.client.delete_race(race_id)
        t.join(30)
        self.assertFalse(t.is_alive(), "watch did not end after the race was deleted")
        self.assertEqual(seen[-1]["type"], "race_deleted", seen[-1])

    def test_watch_from_later_seq_and_ws_plans_of_another_connection(self):
        race_id = self.new_race()
        for k in range(4):
            self.client.plan(race_id, STATES, stamp=float(k))
        log = list(self.client.log(race_id))
        third = log[2]["seq"]
        with self.client.stream(race_id) as watcher, self.client.stream(race_id) as planner:
            got = []
            it = watcher.watch(from_seq=third, timeout=10)
            for _ in range(2):
                got.append(next(it))
            self.assertEqual([m["seq"] for m in got], [r["seq"] for r in log[2:]])
            self.assertEqual([m["request"]["stamp"] for m in got], [2.0, 3.0])
            ans = planner.plan(STATES, stamp=9.0)
            msg = next(it)
            self.assertEqual(msg["type"], "plan_served")
            self.assertEqual(msg["request"]["stamp"], 9.0)
            body = {k: v for k, v in ans.items() if k not in ("type", "id")}
            self.assertTrue(same(msg["response"], body), diff(msg["response"], body))

    def test_log_route_matches_watch_replay(self):
        race_id = self.new_race()
        for k in range(3):
            self.client.plan(race_id, STATES, stamp=float(k))
        log = list(self.client.log(race_id))
        self.assertEqual([r["kind"] for r in log], ["plan"] * 3)
        # ?from and ?limit
        self.assertEqual([r["seq"] for r in self.client.log(race_id, from_seq=log[1]["seq"])],
                         [r["seq"] for r in log[1:]])
        self.assertEqual([r["seq"] for r in self.client.log(race_id, limit=2)],
                         [r["seq"] for r in log[:2]])
        self.assertEqual(list(self.client.log(race_id, from_seq=log[-1]["seq"] + 1)), [])
        self.assertEqual([r["seq"] for r in self.client.log(race_id, from_seq=0)],
                         [r["seq"] for r in log])
        with self.client.stream(race_id) as ws:
            it = ws.watch(from_seq=log[0]["seq"], timeout=5)
            replay = [m for _, m in zip(range(3), it)]
        self.assertEqual(len(replay), 3, f"watch from {log[0]['seq']} replayed {len(replay)} of 3")
        for rec, msg in zip(log, replay):
            self.assertEqual(rec["seq"], msg["seq"])
            self.assertTrue(msg.get("replay"))
            self.assertTrue(same(rec["request"], msg["request"]), diff(rec["request"], msg["request"]))
            self.assertTrue(same(rec["response"], msg["response"]))
        # from 0 replays nothing: the next message is a live one.
        with self.client.stream(race_id) as ws:
            it = ws.watch(from_seq=0, timeout=3)
            sync(ws)
            self.client.plan(race_id, STATES, stamp=7.0)
            msg = next(it)
            self.assertNotIn("replay", msg)
            self.assertEqual(msg["request"]["stamp"], 7.0)

    def test_replay_longer_than_the_watch_queue(self):
        """A replay is not a slow consumer: 300 records (more than the 256-message queue) come
        out whole and in order, then live events."""
        race_id = self.client.create_race(track="hairpin", agents=[
            {"id": "a0", "model": "dubins", "planner": "reactive"}])
        n = 300
        for k in range(n):
            self.client.plan(race_id, {"a0": HAIRPIN_GRID[0]}, stamp=float(k))
        race = self.client.race(race_id)
        self.assertEqual(race["log_records"], n)
        with self.client.stream(race_id, timeout=60) as ws:
            it = ws.watch(from_seq=1, timeout=20)
            got = [m for _, m in zip(range(n), it)]
            self.assertEqual([m["type"] for m in got if m["type"] != "plan_served"], [],
                             [m for m in got if m["type"] != "plan_served"][:1])
            self.assertEqual([m["request"]["stamp"] for m in got], [float(k) for k in range(n)])
            self.assertTrue(all(m.get("replay") for m in got))
            self.client.plan(race_id, {"a0": HAIRPIN_GRID[0]}, stamp=1000.0)
            live = next(it)
            self.assertEqual((live["type"], live["request"]["stamp"]), ("plan_served", 1000.0))
            self.assertNotIn("replay", live)

    def test_watch_sees_sim_reset_and_replay_from_a_reset(self):
        race_id = self.new_race()
        self.client.step(race_id)
        with self.client.stream(race_id) as ws:
            it = ws.watch(from_seq=0, timeout=10)
            sync(ws)
            self.client.reset(race_id)
            got = []
            for m in it:
                got.append(m)
                if m["type"] == "sim_reset":
                    break
            self.assertEqual(got[-1]["type"], "sim_reset", got)
            self.assertIn("seq", got[-1])


if __name__ == "__main__":
    unittest.main()
