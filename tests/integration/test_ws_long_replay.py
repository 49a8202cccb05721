"""Watch mode on a log longer than the watcher's queue (256 messages): the replay is paced by the
connection's writes, so every record arrives once, in order, followed by the live events."""
from __future__ import annotations

import json
import unittest

from checks import HAIRPIN_GRID
from harness import DaemonTestCase, have_websocket

AGENTS = [{"id": "a0", "model": "dubins", "planner": "reactive", "initial_state": HAIRPIN_GRID[0]},
          {"id": "a1", "model": "dubins", "planner": "reactive", "initial_state": HAIRPIN_GRID[1]}]
STATES = {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}


@unittest.skipUnless(have_websocket(), "no websocket module (use /usr/bin/python3)")
class LongReplayTest(DaemonTestCase):

    def test_replay_of_600_records_then_live(self):
        race_id = self.client.create_race(track="hairpin", agents=AGENTS)
        n = 600
        for k in range(n):
            self.client.plan(race_id, STATES, ego="a0" if k % 2 == 0 else "a1", stamp=0.1 * k)
        import websocket  # Debian's python3-websocket

        ws = websocket.create_connection(
            self.daemon.url.replace("http://", "ws://") + f"/api/v1/races/{race_id}/stream",
            timeout=20)
        try:
            ws.send(json.dumps({"type": "watch", "from": 1}))
            seqs = []
            while len(seqs) < n:
                m = json.loads(ws.recv())
                self.assertEqual(m["type"], "plan_served", m)
                self.assertTrue(m.get("replay"), m)
                seqs.append(m["seq"])
            self.assertEqual(seqs, list(range(1, n + 1)))
            self.client.plan(race_id, STATES, ego="a0", stamp=99.0)
            live = json.loads(ws.recv())
            self.assertEqual((live["type"], live["seq"]), ("plan_served", n + 1))
            self.assertNotIn("replay", live)
        finally:
            ws.close()


if __name__ == "__main__":
    unittest.main()
