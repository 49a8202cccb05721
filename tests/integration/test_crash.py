"""kill -9 under load, then a restart on the same --state-dir (issue 15: crash safety without
process isolation; deploy/rapid.service restarts the daemon this way, docs/deploy.md).

What it guarantees, through the public API only (so it holds whether the daemon plans in worker
processes or in its own threads):

- every race created before the kill is listed after the restart, in creation order, with the
  same definition (defaults filled in);
- every plan answered 200 before the kill is in its race's log, in the order it was answered,
  with the request that was sent (stamp, ego, states) and the response that was received;
  beyond them a log holds at most one more plan record, the request that was in flight on that
  race when the daemon died (logged, never answered), and nothing else;
- no log record is torn: every line of every log is a whole JSON record with its seq, seqs
  strictly increasing, every plan record carrying its request and a whole response;
- every race plans again at once: right after /healthz answers, each race's first plan is
  answered 200 on the first try (no retry, no 503), a valid plan for the sent snapshot, from a
  cold planner: it equals, timings aside, the first plan of a new race with the same definition
  on the same snapshot (planners are deterministic; a warm start would give another iterate);
  and its log record's seq follows the recorded ones.

Load: one client thread per race, each a closed loop as fast as the daemon answers (the next
snapshot is the plan's first step for every agent, RAPID egos plan them all; MAX_STEPS at most,
then it idles), on three two-agent
races (hairpin, oval, narrow; RAPID against reactive MPC, RAPID and SE-IBR) and a five-agent race
on the oval; the kill comes once every race has had MIN_ANSWERED plans answered, with requests in
flight. "At once" is a property (the first request after /healthz is served), not a wall-time
bound: the client's timeout (scaled by RAPID_TIMEOUT_SCALE) only keeps a hung daemon from hanging
the test. The times measured are printed.
"""
from __future__ import annotations

import json
import sys
import threading
import time
import traceback
import unittest
from typing import Any, Dict, List, Optional

from checks import RaceInfo, diff, f, plan_problems, same
from harness import TIMEOUT_SCALE, Daemon, RapidClient, RapidError

MIN_ANSWERED = 30  # plans answered on every race before the kill
# Closed-loop steps a race drives at most, then its thread idles (the hairpin and the narrow
# track are open, 34 m: 100 steps at 2.5 m/s stay on them). Never back to the grid: after a
# snapshot that jumps 14 m back, ipm's warm-started RAPID planner answered `infeasible`
# (fallback_shifted, the ego's plan only) where Ipopt, and ipm without a warm start, solve; not
# what this test is about.
MAX_STEPS = 100
CLIENT_TIMEOUT = 30.0 * TIMEOUT_SCALE  # [s] per request: a hung daemon fails, it does not hang
LOG_KINDS = {"plan", "sim_step", "sim_state", "sim_reset"}

RACES = [
    {"track": "hairpin", "agents": [
        {"id": "ego", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
        {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]},
    {"track": "oval", "planner": {"horizon": 8}, "agents": [
        {"id": "a", "model": "dubins", "v_max": 2.5, "planner": "rapid"},
        {"id": "b", "model": "dubins", "v_max": 2.4, "planner": "rapid"}]},
    {"track": "narrow", "agents": [
        {"id": "ego", "model": "dubins", "v_max": 2.3, "planner": "rapid"},
        {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "seibr"}]},
    {"track": "oval", "agents": [
        {"id": f"car{k}", "model": "dubins", "v_max": 2.5 - 0.05 * k,
         "planner": "rapid" if k == 0 else "reactive"} for k in range(5)]},
]


class Loop:
    """One race's closed loop in its own thread, with its own client (keep-alive connection)."""

    def __init__(self, url: str, info: RaceInfo) -> None:
        self.url = url
        self.info = info
        self.ego = info.order[0]
        self.grid = {i: info.track.grid(len(info.order))[k] for k, i in enumerate(info.order)}
        self.answered: List[Dict[str, Any]] = []  # {"request", "response"} in answer order
        self.in_flight: Optional[Dict[str, Any]] = None  # the request sent and not answered
        self.error: Optional[str] = None  # an error answer or exception (a failure)
        self.ended_by = ""
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        c = RapidClient(self.url, timeout=CLIENT_TIMEOUT)
        states = {i: list(x) for i, x in self.grid.items()}
        k = 0
        try:
            while not self.stop.is_set():
                if k >= MAX_STEPS:
                    self.stop.wait(0.05)
                    continue
                # Stamps are unique within a race: they identify a plan in the log.
                body = RapidClient.plan_body(states, ego=self.ego, stamp=round(k * self.info.dt, 9))
                self.in_flight = body
                try:
                    ans = c.plan(self.info.race_id, body["states"], ego=self.ego,
                                 stamp=body["stamp"])
                except RapidError as exc:
                    self.error = f"{exc.status} {exc.code}: {exc.message} (stamp {body['stamp']})"
                    return
                self.answered.append({"request": body, "response": ans})
                self.in_flight = None
                # The plan's first step for every agent it planned (a fallback of a RAPID ego
                # carries the ego's plan only); the others keep their speed and heading.
                dt = self.info.dt
                states = {i: list(ans["plans"][i]["states"][1]) if i in ans["plans"]
                          else f("dubins", x, [0.0, 0.0], dt) for i, x in states.items()}
                k += 1
        except (ConnectionError, OSError) as exc:  # the daemon was killed
            self.ended_by = type(exc).__name__
        except BaseException:  # a bug of the test or a malformed answer: reported by the test
            self.error = traceback.format_exc()
        finally:
            c.close()


def read_log(client: RapidClient, race_id: str) -> "tuple[List[Dict[str, Any]], List[str]]":
    """The race's log, line by line, strictly: (records, problems)."""
    status, _, payload = client.request_raw("GET", f"/api/v1/races/{race_id}/log")
    if status != 200:
        return [], [f"GET log: {status} {payload[:300]!r}"]
    records: List[Dict[str, Any]] = []
    problems: List[str] = []
    lines = payload.decode("utf-8", errors="replace").split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    else:
        problems.append(f"the log does not end with a newline: {lines[-1][-200:]!r}")
    for n, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except ValueError as exc:
            problems.append(f"line {n} is not JSON ({exc}): {line[:200]!r}...{line[-100:]!r}")
            continue
        if not isinstance(rec, dict) or not isinstance(rec.get("seq"), int) \
                or rec.get("kind") not in LOG_KINDS:
            problems.append(f"line {n}: not a log record: {line[:200]!r}")
            continue
        if rec["kind"] == "plan":
            req, resp = rec.get("request"), rec.get("response")
            if not isinstance(req, dict) or not isinstance(req.get("states"), dict):
                problems.append(f"line {n} (seq {rec['seq']}): plan record without its request")
            if not isinstance(resp, dict) or not isinstance(resp.get("plans"), dict) \
                    or "status" not in resp:
                problems.append(f"line {n} (seq {rec['seq']}): plan record without a whole "
                                f"response")
        records.append(rec)
    seqs = [r["seq"] for r in records]
    if any(b <= a for a, b in zip(seqs, seqs[1:])):
        problems.append(f"seqs not strictly increasing: {seqs[:50]}")
    return records, problems


def without_timings(answer: Dict[str, Any]) -> Dict[str, Any]:
    return {k: v for k, v in answer.items() if not k.endswith("_ms")}


class CrashTest(unittest.TestCase):

    def setUp(self) -> None:
        self.daemon = Daemon()
        self.daemon.start()

    def tearDown(self) -> None:
        self.daemon.close()

    def _msg(self, text: str) -> str:
        return text + "\n" + self.daemon.describe()

    def test_kill9_under_load_then_restart(self):
        d = self.daemon
        c = d.client(timeout=CLIENT_TIMEOUT)
        try:
            race_ids = [c.create_race(r) for r in RACES]
            infos = {r: RaceInfo(c, r) for r in race_ids}
            listed = [r["race_id"] for r in c.races()]
            definitions = {r: c.race(r)["definition"] for r in listed}
        finally:
            c.close()

        loops = {r: Loop(d.url, infos[r]) for r in race_ids}
        for loop in loops.values():
            loop.thread.start()
        deadline = time.monotonic() + 120 * TIMEOUT_SCALE
        while time.monotonic() < deadline:
            if any(lp.error or not lp.thread.is_alive() for lp in loops.values()):
                break
            if all(len(lp.answered) >= MIN_ANSWERED for lp in loops.values()):
                break
            time.sleep(0.01)
        in_flight_at_kill = sum(1 for lp in loops.values() if lp.in_flight is not None)
        alive = d.alive()
        d.kill9()
        for lp in loops.values():
            lp.stop.set()
        for lp in loops.values():
            lp.thread.join(CLIENT_TIMEOUT + 10)
        self.assertTrue(alive, self._msg(f"the daemon died under load, before the kill (exit "
                                         f"{d.returncode})"))
        self.assertEqual(d.returncode, -9)
        for r, lp in loops.items():
            self.assertFalse(lp.thread.is_alive(), f"{r}: the client thread did not end")
            self.assertIsNone(lp.error, self._msg(f"{r}: the load failed: {lp.error}"))
            self.assertGreaterEqual(len(lp.answered), MIN_ANSWERED,
                                    self._msg(f"{r}: the load did not get going (its thread "
                                              f"ended by {lp.ended_by or 'nothing'})"))

        t0 = time.monotonic()
        d.start()
        t_healthy = time.monotonic() - t0
        c = d.client(timeout=CLIENT_TIMEOUT)
        try:
            # The first request to each race after /healthz: served at once, no retry.
            first: Dict[str, Dict[str, Any]] = {}
            first_ms: Dict[str, float] = {}
            for r in race_ids:
                lp = loops[r]
                snapshot = lp.answered[-1]["request"]["states"]
                stamp = 1e6  # above every stamp of the load
                t1 = time.monotonic()
                try:
                    first[r] = c.plan(r, snapshot, ego=lp.ego, stamp=stamp)
                except RapidError as exc:
                    self.fail(self._msg(f"{r}: the first plan after the restart was refused: "
                                        f"{exc.status} {exc.code}: {exc.message}"))
                first_ms[r] = 1e3 * (time.monotonic() - t1)
                problems = plan_problems(first[r], snapshot, lp.ego, infos[r])
                self.assertFalse(problems, f"{r}: first plan after the restart: {problems}")

            # Races: all of them, in creation order, with their definitions.
            self.assertEqual([x["race_id"] for x in c.races()], listed)
            for r in listed:
                doc = c.race(r)["definition"]
                self.assertTrue(same(doc, definitions[r]), f"{r}: " + diff(doc, definitions[r]))

            # Logs: every answered plan, in order; at most the one in flight after them.
            summary = []
            for r in race_ids:
                lp = loops[r]
                records, problems = read_log(c, r)
                self.assertFalse(problems, f"{r}: torn or malformed log: {problems[:5]}")
                new = [x for x in records if x.get("kind") == "plan"
                       and x["request"].get("stamp") == 1e6]
                self.assertEqual(len(new), 1, f"{r}: the plan after the restart is not logged once")
                before = [x for x in records if x is not new[0]]
                self.assertGreater(new[0]["seq"], max(x["seq"] for x in before),
                                   f"{r}: the seq after the restart does not follow the log's")
                self.assertTrue(same(new[0]["response"], first[r]),
                                f"{r}: " + diff(new[0]["response"], first[r]))
                kinds = {x["kind"] for x in before}
                self.assertEqual(kinds, {"plan"}, f"{r}: records of kinds {kinds}")
                n = len(lp.answered)
                self.assertGreaterEqual(
                    len(before), n, f"{r}: {n} plans were answered, the log kept {len(before)}: "
                    f"answered plans lost by kill -9")
                for k, (rec, ans) in enumerate(zip(before, lp.answered)):
                    for key in ("stamp", "ego", "states"):
                        self.assertTrue(same(rec["request"].get(key), ans["request"][key]),
                                        f"{r} answered plan #{k} (stamp "
                                        f"{ans['request']['stamp']}): logged request.{key} "
                                        f"differs: "
                                        + diff(rec["request"].get(key), ans["request"][key]))
                    self.assertTrue(same(rec["response"], ans["response"]),
                                    f"{r} answered plan #{k}: logged response differs: "
                                    + diff(rec["response"], ans["response"]))
                extra = before[n:]
                self.assertLessEqual(len(extra), 1, f"{r}: {len(extra)} plan records beyond the "
                                     f"{n} answered (one request was in flight at most)")
                if extra:
                    self.assertIsNotNone(lp.in_flight, f"{r}: a plan record beyond the answered "
                                         f"ones, but no request was in flight")
                    self.assertTrue(same(extra[0]["request"].get("stamp"), lp.in_flight["stamp"]),
                                    f"{r}: the record beyond the answered ones is not the request "
                                    f"in flight: {extra[0]['request'].get('stamp')} vs "
                                    f"{lp.in_flight['stamp']}")
                summary.append(f"{r} {len(infos[r].order)} agents: {n} answered, "
                               f"{len(extra)} logged in flight, first plan {first_ms[r]:.0f} ms")

            # Cold: the first plan equals a new race's first plan from the same snapshot.
            for r in race_ids:
                lp = loops[r]
                twin = c.create_race(definitions[r])
                snapshot = lp.answered[-1]["request"]["states"]
                fresh = c.plan(twin, snapshot, ego=lp.ego, stamp=1e6)
                self.assertTrue(same(without_timings(first[r]), without_timings(fresh)),
                                f"{r}: the first plan after the restart is not a cold planner's "
                                f"(a new race's on the same snapshot): "
                                + diff(without_timings(first[r]), without_timings(fresh)))
        finally:
            c.close()
        print(f"\ntest_crash: killed with {in_flight_at_kill} of {len(loops)} requests in flight "
              f"(threads ended by {sorted({lp.ended_by for lp in loops.values()})}); restart to "
              f"/healthz {t_healthy:.2f} s; " + "; ".join(summary), file=sys.stderr)


if __name__ == "__main__":
    unittest.main()
