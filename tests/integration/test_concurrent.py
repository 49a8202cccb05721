"""Several races planning at once from several threads (one client each): every plan consistent,
every race's log holds exactly its own plans in order."""
from __future__ import annotations

import threading
import unittest
from typing import Any, Dict, List

from checks import HAIRPIN_GRID, RaceInfo, diff, drive, same
from harness import DaemonTestCase, RapidClient


class ConcurrentRacesTest(DaemonTestCase):

    def test_four_races_four_threads(self):
        setups = [("hairpin", ["rapid", "rapid"]), ("oval", ["rapid", "reactive"]),
                  ("narrow", ["reactive", "rapid"]), ("hairpin", ["rapid", "seibr"])]
        races = []
        for track, planners in setups:
            agents = [{"id": f"c{k}", "model": "dubins", "planner": p, "v_max": 2.4 + 0.1 * k}
                      for k, p in enumerate(planners)]
            races.append(self.client.create_race(track=track, agents=agents))
        results: Dict[str, Any] = {}

        def run(race_id: str) -> None:
            c = RapidClient(self.daemon.url, timeout=60)
            try:
                info = RaceInfo(c, race_id)
                states = {i: info.track.grid(len(info.order))[k] for k, i in enumerate(info.order)}
                results[race_id] = drive(c, info, states, 30)
            except BaseException as exc:  # reported below
                results[race_id] = exc
            finally:
                c.close()

        threads = [threading.Thread(target=run, args=(r,)) for r in races]
        for t in threads:
            t.start()
        for t in threads:
            t.join(600)
        for race_id in races:
            out = results.get(race_id)
            self.assertIsInstance(out, list, f"{race_id}: {out!r}")
            self.assertEqual(len(out), 60)
            bad = [p for _, _, p in out if p]
            self.assertFalse(bad, f"{race_id}: {bad[:3]}")
            log = [r for r in self.client.log(race_id) if r["kind"] == "plan"]
            self.assertEqual(len(log), 60)
            for rec, (req, ans, _) in zip(log, out):
                self.assertTrue(same(rec["request"]["states"], req["states"]),
                                diff(rec["request"]["states"], req["states"]))
                self.assertTrue(same(rec["response"], ans), diff(rec["response"], ans))

    def test_one_race_two_egos_in_parallel(self):
        """Two clients drive the two egos of one race at once: a planner per (race, ego),
        requests of one instance in order."""
        race_id = self.client.create_race(track="hairpin", agents=[
            {"id": "p", "model": "dubins"}, {"id": "q", "model": "dubins"}])
        info = RaceInfo(self.client, race_id)
        out: Dict[str, List[Any]] = {}

        def run(ego: str) -> None:
            c = RapidClient(self.daemon.url, timeout=60)
            try:
                states = {"p": list(HAIRPIN_GRID[0]), "q": list(HAIRPIN_GRID[1])}
                out[ego] = drive(c, info, states, 25, egos=[ego])
            except BaseException as exc:
                out[ego] = [exc]
            finally:
                c.close()

        threads = [threading.Thread(target=run, args=(e,)) for e in ("p", "q")]
        for t in threads:
            t.start()
        for t in threads:
            t.join(600)
        for ego in ("p", "q"):
            self.assertEqual(len(out[ego]), 25, out[ego][:1])
            bad = [p for _, _, p in out[ego] if p]
            self.assertFalse(bad, bad[:3])
            stamps = [rec["request"].get("stamp") for rec in self.client.log(race_id)
                      if rec["kind"] == "plan" and rec["response"]["ego"] == ego]
            self.assertEqual(stamps, sorted(stamps))
            self.assertEqual(len(stamps), 25)


if __name__ == "__main__":
    unittest.main()
