"""Closed-loop planning through POST /plan: 100 steps feeding back simulated states; every plan
dynamically consistent, within bounds, on the track and collision-free (docs/api.md)."""
from __future__ import annotations

import json
import unittest

from checks import HAIRPIN_GRID, RaceInfo, drive
from harness import DaemonTestCase, RapidClient, curl


class ClosedLoopTest(DaemonTestCase):

    def _race(self, track: str, planners, vmax, states=None, planner=None) -> RaceInfo:
        agents = []
        for k, (pl, v) in enumerate(zip(planners, vmax)):
            a = {"id": f"a{k}", "model": "dubins", "v_max": v, "planner": pl}
            if states is not None:
                a["initial_state"] = states[k]
            agents.append(a)
        body = {"track": track, "agents": agents}
        if planner:
            body["planner"] = planner
        race_id = self.client.create_race(body)
        self.assertRegex(race_id, r"^r[0-9a-f]{12}$")
        return RaceInfo(self.client, race_id)

    def _check_loop(self, race: RaceInfo, steps: int, **kw) -> list:
        states = {}
        for k, i in enumerate(race.order):
            x0 = race.agents[i].get("initial_state")
            states[i] = list(x0) if x0 else race.track.grid(len(race.order))[k]
        out = drive(self.client, race, states, steps, **kw)
        bad = [(n, req, prob) for n, (req, ans, prob) in enumerate(out) if prob]
        if bad:
            n, req, prob = bad[0]
            self.fail(f"{len(bad)} of {len(out)} plans wrong; first (#{n}): {prob[:8]}\n"
                      f"request {json.dumps(req)}")
        return out

    def test_rapid_vs_rapid_hairpin_100_steps(self):
        race = self._race("hairpin", ["rapid", "rapid"], [2.4, 2.5], HAIRPIN_GRID[:2])
        out = self._check_loop(race, 100, certify_every=10)
        self.assertEqual(len(out), 200)
        statuses = [ans["status"] for _, ans, _ in out]
        self.assertGreaterEqual(statuses.count("solved"), 150, statuses)
        for req, ans, _ in out:
            self.assertEqual(ans["stamp"], req["stamp"])
            if req.get("certify"):
                gap = ans["nash_gap"]
                self.assertIn("max", gap)
                self.assertEqual(set(gap["per_agent"]), set(req["states"]))
            else:
                self.assertNotIn("nash_gap", ans)
        # The race's summary counts what it served.
        summary = next(r for r in self.client.races() if r["race_id"] == race.race_id)
        self.assertEqual(summary["plans_served"], 200)
        self.assertEqual(summary["agents"], ["a0", "a1"])
        self.assertEqual(summary["track"], "hairpin")
        self.assertEqual(summary["simulation"], "idle")
        # Moving forward: 100 steps at ~2.4 m/s cover well over 15 m.
        last = out[-1][1]["progress"]
        for i in ("a0", "a1"):
            self.assertGreater(last[i]["s"], 15.0, last)

    def test_each_solver_closed_loop_certified(self):
        # planner.solver picks the NLP solver of every solve, the certificate's best responses
        # included; with either, the joint plans are checked equilibria.
        for solver in ("ipopt", "ipm"):
            with self.subTest(solver=solver):
                race = self._race("hairpin", ["rapid", "reactive"], [2.4, 2.5], HAIRPIN_GRID[:2],
                                  planner={"solver": solver})
                self.assertEqual(self.client.race(race.race_id)["definition"]["planner"]["solver"],
                                 solver)
                out = self._check_loop(race, 60, certify_every=5)
                statuses = [ans["status"] for _, ans, _ in out]
                self.assertGreaterEqual(statuses.count("solved"), 110, statuses)
                certified = 0
                for req, ans, _ in out:
                    self.assertEqual(ans["solver"], solver)
                    if not req.get("certify") or ans["status"] != "solved":
                        continue
                    gap = ans["nash_gap"]
                    for br in gap["best_responses"]:
                        self.assertTrue(br["warm_converged"], br)
                    self.assertLess(gap["max"], gap["tolerance"], gap)
                    self.assertTrue(gap["certified"], gap)
                    certified += 1
                self.assertGreaterEqual(certified, 10)

    def test_rapid_vs_reactive_oval_grid_defaults(self):
        # No initial states: the loop starts from the grid the definition reports (or the
        # simulator's default grid computed from the track).
        race = self._race("oval", ["rapid", "reactive"], [2.4, 2.5])
        out = self._check_loop(race, 100)
        self.assertEqual(len(out), 200)
        for _, ans, _ in out:
            if ans["ego"] == "a1":
                self.assertEqual(set(ans["plans"]), {"a1"})
            else:
                self.assertEqual(set(ans["plans"]), {"a0", "a1"})

    def test_three_agents_seibr_narrow(self):
        race = self._race("narrow", ["rapid", "seibr", "reactive"], [2.4, 2.5, 2.5],
                          HAIRPIN_GRID[:3])
        self._check_loop(race, 40)

    def test_quadrotors_oval_40_steps(self):
        race_id = self.client.create_race(track="oval", agents=[
            {"id": "q0", "model": "quadrotor", "planner": "rapid"},
            {"id": "q1", "model": "quadrotor", "planner": "rapid", "v_max": 1.5}])
        race = RaceInfo(self.client, race_id)
        grid = race.track.grid(2)
        states = {f"q{k}": [grid[k][0], grid[k][1], 1.0, 0.0, 0.0, grid[k][3]] for k in range(2)}
        out = drive(self.client, race, states, 40)
        bad = [p for _, _, p in out if p]
        self.assertFalse(bad, bad[:3])
        for _, ans, _ in out:
            for plan in ans["plans"].values():
                for u in plan["controls"]:
                    # Racing is planar: vz and the angular rates are bounded to zero.
                    self.assertTrue(all(abs(v) < 1e-6 for v in u[2:]), u)

    def test_ego_defaults_to_first_agent_and_absent_agent_leaves(self):
        race = self._race("hairpin", ["rapid", "rapid"], [2.4, 2.5], HAIRPIN_GRID[:2])
        ans = self.client.plan(race.race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]})
        self.assertEqual(ans["ego"], "a0")
        ans = self.client.plan(race.race_id, {"a0": HAIRPIN_GRID[0]})
        self.assertEqual(set(ans["plans"]), {"a0"})
        ans = self.client.plan(race.race_id, {"a1": HAIRPIN_GRID[1]}, ego="a1")
        self.assertEqual(set(ans["plans"]), {"a1"})

    def test_infeasible_snapshot_is_a_200_fallback(self):
        race = self._race("hairpin", ["rapid", "rapid"], [2.4, 2.5])
        # Overlapping agents: plausible but infeasible.
        ans = self.client.plan(race.race_id, {"a0": [2.0, 0.0, 1.0, 0.0],
                                              "a1": [2.05, 0.0, 1.0, 0.0]})
        self.assertTrue(ans["fallback"], ans["status"])
        self.assertNotEqual(ans["status"], "solved")
        self.assertEqual(len(ans["plans"]["a0"]["states"]), race.horizon + 1)

    def test_plan_over_curl(self):
        race = self._race("hairpin", ["rapid", "reactive"], [2.4, 2.5])
        body = json.dumps({"stamp": 1.5, "states": {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]},
                           "ego": "a1"})
        code, text, headers = curl(self.daemon, "POST", f"/api/v1/races/{race.race_id}/plan", body)
        self.assertEqual(code, 200, text)
        self.assertIn("application/json", headers.get("content-type", ""))
        ans = json.loads(text)
        self.assertEqual(ans["ego"], "a1")
        self.assertEqual(ans["planner"], "reactive")
        self.assertEqual(ans["stamp"], 1.5)

    def test_horizon_and_dt_options(self):
        race = self._race("oval", ["rapid", "rapid"], [2.4, 2.5],
                          planner={"horizon": 8, "dt": 0.05})
        self.assertEqual(race.horizon, 8)
        self.assertEqual(race.dt, 0.05)
        self._check_loop(race, 20)

    def test_keep_alive_many_requests_one_connection(self):
        race = self._race("hairpin", ["reactive", "reactive"], [2.4, 2.5])
        c = RapidClient(self.daemon.url)
        try:
            for _ in range(30):
                c.plan(race.race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]})
            conn = c._conn
            for _ in range(10):
                c.health()
            self.assertIs(c._conn, conn, "the daemon closed a keep-alive connection")
        finally:
            c.close()


if __name__ == "__main__":
    unittest.main()
