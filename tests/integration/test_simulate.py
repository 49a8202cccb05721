"""The daemon's own simulation: POST /simulate start / pause / step / reset / stop, realtime false
and true; GET /simulation; the result has `rapid sim --json`'s fields (docs/race_log.md) without
the log; the log's sim_step records follow the dynamics."""
from __future__ import annotations

import time
import unittest
from typing import Any, Dict, List

from checks import f
from harness import DaemonTestCase

RESULT_KEYS = {"schema", "track", "seed", "max_steps", "options", "grid", "agents", "winner",
               "order", "finished", "finish_time", "collisions", "collision_events",
               "offtrack_steps", "fallbacks", "solve_ms", "final_progress", "steps", "stalled"}
AGENT_KEYS = {"index", "id", "planner", "model", "v_max", "radius", "initial_state", "finished",
              "finish_time", "collisions", "collided_with", "offtrack_steps", "fallbacks",
              "failed_plans", "clamped_controls", "solve_ms", "final_progress"}
OPTION_KEYS = {"horizon", "dt", "d_min", "safety_margin", "alpha_active", "alpha_inactive",
               "active_threshold_m2", "deadline_ms", "max_iterations", "tolerance", "warm_start"}
SIM_STATES = {"idle", "running", "paused", "finished", "stopped"}
AGENTS = [{"id": "ego", "model": "dubins", "v_max": 2.4, "planner": "rapid"},
          {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]


class SimulationTest(DaemonTestCase):

    def assertSimState(self, sim: Dict[str, Any], state: Any) -> None:  # noqa: N802
        for key in ("state", "step", "time", "realtime"):
            self.assertIn(key, sim, sim)
        states = {state} if isinstance(state, str) else set(state)
        self.assertIn(sim["state"], states, sim)
        self.assertAlmostEqual(sim["time"], sim["step"] * 0.1, places=6, msg=sim)

    def assertResult(self, result: Dict[str, Any], steps: int) -> None:  # noqa: N802
        self.assertEqual(set(result) - RESULT_KEYS, set(), "extra result fields")
        self.assertEqual(RESULT_KEYS - set(result), set(), "missing result fields")
        self.assertNotIn("log", result)
        self.assertEqual(result["schema"], "rapid.race/1")
        self.assertEqual(result["steps"], steps)
        n = len(AGENTS)
        self.assertEqual(len(result["agents"]), n)
        for k, a in enumerate(result["agents"]):
            self.assertEqual(AGENT_KEYS - set(a), set(), f"agents[{k}] lacks fields")
            self.assertEqual(a["index"], k)
            self.assertEqual(a["id"], AGENTS[k]["id"])
            self.assertEqual(a["planner"], AGENTS[k]["planner"])
            self.assertEqual(a["v_max"], AGENTS[k]["v_max"])
        for key in ("finished", "finish_time", "offtrack_steps", "fallbacks", "solve_ms",
                    "final_progress", "order"):
            self.assertEqual(len(result[key]), n, key)
        self.assertEqual(OPTION_KEYS - set(result["options"]), set())
        for key in ("name", "closed", "length", "start_s", "finish_s", "laps"):
            self.assertIn(key, result["track"])
        self.assertEqual(result["collisions"], len(result["collision_events"]))

    def check_sim_log(self, race_id: str) -> List[Dict[str, Any]]:
        """sim_step records: consecutive steps, increasing seqs, and the states follow the
        dynamics: states of record k + 1 = f(states of record k, controls applied) for every
        agent still racing (the controls of record k if its states are the snapshot planned
        from, as docs/race_log.md's log; or of record k + 1 if its states are the outcome)."""
        records = [r for r in self.client.log(race_id) if r["kind"] == "sim_step"]
        errors = {"snapshot": [], "outcome": []}
        for a, b in zip(records, records[1:]):
            self.assertEqual(b["step"], a["step"] + 1)
            self.assertGreater(b["seq"], a["seq"])
            for convention, ctl in (("snapshot", a["controls"]), ("outcome", b["controls"])):
                for agent_id, u in (ctl or {}).items():
                    if u is None or agent_id not in b["states"] or agent_id not in a["states"]:
                        continue
                    if agent_id in a.get("finished", []) or agent_id in b.get("finished", []):
                        continue  # held where it crossed
                    want = f("dubins", a["states"][agent_id], u, 0.1)
                    got = b["states"][agent_id]
                    if not all(abs(x - y) < 1e-6 for x, y in zip(got, want)):
                        errors[convention].append(f"step {a['step']} {agent_id}: {got} != {want}")
        if len(records) > 1:
            self.assertTrue(not errors["snapshot"] or not errors["outcome"],
                            f"sim_step states do not follow the dynamics: {errors['snapshot'][:3]}")
        return records

    def new_race(self, **sim: Any) -> str:
        return self.client.create_race(track="hairpin", agents=AGENTS,
                                       simulation=dict({"max_steps": 600, "seed": 1}, **sim))

    def test_run_to_finish_fast(self):
        race_id = self.new_race()
        sim = self.client.simulation(race_id)
        self.assertSimState(sim, "idle")
        self.assertEqual(sim["step"], 0)
        self.assertNotIn("result", sim)
        sim = self.client.start(race_id, realtime=False)
        self.assertSimState(sim, ("running", "finished"))
        self.assertFalse(sim["realtime"])
        sim = self.client.wait_simulation(race_id, timeout=180)
        self.assertSimState(sim, "finished")
        result = sim["result"]
        self.assertResult(result, sim["step"])
        self.assertFalse(result["stalled"])
        self.assertIn(result["winner"], (0, 1))
        self.assertTrue(all(result["finished"]))
        self.assertEqual(result["track"]["name"], "hairpin")
        summary = next(r for r in self.client.races() if r["race_id"] == race_id)
        self.assertEqual(summary["simulation"], "finished")
        records = self.check_sim_log(race_id)
        self.assertEqual(len(records), result["steps"])
        kinds = [r["kind"] for r in self.client.log(race_id)]
        with self.subTest("log kinds are plan, sim_step, sim_reset, sim_result"):
            self.assertEqual(set(kinds) - {"plan", "sim_step", "sim_reset", "sim_result"}, set())
        with self.subTest("the log ends with sim_result"):
            self.assertIn("sim_result", kinds)
            self.assertEqual(kinds[-1], "sim_result")
        # Deterministic: a reset and a second run give the same race.
        sim2 = self.client.reset(race_id)
        self.assertSimState(sim2, "idle")
        self.client.start(race_id, realtime=False)
        sim2 = self.client.wait_simulation(race_id, timeout=180)
        for key in ("winner", "steps", "finish_time", "order", "final_progress", "collisions"):
            self.assertEqual(sim2["result"][key], result[key], key)

    def test_step_pause_realtime_reset_stop(self):
        race_id = self.new_race()
        c = self.client
        sim = c.step(race_id)
        self.assertEqual(sim["step"], 1, sim)
        self.assertSimState(sim, "paused")
        sim = c.step(race_id)
        self.assertEqual(sim["step"], 2, sim)
        self.assertEqual(c.simulation(race_id)["step"], 2)
        self.assertEqual(len([r for r in c.log(race_id) if r["kind"] == "sim_step"]), 2)

        sim = c.start(race_id, realtime=True)
        self.assertSimState(sim, "running")
        self.assertTrue(sim["realtime"])
        t0 = time.monotonic()
        time.sleep(1.0)
        sim = c.simulation(race_id)
        elapsed = time.monotonic() - t0
        advanced = sim["step"] - 2
        # One step per dt (0.1 s) of wall time: ~10 in 1 s; generous bounds for a loaded machine.
        self.assertGreaterEqual(advanced, 3, sim)
        self.assertLessEqual(advanced, elapsed / 0.1 + 3, sim)
        sim = c.pause(race_id)
        self.assertSimState(sim, "paused")
        held = sim["step"]
        time.sleep(0.4)
        self.assertEqual(c.simulation(race_id)["step"], held)
        summary = next(r for r in c.races() if r["race_id"] == race_id)
        self.assertEqual(summary["simulation"], "paused")
        sim = c.step(race_id)
        self.assertEqual(sim["step"], held + 1)
        self.check_sim_log(race_id)

        sim = c.reset(race_id)
        self.assertSimState(sim, "idle")
        self.assertEqual(sim["step"], 0)
        kinds = [r["kind"] for r in c.log(race_id)]
        with self.subTest("reset clears the race's log"):
            self.assertNotIn("sim_step", kinds, "reset must clear the race's log")
        # From the initial states again: the first step equals a fresh race's first step.
        c.step(race_id)
        first = [r for r in c.log(race_id) if r["kind"] == "sim_step"][-1]
        other = self.new_race()
        c.step(other)
        fresh = [r for r in c.log(other) if r["kind"] == "sim_step"][0]
        self.assertEqual(first["states"], fresh["states"])
        for agent_id in first["controls"]:
            self.assertTrue(all(abs(x - y) < 1e-9 for x, y in
                                zip(first["controls"][agent_id], fresh["controls"][agent_id])),
                            "reset: the planners' next solves must be cold (as a fresh race)")

        sim = c.start(race_id, realtime=True)
        time.sleep(0.3)
        sim = c.stop(race_id)
        self.assertSimState(sim, "stopped")
        sim = c.simulation(race_id)
        self.assertSimState(sim, "stopped")
        self.assertIn("result", sim)
        self.assertResult(sim["result"], sim["step"])
        stopped_at = sim["step"]
        time.sleep(0.3)
        self.assertEqual(c.simulation(race_id)["step"], stopped_at)

    def test_max_steps_stalls(self):
        race_id = self.new_race(max_steps=15)
        self.client.start(race_id, realtime=False)
        sim = self.client.wait_simulation(race_id, timeout=120)
        self.assertSimState(sim, "finished")
        self.assertEqual(sim["step"], 15)
        self.assertTrue(sim["result"]["stalled"])
        self.assertIsNone(sim["result"]["winner"])
        self.assertEqual(sim["result"]["max_steps"], 15)

    def test_initial_states_and_seed_in_result(self):
        agents = [dict(AGENTS[0], initial_state=[4.0, -0.3, 1.5, 0.0]),
                  dict(AGENTS[1], initial_state=[2.0, 0.3, 1.5, 0.0])]
        race_id = self.client.create_race(track="hairpin", agents=agents,
                                          simulation={"max_steps": 5, "seed": 9})
        self.client.start(race_id)
        sim = self.client.wait_simulation(race_id, timeout=60)
        r = sim["result"]
        self.assertEqual(r["seed"], 9)
        self.assertTrue(r["grid"]["explicit_states"])
        self.assertEqual(r["agents"][0]["initial_state"], [4.0, -0.3, 1.5, 0.0])
        first = [x for x in self.client.log(race_id) if x["kind"] == "sim_step"][0]
        x0 = [4.0, -0.3, 1.5, 0.0]
        after = f("dubins", x0, first["controls"]["ego"], 0.1)
        self.assertTrue(first["states"]["ego"] == x0 or
                        all(abs(a - b) < 1e-6 for a, b in zip(first["states"]["ego"], after)),
                        first["states"]["ego"])


if __name__ == "__main__":
    unittest.main()
