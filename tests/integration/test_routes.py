"""The routes of docs/api.md's table answer as documented (client and curl); the OpenAPI document
lists exactly those routes, each answers, and a path not listed is a 404."""
from __future__ import annotations

import json
import math
import os
import re
import time
import unittest
from typing import Any, Dict, List, Set, Tuple

from checks import HAIRPIN_GRID
from harness import REPO, DaemonTestCase, RapidError, curl, have_websocket

DATA = os.path.join(REPO, "tests", "data")

# docs/api.md's route table (the dashboard's static files apart).
ROUTES: Set[Tuple[str, str]] = {
    ("GET", "/healthz"),
    ("GET", "/metrics"),
    ("GET", "/api/v1/info"),
    ("GET", "/api/v1/openapi.json"),
    ("GET", "/api/v1/tracks"),
    ("GET", "/api/v1/tracks/{}"),
    ("POST", "/api/v1/tracks"),
    ("POST", "/api/v1/races"),
    ("PUT", "/api/v1/races/{}"),
    ("GET", "/api/v1/races"),
    ("GET", "/api/v1/races/{}"),
    ("DELETE", "/api/v1/races/{}"),
    ("POST", "/api/v1/races/{}/plan"),
    ("POST", "/api/v1/races/{}/simulate"),
    ("GET", "/api/v1/races/{}/simulation"),
    ("GET", "/api/v1/races/{}/log"),
    ("GET", "/api/v1/races/{}/stream"),
}
STATIC = {("GET", "/"), ("GET", "/app.js"), ("GET", "/{}"), ("GET", "/index.html")}
METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}
AGENTS = [{"id": "a0", "model": "dubins", "v_max": 2.4},
          {"id": "a1", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]


def norm(path: str) -> str:
    return re.sub(r"\{[^}]*\}", "{}", path)


class RoutesTest(DaemonTestCase):

    def test_health(self):
        h = self.client.health()
        self.assertEqual(h["status"], "ok")
        self.assertIsInstance(h["workers"], int)
        self.assertGreaterEqual(h["workers"], 1)
        before = h["races"]
        race_id = self.client.create_race(track="hairpin", agents=AGENTS)
        self.assertEqual(self.client.health()["races"], before + 1)
        self.client.delete_race(race_id)
        self.assertEqual(self.client.health()["races"], before)
        code, text, headers = curl(self.daemon, "GET", "/healthz")
        self.assertEqual(code, 200)
        self.assertEqual(json.loads(text)["status"], "ok")
        self.assertIn("application/json", headers.get("content-type", ""))

    def test_info(self):
        info = self.client.info()
        for key in ("version", "models", "planners", "limits"):
            self.assertIn(key, info)
        limits = info["limits"]
        expected = {"max_agents": 10, "max_horizon": 50, "min_dt": 0.01, "max_dt": 1.0,
                    "max_races": 1000, "max_body_bytes": 1 << 20, "max_track_points": 20000,
                    "state_margin_m": 5, "max_speed": 20, "queue_per_race": 8,
                    "queue_per_worker": 64, "max_connections": 512, "request_timeout_ms": 10000,
                    "linger_ms": 5000, "linger_bytes": 128 << 20}
        for key, value in expected.items():
            self.assertEqual(limits.get(key), value, f"limits.{key}")
        text = json.dumps(info)
        for name in ("dubins", "quadrotor", "rapid", "reactive", "seibr"):
            self.assertIn(name, text)
        # Planner defaults are reported somewhere in info, with the documented values.
        self.assertIn("alpha_active", text)
        self.assertIn("active_threshold_m2", text)

    def test_tracks_list_and_get(self):
        tracks = {t["name"]: t for t in self.client.tracks()}
        for name, closed in (("oval", True), ("hairpin", False), ("narrow", False)):
            self.assertIn(name, tracks)
            t = tracks[name]
            self.assertEqual(set(t), {"name", "builtin", "closed", "length"})
            self.assertTrue(t["builtin"])
            self.assertEqual(t["closed"], closed)
        self.assertAlmostEqual(tracks["oval"]["length"], 61.4, delta=0.1)
        self.assertAlmostEqual(tracks["hairpin"]["length"], 34.49, delta=0.05)
        doc = self.client.track("hairpin")
        for key in ("name", "builtin", "closed", "length", "start_s", "finish_s", "laps", "bbox",
                    "s", "centerline", "w_left", "w_right", "start", "finish"):
            self.assertIn(key, doc)
        n = len(doc["s"])
        self.assertEqual(len(doc["centerline"]), n)
        self.assertEqual(len(doc["w_left"]), n)
        self.assertEqual(len(doc["w_right"]), n)
        steps = [b - a for a, b in zip(doc["s"], doc["s"][1:])]
        self.assertTrue(all(0.05 < d < 0.2 for d in steps), (min(steps), max(steps)))
        self.assertAlmostEqual(doc["start_s"], 3.0, places=6)
        self.assertAlmostEqual(doc["finish_s"], doc["length"], places=6)
        self.assertEqual(doc["laps"], 1)
        self.assertTrue(all(abs(w - 1.0) < 1e-6 for w in doc["w_left"] + doc["w_right"]))
        xmin, ymin, xmax, ymax = doc["bbox"]
        for x, y in doc["centerline"]:
            self.assertTrue(xmin - 1e-9 <= x <= xmax + 1e-9 and ymin - 1e-9 <= y <= ymax + 1e-9)
        for line in ("start", "finish"):
            l, r = doc[line]["left"], doc[line]["right"]
            self.assertAlmostEqual(math.dist(l, r), 2.0, places=3)  # both half-widths 1 m
        self.assertAlmostEqual(doc["start"]["s"], 3.0, places=6)
        # The start line of the hairpin is at x = 3 across the first straight.
        self.assertAlmostEqual(doc["start"]["left"][0], 3.0, places=3)
        self.assertGreater(doc["start"]["left"][1], doc["start"]["right"][1])
        oval = self.client.track("oval")
        self.assertTrue(oval["closed"])
        code, text, _ = curl(self.daemon, "GET", "/api/v1/tracks/narrow")
        self.assertEqual(code, 200)
        self.assertAlmostEqual(json.loads(text)["w_left"][0], 0.75, places=6)

    def test_upload_csv_and_json_tracks(self):
        r = self.client.upload_track_file(os.path.join(DATA, "kidney.csv"), "kidney_r")
        self.assertEqual(r, {"name": "kidney_r"})
        doc = self.client.track("kidney_r")
        self.assertFalse(doc["builtin"])
        self.assertTrue(doc["closed"])
        self.assertAlmostEqual(doc["length"], 48.7, delta=0.2)
        listed = {t["name"]: t for t in self.client.tracks()}
        self.assertEqual(listed["kidney_r"]["builtin"], False)
        # Our JSON format, by the client and by curl.
        points = [[0.25 * k, 0.0, 1.0, 1.0] for k in range(80)]
        spec = {"name": "ignored_name", "closed": False, "laps": 1, "start_s": 2.0,
                "finish_s": 18.0, "points": points}
        self.assertEqual(self.client.upload_track("straight_j", spec), {"name": "straight_j"})
        doc = self.client.track("straight_j")
        self.assertEqual(doc["name"], "straight_j")
        self.assertAlmostEqual(doc["start_s"], 2.0, places=6)
        self.assertAlmostEqual(doc["finish_s"], 18.0, places=6)
        self.assertAlmostEqual(doc["length"], 0.25 * 79, places=3)
        code, text, _ = curl(self.daemon, "POST", "/api/v1/tracks?name=straight_c",
                             json.dumps(dict(spec, start_s=None, finish_s=None)))
        self.assertEqual(code, 201, text)
        self.assertEqual(json.loads(text), {"name": "straight_c"})
        doc = self.client.track("straight_c")
        self.assertAlmostEqual(doc["start_s"], 3.0, places=6)  # the open-track default
        code, text, _ = curl(self.daemon, "POST", "/api/v1/tracks?name=chicane_c",
                             data_file=os.path.join(DATA, "chicane_open.csv"),
                             content_type="text/csv")
        self.assertEqual(code, 201, text)
        # An uploaded track races like a built-in one.
        race_id = self.client.create_race(track="chicane_c", agents=AGENTS)
        grid_ans = self.client.plan(race_id, {"a0": self.client_grid("chicane_c")[0],
                                              "a1": self.client_grid("chicane_c")[1]})
        self.assertEqual(len(grid_ans["plans"]["a0"]["states"]), 6)

    def client_grid(self, track: str) -> List[List[float]]:
        from harness import Track
        return Track(self.client.track(track)).grid(2)

    def test_races_create_list_get_delete(self):
        c = self.client
        body = {"track": "hairpin", "agents": AGENTS,
                "planner": {"horizon": 7}, "simulation": {"max_steps": 50, "seed": 3}}
        code, text, _ = curl(self.daemon, "POST", "/api/v1/races", json.dumps(body))
        self.assertEqual(code, 201, text)
        race_id = json.loads(text)["race_id"]
        self.assertRegex(race_id, r"^r[0-9a-f]{12}$")
        second = c.create_race(track="oval", agents=AGENTS[:1])
        listed = c.races()
        ids = [r["race_id"] for r in listed]
        self.assertLess(ids.index(race_id), ids.index(second), "creation order")
        summary = listed[ids.index(race_id)]
        self.assertEqual(set(summary), {"race_id", "track", "agents", "created", "plans_served",
                                        "simulation"})
        self.assertEqual(summary["agents"], ["a0", "a1"])
        self.assertEqual(summary["plans_served"], 0)
        self.assertEqual(summary["simulation"], "idle")
        doc = c.race(race_id)
        for key in summary:
            self.assertIn(key, doc)
        d = doc["definition"]
        self.assertEqual(d["track"], "hairpin")
        self.assertEqual(d["planner"]["horizon"], 7)
        # Every default filled in.
        for key in ("horizon", "dt", "d_min", "safety_margin", "alpha_active", "alpha_inactive",
                    "active_threshold_m2", "deadline_ms", "max_iterations", "warm_start"):
            self.assertIn(key, d["planner"], f"definition.planner.{key}")
        self.assertEqual(d["planner"]["dt"], 0.1)
        self.assertEqual(d["planner"]["d_min"], 0.3)
        self.assertEqual(d["simulation"]["max_steps"], 50)
        self.assertEqual(d["simulation"]["seed"], 3)
        self.assertIn("grid_jitter", d["simulation"])
        for k, a in enumerate(d["agents"]):
            self.assertEqual(a["id"], AGENTS[k]["id"])
            for key in ("model", "planner", "v_max", "v_min", "a_min", "a_max", "omega_max",
                        "radius"):
                self.assertIn(key, a, f"definition.agents[{k}].{key}")
        self.assertEqual(d["agents"][0]["planner"], "rapid")
        self.assertEqual(d["agents"][1]["planner"], "reactive")
        self.assertEqual(d["agents"][0]["omega_max"], 3.0)
        # The definition (defaults filled in) is itself a valid definition.
        again = c.create_race(d)
        self.assertEqual(c.race(again)["definition"], d)
        # curl GET and DELETE
        code, text, _ = curl(self.daemon, "GET", f"/api/v1/races/{race_id}")
        self.assertEqual(code, 200)
        self.assertEqual(json.loads(text)["race_id"], race_id)
        code, text, _ = curl(self.daemon, "DELETE", f"/api/v1/races/{race_id}")
        self.assertEqual(code, 200, text)
        self.assertEqual(json.loads(text), {"deleted": race_id})
        self.assertNotIn(race_id, [r["race_id"] for r in c.races()])
        with self.assertRaises(RapidError) as ctx:
            c.race(race_id)
        self.assertEqual((ctx.exception.status, ctx.exception.code), (404, "not_found"))
        with self.assertRaises(RapidError) as ctx:
            c.plan(race_id, {"a0": HAIRPIN_GRID[0]})
        self.assertEqual(ctx.exception.status, 404)
        c.delete_race(second)
        c.delete_race(again)

    def test_quadrotor_race(self):
        race_id = self.client.create_race(track="oval", agents=[
            {"id": "q0", "model": "quadrotor"}, {"id": "q1", "model": "quadrotor"}])
        d = self.client.race(race_id)["definition"]
        self.assertEqual(d["agents"][0]["v_max"], 1.8)
        ans = self.client.plan(race_id, {"q0": [0.0, -0.35, 1.0, 0, 0, 0],
                                         "q1": [-1.2, 0.35, 1.0, 0, 0, 0]})
        from checks import RaceInfo, plan_problems
        info = RaceInfo(self.client, race_id)
        self.assertFalse(plan_problems(ans, {"q0": [0.0, -0.35, 1.0, 0, 0, 0],
                                             "q1": [-1.2, 0.35, 1.0, 0, 0, 0]}, "q0", info))
        self.assertEqual(len(ans["plans"]["q0"]["controls"][0]), 6)

    def test_log_is_ndjson_over_curl(self):
        race_id = self.client.create_race(track="hairpin", agents=AGENTS)
        for k in range(3):
            self.client.plan(race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}, stamp=k * 0.1)
        code, text, headers = curl(self.daemon, "GET", f"/api/v1/races/{race_id}/log")
        self.assertEqual(code, 200)
        self.assertIn("application/x-ndjson", headers.get("content-type", ""))
        lines = [json.loads(l) for l in text.splitlines() if l.strip()]
        self.assertEqual(len(lines), 3)
        for rec in lines:
            self.assertEqual(rec["kind"], "plan")
            self.assertIn("request", rec)
            self.assertIn("response", rec)
        self.assertEqual([r["request"]["stamp"] for r in lines], [0.0, 0.1, 0.2])
        # GET /races/{id}: log_records, the log's length and its last seq.
        self.assertEqual(self.client.race(race_id)["log_records"], 3)
        self.assertEqual(lines[-1]["seq"], 3)
        code, text, _ = curl(self.daemon, "GET",
                             f"/api/v1/races/{race_id}/log?from={lines[1]['seq']}&limit=1")
        self.assertEqual(code, 200)
        got = [json.loads(l) for l in text.splitlines() if l.strip()]
        self.assertEqual([r["seq"] for r in got], [lines[1]["seq"]])

    def test_metrics(self):
        race_id = self.client.create_race(track="hairpin", agents=AGENTS)
        self.client.plan(race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]})
        text = self.client.metrics()
        for name in ("rapid_plan_latency_seconds", "rapid_solve_seconds", "rapid_plan_status_total",
                     "rapid_http_requests_total", "rapid_races", "rapid_simulations_running",
                     "rapid_worker_restarts_total", "rapid_ws_connections", "rapid_connections"):
            self.assertIn(name, text, f"metric {name}")
        self.assertRegex(text, r'rapid_plan_latency_seconds_bucket\{[^}]*le="')
        self.assertRegex(text, r'rapid_plan_status_total\{status="[a-z_]+"\} \d')
        code, body, headers = curl(self.daemon, "GET", "/metrics")
        self.assertEqual(code, 200)
        self.assertIn("text/plain", headers.get("content-type", ""))

    @unittest.skipUnless(os.path.exists(os.path.join(REPO, "web_static", "index.html")),
                         "no dashboard in web_static/ yet")
    def test_dashboard_root(self):
        status, headers, payload = self.client.request_raw("GET", "/")
        self.assertEqual(status, 200)
        self.assertIn("text/html", headers.get("content-type", ""))
        status, headers, payload = self.client.request_raw("GET", "/app.js")
        self.assertEqual(status, 200)
        self.assertIn("javascript", headers.get("content-type", ""))
        with open(os.path.join(REPO, "web_static", "app.js"), "rb") as f:
            self.assertEqual(payload, f.read())

    # -- OpenAPI --------------------------------------------------------------------------------

    def test_openapi_lists_exactly_the_routes(self):
        doc = self.client.openapi()
        self.assertTrue(str(doc.get("openapi", "")).startswith("3."), doc.get("openapi"))
        self.assertIn("info", doc)
        self.assertIn("paths", doc)
        listed: Set[Tuple[str, str]] = set()
        for path, item in doc["paths"].items():
            for method in item:
                if method.lower() in METHODS:
                    listed.add((method.upper(), norm(path)))
        missing = ROUTES - listed
        extra = listed - ROUTES - STATIC
        self.assertFalse(missing, f"routes of docs/api.md missing from openapi.json: {sorted(missing)}")
        self.assertFalse(extra, f"openapi.json lists routes not in docs/api.md: {sorted(extra)}")

    def test_every_listed_route_answers_and_others_are_404(self):
        doc = self.client.openapi()
        race_id = self.client.create_race(track="hairpin", agents=AGENTS)
        victim = self.client.create_race(track="hairpin", agents=AGENTS)
        bodies = {
            ("POST", "/api/v1/tracks"): ("0,0,1,1\n1,0,1,1\n2,0,1,1\n3,0,1,1\n4,0,1,1\n", "text/csv",
                                         {"name": "route_probe"}),
            ("POST", "/api/v1/races"): (json.dumps({"track": "hairpin", "agents": AGENTS}),
                                        "application/json", None),
            ("POST", "/api/v1/races/{}/plan"): (json.dumps({"states": {"a0": HAIRPIN_GRID[0],
                                                                       "a1": HAIRPIN_GRID[1]}}),
                                                "application/json", None),
            ("POST", "/api/v1/races/{}/simulate"): ('{"action": "step"}', "application/json", None),
        }
        answered = {}
        for path, item in doc["paths"].items():
            for method in item:
                if method.lower() not in METHODS:
                    continue
                key = (method.upper(), norm(path))
                concrete = path
                for p in re.findall(r"\{[^}]*\}", path):
                    if "/tracks/" in path:
                        value = "hairpin"
                    elif key == ("DELETE", "/api/v1/races/{}"):
                        value = victim
                    else:
                        value = race_id
                    concrete = concrete.replace(p, value)
                body, ctype, query = bodies.get(key, (None, None, None))
                status, _, payload = self.client.request_raw(key[0], concrete, body, ctype, query)
                answered[key] = status
                self.assertNotIn(status, (404, 405), f"{key[0]} {concrete}: {payload[:200]!r}")
        for method, path in (("GET", "/api/v1/nothing"), ("GET", "/api/v1/races/x/y/z"),
                             ("GET", "/api/v1/trackz"), ("GET", "/api/v0/info"),
                             ("POST", "/api/v1/plan")):
            status, _, payload = self.client.request_raw(method, path, "{}" if method == "POST" else None,
                                                         "application/json" if method == "POST" else None)
            self.assertEqual(status, 404, f"{method} {path}: {payload[:200]!r}")
            self.assertEqual(json.loads(payload)["error"]["code"], "not_found")
        # The stream route without an Upgrade is not a 404/405 either.
        self.assertIn(("GET", "/api/v1/races/{}/stream"), answered)


class PutRaceTest(DaemonTestCase):
    """PUT /api/v1/races/{id}: the client's id (what a fleet behind a balancer needs)."""

    def test_put_made_same_other_and_bad_ids(self):
        c = self.client
        definition = {"track": "hairpin", "agents": AGENTS}
        status, _, payload = c.request_raw("PUT", "/api/v1/races/arm_1-A", json.dumps(definition),
                                           "application/json")
        self.assertEqual((status, json.loads(payload)), (201, {"race_id": "arm_1-A"}))
        self.assertIn("arm_1-A", [r["race_id"] for r in c.races()])
        # Again with the same definition, written as the daemon writes it back: 200, one race.
        full = c.race("arm_1-A")["definition"]
        for body in (definition, full):
            status, _, payload = c.request_raw("PUT", "/api/v1/races/arm_1-A", json.dumps(body),
                                               "application/json")
            self.assertEqual((status, json.loads(payload)), (200, {"race_id": "arm_1-A"}))
        self.assertEqual([r["race_id"] for r in c.races()].count("arm_1-A"), 1)
        # The client's helper: PUT with race_id, the same definition again is no error.
        self.assertEqual(c.create_race(definition, race_id="arm_1-A"), "arm_1-A")
        other = {"track": "hairpin", "agents": [dict(AGENTS[0], v_max=2.0), AGENTS[1]]}
        with self.assertRaises(RapidError) as ctx:
            c.create_race(other, race_id="arm_1-A")
        self.assertEqual((ctx.exception.status, ctx.exception.code, ctx.exception.field),
                         (409, "race_exists", "id"))
        self.assertEqual(c.race("arm_1-A")["definition"]["agents"][0]["v_max"], 2.4)
        plan = c.plan("arm_1-A", {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}, ego="a0")
        self.assertIn("a0", plan["plans"])
        # A daemon-made id can be PUT too (same definition: 200).
        made = c.create_race(definition)
        self.assertEqual(c.create_race(definition, race_id=made), made)
        for bad in ("no.dots", "x" * 65, "a%20b", "%2E%2E", "caf%C3%A9"):
            status, _, payload = c.request_raw("PUT", f"/api/v1/races/{bad}",
                                               json.dumps(definition), "application/json")
            err = json.loads(payload)["error"]
            self.assertEqual((status, err["code"], err["field"]), (400, "invalid_id", "id"), bad)
        # A bad definition under a good id is the definition's error, and makes no race.
        status, _, payload = c.request_raw("PUT", "/api/v1/races/arm-2", '{"track": "hairpin"}',
                                           "application/json")
        self.assertEqual((status, json.loads(payload)["error"]["field"]), (400, "agents"))
        self.assertNotIn("arm-2", [r["race_id"] for r in c.races()])
        status, _, payload = c.request_raw("PUT", "/api/v1/races/arm-2", "", None)
        self.assertEqual((status, json.loads(payload)["error"]["code"]), (400, "malformed_json"))


class PutRaceFullDaemonTest(DaemonTestCase):
    """A repeated PUT on a daemon at max_races is still a 200: the id is looked up before the
    count; a new id is the usual 422."""

    config = {"limits": {"max_races": 1}}
    daemon_args = ("--demo", "off")

    def test_repeat_on_a_full_daemon(self):
        definition = json.dumps({"track": "hairpin", "agents": AGENTS})
        for want in (201, 200, 200):
            status, _, payload = self.client.request_raw("PUT", "/api/v1/races/only", definition,
                                                         "application/json")
            self.assertEqual(status, want, payload[:300])
        status, _, payload = self.client.request_raw("PUT", "/api/v1/races/another", definition,
                                                     "application/json")
        self.assertEqual((status, json.loads(payload)["error"]["code"]), (422, "out_of_range"))


class MediaTypeParametersTest(DaemonTestCase):
    """Content-Type with parameters (charset) is the same media type."""

    def test_charset_parameter(self):
        csv = "".join(f"{0.5 * k},0.0,1.0,1.0\n" for k in range(40))
        status, _, payload = self.client.request_raw(
            "POST", "/api/v1/tracks", csv, "text/csv; charset=utf-8", {"name": "charset_csv"})
        self.assertEqual(status, 201, payload[:300])
        body = json.dumps({"track": "hairpin", "agents": AGENTS})
        status, _, payload = self.client.request_raw("POST", "/api/v1/races", body,
                                                     "application/json; charset=utf-8")
        self.assertEqual(status, 201, payload[:300])


def metric_values(text: str) -> Dict[str, float]:
    """Prometheus text -> {"name{labels}": value} (comments skipped)."""
    out: Dict[str, float] = {}
    for line in text.splitlines():
        if line and not line.startswith("#"):
            key, _, value = line.rpartition(" ")
            out[key] = float(value)
    return out


def total(values: Dict[str, float], name: str) -> float:
    return sum(v for k, v in values.items() if k == name or k.startswith(name + "{"))


class MetricsValuesTest(DaemonTestCase):
    """The metrics count what happened."""

    def test_counts(self):
        c = self.client
        race_id = c.create_race(track="hairpin", agents=AGENTS)
        before = metric_values(c.metrics())
        states = {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}
        statuses = [c.plan(race_id, states, ego=e)["status"] for e in ("a0", "a1", "a0")]
        with self.assertRaises(RapidError):
            c.plan(race_id, {"a0": [0.0]})
        after = metric_values(c.metrics())
        self.assertEqual(total(after, "rapid_plan_status_total")
                         - total(before, "rapid_plan_status_total"), 3)
        for status in set(statuses):
            key = f'rapid_plan_status_total{{status="{status}"}}'
            self.assertEqual(after.get(key, 0) - before.get(key, 0), statuses.count(status), key)
        self.assertEqual(after['rapid_plan_latency_seconds_count{planner="rapid"}']
                         - before.get('rapid_plan_latency_seconds_count{planner="rapid"}', 0), 2)
        self.assertEqual(after['rapid_plan_latency_seconds_count{planner="reactive"}']
                         - before.get('rapid_plan_latency_seconds_count{planner="reactive"}', 0), 1)
        self.assertGreaterEqual(after.get('rapid_http_requests_total{code="400"}', 0)
                                - before.get('rapid_http_requests_total{code="400"}', 0), 1)
        self.assertEqual(after["rapid_races"], c.health()["races"])
        buckets = sorted((float(re.search(r'le="([^"]+)"', k).group(1).replace("+Inf", "inf")), v)
                         for k, v in after.items()
                         if k.startswith("rapid_solve_seconds_bucket") and 'planner="rapid"' in k)
        self.assertTrue(buckets, "no rapid_solve_seconds buckets for rapid")
        self.assertEqual([v for _, v in buckets], sorted(v for _, v in buckets), "cumulative buckets")
        self.assertEqual(buckets[-1][0], float("inf"))
        self.assertEqual(buckets[-1][1], after['rapid_solve_seconds_count{planner="rapid"}'])

    @unittest.skipUnless(have_websocket(), "no websocket module")
    def test_ws_connections_and_simulations_gauges(self):
        c = self.client
        race_id = c.create_race(track="oval", agents=AGENTS, simulation={"max_steps": 20000})
        with c.stream(race_id):
            time.sleep(0.2)
            self.assertEqual(metric_values(c.metrics())["rapid_ws_connections"], 1)
            c.start(race_id, realtime=True)
            try:
                self.assertEqual(metric_values(c.metrics())["rapid_simulations_running"], 1)
            finally:
                c.stop(race_id)
        time.sleep(0.3)
        values = metric_values(c.metrics())
        self.assertEqual(values["rapid_ws_connections"], 0)
        self.assertEqual(values["rapid_simulations_running"], 0)


if __name__ == "__main__":
    unittest.main()
