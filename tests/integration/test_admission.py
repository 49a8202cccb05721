"""Admission control of plans with a deadline (docs/api.md, docs/load.md): with one solve slot
(--workers 1) kept busy by a slow race (a heavy plan: hundreds of light ones), a plan of a light race that
the daemon expects to answer only after its deadline is refused at once with 503 overloaded; one
admitted but not started by deadline + limits.deadline_margin_ms is answered 503 then; neither is
logged, and a dropped request's answer does not reach a later request. A plan without a
deadline, or sent to an idle daemon, is never refused. Both hosts of a race: the daemon's own
threads (ipm, AdmissionTest) and a solver worker process (Ipopt, WorkerAdmissionTest).

The slow race's plans take far longer than the light race's deadlines here on any machine, so no
assertion depends on how fast the machine is (nothing is timed; sleeps only order events)."""
from __future__ import annotations

import json
import math
import threading
import time
import unittest
from typing import Any, Dict, List

from checks import HAIRPIN_GRID
from harness import TIMEOUT_SCALE, DaemonTestCase, RapidClient, RapidError, Track


class AdmissionTest(DaemonTestCase):
    """Races planned on the daemon's own threads (ipm): one solve slot."""
    daemon_args = ("--workers", "1")
    solver = "ipm"
    # Heavy: ipm at 16 agents, horizon 50 (0.22-0.24 s a cold plan here, quiet, at 7c59f4f; 14
    # agents took 0.15 s once the solver got faster, which a light plan cut off 0.13-0.18 s after
    # the heavy one started no longer outlasted on a fresh machine); Ipopt at 10 agents,
    # horizon 50 (about a second). A light plan takes 1-2 ms with ipm, 5-10 with Ipopt: the
    # light deadlines (`deadline_ms`) are far above a light plan's time and far below a heavy
    # one's. Heavy plans queue behind each other (several seconds each when the machine is
    # loaded): the daemon's request timeout must not be what ends them.
    heavy_agents, heavy_horizon = 16, 50
    deadline_ms = 20
    config = {"limits": {"deadline_margin_ms": 0, "max_agents": 16,
                         "request_timeout_ms": int(120000 * TIMEOUT_SCALE)}}

    def setUp(self) -> None:
        n = self.heavy_agents
        agents = [{"id": f"h{k}", "model": "dubins"} for k in range(n)]
        self.heavy = self.client.create_race(
            track="oval", agents=agents,
            planner={"horizon": self.heavy_horizon, "solver": self.solver})
        grid = Track(self.client.track("oval")).grid(n, speed=2.0)
        self.heavy_states = {f"h{k}": grid[k] for k in range(n)}
        self.light = self.client.create_race(track="hairpin", agents=[
            {"id": "ego", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
            {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}],
            planner={"solver": self.solver})
        self.light_states = {"ego": HAIRPIN_GRID[0], "opp": HAIRPIN_GRID[1]}
        self.stamp = 0

    def tearDown(self) -> None:
        for race in (self.heavy, self.light):
            self.client.delete_race(race)

    def light_plan(self, deadline_ms: Any = None) -> Dict[str, Any]:
        # Deadlines relative to a light plan's time: longer in slow builds (TIMEOUT_SCALE).
        if deadline_ms is not None:
            deadline_ms *= TIMEOUT_SCALE
        self.stamp += 1
        return self.client.plan(self.light, self.light_states, stamp=float(self.stamp),
                                deadline_ms=deadline_ms)

    def heavy_in_background(self, n: int) -> List[threading.Thread]:
        """n heavy plans (no deadline), each from its own client, started in order."""
        out: List[Any] = []

        def one() -> None:
            c = RapidClient(self.daemon.url, timeout=120 * TIMEOUT_SCALE)
            try:
                out.append(c.plan(self.heavy, self.heavy_states)["status"])
            except BaseException as exc:  # reported by the caller
                out.append(exc)
            finally:
                c.close()

        threads = []
        for _ in range(n):
            t = threading.Thread(target=one)
            t.start()
            threads.append(t)
            time.sleep(0.05)  # in this order into the worker's queue
        self.heavy_results = out
        return threads

    def join(self, threads: List[threading.Thread]) -> None:
        for t in threads:
            t.join(300 * TIMEOUT_SCALE)
        bad = [r for r in self.heavy_results if not isinstance(r, str)]
        self.assertFalse(bad, bad)

    def light_log(self) -> List[Dict[str, Any]]:
        return [r for r in self.client.log(self.light) if r["kind"] == "plan"]

    def assert_overloaded(self, deadline_ms: float, words: str) -> RapidError:
        with self.assertRaises(RapidError) as cm:
            self.light_plan(deadline_ms)
        err = cm.exception
        self.assertEqual((err.status, err.code), (503, "overloaded"), err.body)
        self.assertIn(words, err.message)
        # A refusal says when to retry: the worker's queue (beyond the deadline) at its pace.
        self.assertIsNotNone(err.retry_after_ms, err.body)
        self.assertGreaterEqual(err.retry_after_ms, 1, err.body)
        return err

    def counter(self, name: str) -> float:
        """The sum of a counter's series in /metrics."""
        total = 0.0
        for line in self.client.metrics().splitlines():
            if line.startswith(name + " ") or line.startswith(name + "{"):
                total += float(line.rpartition(" ")[2])
        return total

    def test_refused_when_the_worker_would_answer_after_the_deadline(self):
        for _ in range(3):
            self.light_plan()  # warm: the light race's planner exists
        refused_before = self.counter('rapid_plan_errors_total{status="503",code="overloaded"}')
        threads = self.heavy_in_background(3)
        threads[0].join(300 * TIMEOUT_SCALE)  # one heavy plan answered: the worker's time per plan knows it
        # Two heavy plans are still ahead (one being solved): far beyond 50 ms. The wait to
        # retry is most of that (a heavy plan's time at least).
        err = self.assert_overloaded(self.deadline_ms, "would answer in")
        self.assertGreater(err.retry_after_ms, self.deadline_ms * TIMEOUT_SCALE, err.body)
        # Over HTTP it is also the Retry-After header, in whole seconds.
        self.stamp += 1
        status, headers, payload = self.client.request_raw(
            "POST", f"/api/v1/races/{self.light}/plan",
            json.dumps(self.client.plan_body(self.light_states, None, float(self.stamp), None,
                                             self.deadline_ms * TIMEOUT_SCALE)))
        self.assertEqual(status, 503, payload[:300])
        retry = json.loads(payload)["error"]["retry_after_ms"]
        self.assertEqual(headers.get("retry-after"), str(max(1, math.ceil(retry / 1000))), headers)
        self.assertEqual(
            self.counter('rapid_plan_errors_total{status="503",code="overloaded"}') -
            refused_before, 2, "each refusal is counted")
        self.join(threads)
        stamps = [r["request"]["stamp"] for r in self.light_log()]
        self.assertEqual(stamps, [1.0, 2.0, 3.0], "a refused plan is not logged")
        # The worker is idle again: a deadline is no reason to refuse.
        ans = self.light_plan(self.deadline_ms)
        self.assertEqual(ans["stamp"], 6.0)
        self.assertEqual([r["request"]["stamp"] for r in self.light_log()], [1.0, 2.0, 3.0, 6.0])

    def test_cut_off_when_not_started_by_the_deadline(self):
        # The worker's time per plan: light plans only (30 of them outweigh what earlier tests
        # left in the moving average).
        for _ in range(30):
            self.light_plan()
        skipped_before = self.counter("rapid_worker_skipped_plans_total")
        threads = self.heavy_in_background(1)
        time.sleep(0.05)  # the heavy plan is being solved (sent 0.05 s before this sleep)
        # Expected: two light plans' time, so admitted; but the heavy plan holds the slot far
        # longer: not started by its deadline (margin 0) -> 503 then.
        self.assert_overloaded(self.deadline_ms + 10, "not started")
        self.join(threads)
        # The worker reached it after the heavy plan, long past its start-by time: it skipped it
        # unsolved rather than spend a solve on an answer nobody waits for. The heavy answer can
        # reach us before the worker has taken the dropped request (a loaded fresh-machine run
        # read 0 here): wait for the count, then it must be exactly one.
        deadline = time.monotonic() + 30 * TIMEOUT_SCALE
        while (self.counter("rapid_worker_skipped_plans_total") == skipped_before and
               time.monotonic() < deadline):
            time.sleep(0.05)
        self.assertEqual(self.counter("rapid_worker_skipped_plans_total") - skipped_before, 1)
        # The worker answers (skips) the dropped request after the heavy one; the next request
        # gets its own answer, not that one.
        ans = self.light_plan()
        self.assertEqual(ans["stamp"], 32.0)
        log = self.light_log()
        self.assertEqual([r["request"]["stamp"] for r in log], [float(k) for k in range(1, 31)] +
                         [32.0], "the plan given up on is not logged")
        self.assertEqual(log[-1]["response"]["stamp"], 32.0)

    def test_no_deadline_is_never_refused(self):
        self.light_plan()
        threads = self.heavy_in_background(2)
        threads[0].join(300 * TIMEOUT_SCALE)
        ans = self.light_plan()  # waits behind the heavy plan: no deadline, no refusal
        self.assertIn("plans", ans)
        self.join(threads)
        self.assertEqual([r["request"]["stamp"] for r in self.light_log()], [1.0, 2.0])

    def test_margin_is_a_reported_limit(self):
        self.assertEqual(self.client.info()["limits"]["deadline_margin_ms"], 0)


class WorkerAdmissionTest(AdmissionTest):
    """Races solved with Ipopt, in the one solver worker process."""
    solver = "ipopt"
    heavy_agents, heavy_horizon = 10, 50
    deadline_ms = 50


if __name__ == "__main__":
    unittest.main()
