"""The daemon's own simulation: POST /simulate start / pause / step / reset / stop, realtime false
and true; GET /simulation; the result has `rapid sim --json`'s fields (docs/race_log.md) without
the log; the log's sim_step records follow the dynamics."""
from __future__ import annotations

import time
import unittest
from typing import Any, Dict, List

from checks import f
from harness import DaemonTestCase

RESULT_KEYS = {"schema", "track", "seed", "max_steps", "options", "grid", "plant", "agents",
               "winner", "order", "finished", "finish_time", "collisions", "collision_events",
               "offtrack_steps", "fallbacks", "solve_ms", "final_progress", "steps", "stalled"}
AGENT_KEYS = {"index", "id", "planner", "model", "v_max", "radius", "initial_state", "finished",
              "finish_time", "collisions", "collided_with", "offtrack_steps", "fallbacks",
              "failed_plans", "clamped_controls", "solve_ms", "final_progress"}
OPTION_KEYS = {"horizon", "dt", "d_min", "safety_margin", "alpha_active", "alpha_inactive",
               "active_threshold_m2", "deadline_ms", "max_iterations", "tolerance", "warm_start"}
SIM_STATES = {"idle", "running", "paused", "finished", "stopped"}
SIM_STEP_KEYS = {"seq", "kind", "step", "time", "states", "controls", "plans", "joint_plans",
                 "status", "reason", "solve_ms", "iterations", "alpha", "next", "done"}
NEXT_KEYS = {"time", "states", "progress", "offtrack", "collisions", "finished"}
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
        self.assertEqual(result["plant"]["kind"], "ideal")  # the daemon's races: the ideal plant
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

    def check_sim_log(self, race_id: str, after_seq: int = 0) -> List[Dict[str, Any]]:
        """sim_step records (docs/api.md): `states` is the snapshot at `time`, `controls` what
        each agent applied from it, `next` the snapshot it led to. Consecutive steps, increasing
        seqs; next.states = f(states, controls) for every agent that applied a control; a step's
        next.states are the following step's states."""
        records = [r for r in self.client.log(race_id, from_seq=after_seq + 1 if after_seq else None)
                   if r["kind"] == "sim_step"]
        for r in records:
            missing = SIM_STEP_KEYS - set(r)
            self.assertFalse(missing, f"sim_step record lacks {sorted(missing)}")
            self.assertFalse(NEXT_KEYS - set(r["next"]), f"sim_step next lacks {NEXT_KEYS - set(r['next'])}")
            self.assertAlmostEqual(r["time"], r["step"] * 0.1, places=9)
            self.assertAlmostEqual(r["next"]["time"], (r["step"] + 1) * 0.1, places=9)
            for agent_id, u in r["controls"].items():
                if u is None:
                    continue
                want = f("dubins", r["states"][agent_id], u, 0.1)
                got = r["next"]["states"][agent_id]
                self.assertTrue(all(abs(x - y) < 1e-6 for x, y in zip(got, want)),
                                f"step {r['step']} {agent_id}: next {got} != f(states, controls) = {want}")
                own = r["plans"][agent_id]
                self.assertTrue(all(abs(x - y) < 1e-9 for x, y in zip(own["controls"][0], u)) or
                                r["status"][agent_id] != "solved",
                                f"step {r['step']} {agent_id}: applied {u}, planned {own['controls'][0]}")
        for a, b in zip(records, records[1:]):
            self.assertEqual(b["step"], a["step"] + 1)
            self.assertGreater(b["seq"], a["seq"])
            self.assertEqual(a["next"]["states"], b["states"])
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
        log = list(self.client.log(race_id))
        kinds = [r["kind"] for r in log]
        self.assertEqual(set(kinds) - {"plan", "sim_step", "sim_state", "sim_reset"}, set(), kinds)
        # The last sim_state record carries the result, as GET /simulation does.
        last_state = [r for r in log if r["kind"] == "sim_state"][-1]
        self.assertEqual(last_state["state"], "finished")
        self.assertEqual(last_state["result"], result)
        self.assertEqual(kinds[-1], "sim_state")
        self.assertTrue(records[-1]["done"])
        self.assertFalse(any(r["done"] for r in records[:-1]))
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
        # The log keeps what was recorded and gets a sim_reset record; the next steps start
        # again from step 0 and the initial states, with cold solves (as a fresh race).
        log = list(c.log(race_id))
        kinds = [r["kind"] for r in log]
        self.assertGreaterEqual(kinds.count("sim_step"), held + 1, "reset must not lose the log")
        self.assertEqual(kinds.count("sim_reset"), 1, kinds)
        reset_seq = [r["seq"] for r in log if r["kind"] == "sim_reset"][0]
        c.step(race_id)
        first = self.check_sim_log(race_id, after_seq=reset_seq)[0]
        self.assertEqual(first["step"], 0)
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
        first = self.check_sim_log(race_id)[0]
        self.assertEqual(first["states"]["ego"], [4.0, -0.3, 1.5, 0.0])
        self.assertEqual(first["states"]["opp"], [2.0, 0.3, 1.5, 0.0])


if __name__ == "__main__":
    unittest.main()
