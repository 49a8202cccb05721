"""Every error of docs/api.md's table that a client can trigger: status, code and field; and the
daemon serves normally afterwards."""
from __future__ import annotations

import json
import os
import re
import threading
import time
import unittest
from typing import Any, Dict, List, Optional, Sequence, Union

from checks import HAIRPIN_GRID
from harness import (REPO, Daemon, DaemonTestCase, RapidClient, RapidError, Track, curl,
                     find_binary, have_websocket, serve_help)

DATA = os.path.join(REPO, "tests", "data")
GOOD_AGENTS = [{"id": "a0", "model": "dubins", "v_max": 2.4},
               {"id": "a1", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]
SQUARE_CSV = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "".join(
    f"{x},{y},1.0,1.0\n" for x, y in
    [(0, 0), (5, 0), (10, 0), (15, 0), (20, 0), (25, 0)])


class ErrorAssertions:
    client: RapidClient

    def assertApiError(self, status: int, code: str, method: str, path: str,  # noqa: N802
                       body: Union[str, bytes, Dict[str, Any], None] = None,
                       field: Optional[Union[str, Sequence[str]]] = None,
                       content_type: Optional[str] = None,
                       query: Optional[Dict[str, Any]] = None,
                       codes: Optional[Sequence[str]] = None) -> Dict[str, Any]:
        """Sends the request and checks the answer is the documented error. ``field``: the
        expected JSON path (or a list of acceptable ones); ``codes``: acceptable codes when the
        spec allows more than one."""
        if isinstance(body, dict):
            body = json.dumps(body)
            content_type = content_type or "application/json"
        elif body is not None and content_type is None:
            content_type = "application/json"
        got_status, headers, payload = self.client.request_raw(method, path, body, content_type,
                                                               query)
        text = payload.decode("utf-8", "replace")
        where = f"{method} {path}{'?' + json.dumps(query) if query else ''} body {str(body)[:300]!r}"
        self.assertEqual(got_status, status, f"{where}: answered {got_status} {text[:500]}")
        self.assertIn("application/json", headers.get("content-type", ""),
                      f"{where}: content-type {headers.get('content-type')}")
        try:
            doc = json.loads(text)
        except ValueError:
            self.fail(f"{where}: error body is not JSON: {text[:300]!r}")
        self.assertIsInstance(doc.get("error"), dict, f"{where}: {text[:300]}")
        err = doc["error"]
        for key in ("code", "message", "field"):
            self.assertIn(key, err, f"{where}: error lacks {key!r}: {text[:300]}")
        if codes:
            self.assertIn(err["code"], codes, f"{where}: {text[:300]}")
        else:
            self.assertEqual(err["code"], code, f"{where}: {text[:300]}")
        self.assertTrue(err["message"], f"{where}: empty message")
        if field is not None:
            fields = [field] if isinstance(field, str) else list(field)
            self.assertIn(err["field"], fields, f"{where}: {text[:300]}")
        return err


class ErrorTest(ErrorAssertions, DaemonTestCase):
    # Ten-agent races simulate and plan here (race_busy tests); on a loaded machine a request
    # queued behind their steps can wait past the default 10 s (seen in a CI rehearsal):
    # waiting is not what these tests check.
    config = {"limits": {"request_timeout_ms": 120000}}

    @classmethod
    def setUpClass(cls) -> None:
        super().setUpClass()
        cls.race_id = cls.client.create_race(track="hairpin", agents=GOOD_AGENTS)

    def tearDown(self) -> None:
        # The daemon keeps serving after every error.
        self.assertEqual(self.client.health()["status"], "ok")

    def race(self, **changes: Any) -> Dict[str, Any]:
        body: Dict[str, Any] = {"track": "hairpin", "agents": json.loads(json.dumps(GOOD_AGENTS))}
        body.update(changes)
        return body

    def plan_path(self, race_id: Optional[str] = None) -> str:
        return f"/api/v1/races/{race_id or self.race_id}/plan"

    def states(self, **over: Any) -> Dict[str, Any]:
        s: Dict[str, Any] = {"a0": list(HAIRPIN_GRID[0]), "a1": list(HAIRPIN_GRID[1])}
        s.update(over)
        return s

    # -- 400 malformed_json ---------------------------------------------------------------------

    def test_malformed_json(self):
        for body in ("{", "not json", '{"track": "hairpin",}', ""):
            with self.subTest(body=body):
                self.assertApiError(400, "malformed_json", "POST", "/api/v1/races", body,
                                    content_type="application/json")
        self.assertApiError(400, "malformed_json", "POST", self.plan_path(), '{"states": {',
                            content_type="application/json")
        self.assertApiError(400, "malformed_json", "POST", f"/api/v1/races/{self.race_id}/simulate",
                            "[1,", content_type="application/json")

    def test_nesting_deeper_than_32(self):
        deep = '{"states": ' + "[" * 40 + "]" * 40 + "}"
        self.assertApiError(400, "malformed_json", "POST", self.plan_path(), deep)
        deep = '{"x": ' + '{"y": ' * 40 + "1" + "}" * 40 + "}"
        self.assertApiError(400, "malformed_json", "POST", "/api/v1/races", deep)
        # 32 levels are fine for the parser (then the content is wrong, not the JSON).
        ok = '{"states": ' + "[" * 30 + "]" * 30 + "}"
        err = self.assertApiError(400, "invalid_type", "POST", self.plan_path(), ok,
                                  codes=["invalid_type", "wrong_size"])
        self.assertNotEqual(err["code"], "malformed_json")

    # -- 400 invalid_type -----------------------------------------------------------------------

    def test_invalid_type(self):
        cases = [
            (self.race(track=5), "track"),
            (self.race(agents="two"), "agents"),
            (self.race(agents=[GOOD_AGENTS[0], "a1"]), "agents[1]"),
            (self.race(agents=[GOOD_AGENTS[0], dict(GOOD_AGENTS[1], v_max="fast")]), "agents[1].v_max"),
            (self.race(agents=[dict(GOOD_AGENTS[0], id=7), GOOD_AGENTS[1]]), "agents[0].id"),
            (self.race(planner={"horizon": "five"}), "planner.horizon"),
            (self.race(planner={"warm_start": "yes"}), "planner.warm_start"),
            (self.race(simulation={"seed": "one"}), "simulation.seed"),
            (self.race(planner=[]), "planner"),
        ]
        for body, field in cases:
            with self.subTest(field=field):
                self.assertApiError(400, "invalid_type", "POST", "/api/v1/races", body, field)
        plan_cases = [
            ({"states": []}, "states"),
            ({"states": self.states(a0="x")}, "states.a0"),
            ({"states": self.states(a1=[1.3, -0.35, "fast", 0.0])}, "states.a1[2]"),
            ({"states": self.states(), "certify": "yes"}, "certify"),
            ({"states": self.states(), "ego": 1}, "ego"),
            ({"states": self.states(), "stamp": "now"}, "stamp"),
            ({"states": self.states(), "deadline_ms": "soon"}, "deadline_ms"),
        ]
        for body, field in plan_cases:
            with self.subTest(field=field):
                self.assertApiError(400, "invalid_type", "POST", self.plan_path(), body, field)
        self.assertApiError(400, "invalid_type", "POST", f"/api/v1/races/{self.race_id}/simulate",
                            {"action": "step", "realtime": "yes"}, "realtime")
        self.assertApiError(400, "invalid_type", "POST", f"/api/v1/races/{self.race_id}/simulate",
                            {"action": 3}, "action")

    # -- 400 unknown_field ----------------------------------------------------------------------

    def test_unknown_field(self):
        cases = [
            (self.race(colour="red"), "colour"),
            (self.race(agents=[dict(GOOD_AGENTS[0], colour="red"), GOOD_AGENTS[1]]), "agents[0].colour"),
            (self.race(planner={"horizon": 5, "speed": 3}), "planner.speed"),
            (self.race(simulation={"laps": 2}), "simulation.laps"),
        ]
        for body, field in cases:
            with self.subTest(field=field):
                self.assertApiError(400, "unknown_field", "POST", "/api/v1/races", body, field)
        self.assertApiError(400, "unknown_field", "POST", self.plan_path(),
                            {"states": self.states(), "horizon": 3}, "horizon")
        self.assertApiError(400, "unknown_field", "POST", f"/api/v1/races/{self.race_id}/simulate",
                            {"action": "step", "fast": True}, "fast")

    # -- 400 missing_field ----------------------------------------------------------------------

    def test_missing_field(self):
        no_track = self.race()
        del no_track["track"]
        no_agents = self.race()
        del no_agents["agents"]
        cases = [
            (no_track, "track"),
            (no_agents, "agents"),
            (self.race(agents=[GOOD_AGENTS[0], {"id": "a1"}]), "agents[1].model"),
            (self.race(agents=[{"model": "dubins"}, GOOD_AGENTS[1]]), "agents[0].id"),
        ]
        for body, field in cases:
            with self.subTest(field=field):
                self.assertApiError(400, "missing_field", "POST", "/api/v1/races", body, field)
        self.assertApiError(400, "missing_field", "POST", self.plan_path(), {"ego": "a0"}, "states")
        self.assertApiError(400, "missing_field", "POST", f"/api/v1/races/{self.race_id}/simulate",
                            {"realtime": False}, "action")

    # -- 400 not_finite -------------------------------------------------------------------------

    def test_not_finite(self):
        body = json.dumps({"states": self.states()}).replace("1.0, 0.0]}", "1e999, 0.0]}")
        self.assertIn("1e999", body)
        race = json.dumps(self.race()).replace('"v_max": 2.4', '"v_max": 1e999')
        cases = [
            ("plan 1e999", self.plan_path(), body, "states.a1[2]"),
            ("plan -1e400", self.plan_path(),
             '{"states": {"a0": [2.5, 0.35, 1.0, 0.0], "a1": [-1e400, -0.35, 1.0, 0.0]}}',
             "states.a1[0]"),
            ("race v_max 1e999", "/api/v1/races", race, "agents[0].v_max"),
        ]
        for name, path, text, field in cases:
            with self.subTest(name):
                self.assertApiError(400, "not_finite", "POST", path, text, field)
        # NaN and Infinity are not JSON: malformed or not_finite, never accepted.
        for token in ("NaN", "Infinity", "-Infinity"):
            body = '{"states": {"a0": [2.5, 0.35, %s, 0.0], "a1": [1.3, -0.35, 1.0, 0.0]}}' % token
            with self.subTest(token=token):
                self.assertApiError(400, "not_finite", "POST", self.plan_path(), body,
                                    codes=["not_finite", "malformed_json"])

    # -- 400 wrong_size -------------------------------------------------------------------------

    def test_wrong_size(self):
        self.assertApiError(400, "wrong_size", "POST", self.plan_path(),
                            {"states": self.states(a0=[2.5, 0.35, 1.0])}, "states.a0")
        self.assertApiError(400, "wrong_size", "POST", self.plan_path(),
                            {"states": self.states(a1=[1.3, -0.35, 1.0, 0.0, 0.0, 0.0])}, "states.a1")
        self.assertApiError(400, "wrong_size", "POST", "/api/v1/races",
                            self.race(agents=[dict(GOOD_AGENTS[0], initial_state=[1.0, 2.0]),
                                              GOOD_AGENTS[1]]),
                            "agents[0].initial_state")

    # -- 400 unknown_agent / duplicate_agent ----------------------------------------------------

    def test_unknown_agent(self):
        self.assertApiError(400, "unknown_agent", "POST", self.plan_path(),
                            {"states": self.states(nobody=[0.0, 0.0, 1.0, 0.0])}, "states.nobody")
        self.assertApiError(400, "unknown_agent", "POST", self.plan_path(),
                            {"states": self.states(), "ego": "nobody"}, "ego")

    def test_ego_without_state(self):
        err = self.assertApiError(400, "missing_field", "POST", self.plan_path(),
                                  {"states": {"a0": HAIRPIN_GRID[0]}, "ego": "a1"},
                                  codes=["missing_field", "unknown_agent"])
        self.assertIn(err["field"], ("states.a1", "ego"))

    def test_duplicate_agent(self):
        self.assertApiError(400, "duplicate_agent", "POST", "/api/v1/races",
                            self.race(agents=[GOOD_AGENTS[0], dict(GOOD_AGENTS[1], id="a0")]),
                            "agents[1].id")

    # -- 400 invalid_name -----------------------------------------------------------------------

    def test_invalid_name(self):
        for name in ("bad.name", "x" * 65, "sp%20ace", "semi%3Bcolon", "%C3%A9t%C3%A9"):
            with self.subTest(name=name):
                self.assertApiError(400, "invalid_name", "GET", f"/api/v1/tracks/{name}")
        for name in ("bad!name", "x" * 65, "a b", "../etc"):
            with self.subTest(upload=name):
                self.assertApiError(400, "invalid_name", "POST", "/api/v1/tracks", SQUARE_CSV,
                                    "name", content_type="text/csv", query={"name": name})
        self.assertApiError(400, "invalid_name", "POST", "/api/v1/tracks", SQUARE_CSV,
                            content_type="text/csv", query={"name": ""},
                            codes=["invalid_name", "invalid_query", "missing_field"])
        self.assertApiError(400, "missing_field", "POST", "/api/v1/tracks", SQUARE_CSV,
                            content_type="text/csv",
                            codes=["missing_field", "invalid_query", "invalid_name"])

    # -- 400 invalid_track ----------------------------------------------------------------------

    def test_invalid_track(self):
        for fname, line in (("malformed.csv", "line 5"), ("bad_number.csv", "line 4")):
            with open(os.path.join(DATA, fname)) as f:
                text = f.read()
            with self.subTest(file=fname):
                err = self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", text,
                                          content_type="text/csv", query={"name": "bad_" + fname[:3]})
                self.assertIn(line, err["message"])
        three = "0,0,1,1\n1,0,1,1\n2,0,1,1\n"
        self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", three,
                            content_type="text/csv", query={"name": "three"})
        spec = {"points": [[0, 0, 1, 1], [1, 0, 1, 1], [2, 0, 1, 1], [3, 0, 1, 1], [4, 0, 1, 1]],
                "colour": "red"}
        err = self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", json.dumps(spec),
                                  content_type="application/json", query={"name": "coloured"})
        self.assertIn("colour", err["message"])
        spec = {"points": [[0, 0, 1, 1], [1, 0, 1, 1], [2, 0, 1, 1], [3, "x", 1, 1]]}
        err = self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", json.dumps(spec),
                                  content_type="application/json", query={"name": "stringy"})
        self.assertIn("points[3][1]", err["message"] + err["field"])
        self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", '{"points": [',
                            content_type="application/json", query={"name": "broken"},
                            codes=["invalid_track", "malformed_json"])
        widths = SQUARE_CSV.replace("1.0,1.0\n", "-1.0,1.0\n", 1)
        self.assertApiError(400, "invalid_track", "POST", "/api/v1/tracks", widths,
                            content_type="text/csv", query={"name": "negwidth"})
        # None of them was stored.
        names = {t["name"] for t in self.client.tracks()}
        self.assertFalse(names & {"bad_mal", "bad_bad", "three", "coloured", "stringy", "broken",
                                  "negwidth"}, names)

    # -- 400 invalid_query ----------------------------------------------------------------------

    def test_invalid_query(self):
        path = f"/api/v1/races/{self.race_id}/log"
        for query, field in (({"from": "abc"}, "from"), ({"limit": "-1"}, "limit"),
                             ({"limit": "many"}, "limit"), ({"from": "-5"}, "from"),
                             ({"from": "1.5"}, "from")):
            with self.subTest(query=query):
                self.assertApiError(400, "invalid_query", "GET", path, query=query, field=field)

    # -- 404 / 405 ------------------------------------------------------------------------------

    def test_not_found(self):
        missing = "r000000000000"
        for method, path in (("GET", "/api/v1/nothing"), ("GET", "/api/v2/info"),
                             ("GET", "/api/v1/tracks/nosuchtrack"),
                             ("GET", f"/api/v1/races/{missing}"),
                             ("GET", "/api/v1/races/not-an-id"),
                             ("DELETE", f"/api/v1/races/{missing}"),
                             ("GET", f"/api/v1/races/{missing}/simulation"),
                             ("GET", f"/api/v1/races/{missing}/log"),
                             ("GET", f"/api/v1/races/{self.race_id}/nothing"),
                             ("GET", "/no-such-file.js")):
            with self.subTest(path=path):
                self.assertApiError(404, "not_found", method, path)
        self.assertApiError(404, "not_found", "POST", f"/api/v1/races/{missing}/plan",
                            {"states": self.states()})
        self.assertApiError(404, "not_found", "POST", f"/api/v1/races/{missing}/simulate",
                            {"action": "step"})
        self.assertApiError(404, "not_found", "POST", "/api/v1/races",
                            self.race(track="nosuchtrack"), "track")

    def test_static_files_stay_in_web_static(self):
        for path in ("/../README.md", "/%2e%2e/README.md", "/..%2fREADME.md",
                     "/%2e%2e/%2e%2e/etc/passwd"):
            with self.subTest(path=path):
                status, _, payload = self.client.request_raw("GET", path)
                self.assertIn(status, (400, 404), payload[:200])
                self.assertNotIn(b"RAPID", payload[:2000])

    def test_method_not_allowed(self):
        for method, path in (("PUT", "/api/v1/races"), ("PATCH", f"/api/v1/races/{self.race_id}"),
                             ("DELETE", "/api/v1/tracks/hairpin"), ("POST", "/healthz"),
                             ("POST", "/api/v1/info"), ("GET", self.plan_path()),
                             ("DELETE", "/api/v1/tracks"),
                             ("GET", f"/api/v1/races/{self.race_id}/simulate"),
                             ("POST", f"/api/v1/races/{self.race_id}/simulation"),
                             ("POST", f"/api/v1/races/{self.race_id}/log")):
            with self.subTest(method=method, path=path):
                self.assertApiError(405, "method_not_allowed", method, path,
                                    "{}" if method in ("POST", "PUT", "PATCH") else None)

    # -- 409 ------------------------------------------------------------------------------------

    def test_track_exists(self):
        self.client.upload_track("square_dup", SQUARE_CSV, "csv")
        self.assertApiError(409, "track_exists", "POST", "/api/v1/tracks", SQUARE_CSV,
                            content_type="text/csv", query={"name": "square_dup"})
        self.assertApiError(409, "track_exists", "POST", "/api/v1/tracks", SQUARE_CSV,
                            content_type="text/csv", query={"name": "hairpin"})

    def test_race_busy_plan_while_simulating(self):
        race_id = self.client.create_race(track="oval", agents=GOOD_AGENTS,
                                          simulation={"max_steps": 20000})
        self.client.start(race_id, realtime=True)
        try:
            self.assertApiError(409, "race_busy", "POST", self.plan_path(race_id),
                                {"states": {"a0": [0, -0.35, 1, 0], "a1": [1, 0.35, 1, 0]}})
        finally:
            self.client.stop(race_id)
        # Stopped: plans are served again.
        self.client.plan(race_id, {"a0": [0, -0.35, 1, 0], "a1": [-1.2, 0.35, 1, 0]})

    def test_race_busy_start_while_planning(self):
        # A slow request (10 RAPID agents, long horizon, on Ipopt: the slower solver) in flight,
        # then `start`.
        agents = [{"id": f"a{k}", "model": "dubins"} for k in range(10)]
        race_id = self.client.create_race(track="oval", agents=agents,
                                          planner={"horizon": 40, "max_iterations": 3000,
                                                   "solver": "ipopt"})
        grid = Track(self.client.track("oval")).grid(10, speed=2.0)
        states = {f"a{k}": grid[k] for k in range(10)}
        seen = []
        for attempt in range(6):
            worker = RapidClient(self.daemon.url)
            done = threading.Event()

            def slow() -> None:
                try:
                    worker.plan(race_id, states, ego="a0")
                except RapidError as exc:
                    seen.append(("plan", exc.code))
                finally:
                    done.set()

            t = threading.Thread(target=slow)
            t.start()
            time.sleep(0.05 + 0.05 * attempt)
            try:
                answer = self.client.start(race_id)
                seen.append(("start", "ok"))
            except RapidError as exc:
                seen.append(("start", exc.code))
                if exc.code == "race_busy" and not done.is_set():
                    self.assertEqual(exc.status, 409)
                    t.join(120)
                    worker.close()
                    return
            else:
                del answer
            t.join(120)
            worker.close()
            try:
                self.client.stop(race_id)
            except RapidError:
                pass
            self.client.reset(race_id)
        self.fail(f"never saw 409 race_busy for start with a plan in flight: {seen}")

    # -- 413 / 415 ------------------------------------------------------------------------------

    def test_body_too_large(self):
        limit = int(self.client.info().get("limits", {}).get("max_body_bytes", 1 << 20))
        path = os.path.join(self.daemon.workdir, "big.json")
        with open(path, "w") as f:
            f.write('{"track": "hairpin", "pad": "' + "x" * (limit + 10) + '"}')
        csv_path = os.path.join(self.daemon.workdir, "big.csv")
        with open(csv_path, "w") as f:
            line = "0.000000000,0.000000000,1.000000000,1.000000000\n"
            f.write(line * (limit // len(line) + 2))
        for name, route, data, ctype in (("race", "/api/v1/races", path, "application/json"),
                                         ("track", "/api/v1/tracks?name=huge", csv_path, "text/csv"),
                                         ("plan", self.plan_path(), path, "application/json")):
            with self.subTest(name):
                code, text, _ = curl(self.daemon, "POST", route, data_file=data, content_type=ctype)
                self.assertEqual(code, 413, text[:300])
                self.assertEqual(json.loads(text)["error"]["code"], "body_too_large")
        with self.subTest("python client, 4 MiB"):
            self.assertApiError(413, "body_too_large", "POST", "/api/v1/races",
                                b'{"pad": "' + b"x" * (4 << 20) + b'"}', content_type="application/json")
        # Just under the limit is parsed (and is then a wrong field, not a 413).
        under = os.path.join(self.daemon.workdir, "under.json")
        with open(under, "w") as f:
            f.write('{"track": "hairpin", "pad": "' + "x" * (limit - 100) + '"}')
        code, text, _ = curl(self.daemon, "POST", "/api/v1/races", data_file=under)
        self.assertEqual(code, 400, text[:300])
        self.assertIn(json.loads(text)["error"]["code"], ("unknown_field", "missing_field"))

    def test_unsupported_media_type(self):
        for ctype in ("text/plain", "application/xml", "image/png"):
            with self.subTest(ctype=ctype):
                self.assertApiError(415, "unsupported_media_type", "POST", "/api/v1/tracks",
                                    SQUARE_CSV, content_type=ctype, query={"name": "typed"})
        self.assertApiError(415, "unsupported_media_type", "POST", "/api/v1/tracks", SQUARE_CSV,
                            query={"name": "untyped"}, content_type="")

    # -- 422 out_of_range / implausible_state ---------------------------------------------------

    def test_out_of_range(self):
        info = self.client.info()
        limits = info.get("limits", {})
        max_h = int(limits.get("max_horizon", 50))
        max_agents = int(limits.get("max_agents", 10))
        many = [{"id": f"a{k}", "model": "dubins"} for k in range(max_agents + 1)]
        cases = [
            (self.race(planner={"horizon": 0}), "planner.horizon"),
            (self.race(planner={"horizon": max_h + 1}), "planner.horizon"),
            (self.race(planner={"dt": 0.001}), "planner.dt"),
            (self.race(planner={"dt": 2.0}), "planner.dt"),
            (self.race(agents=many), "agents"),
            (self.race(agents=[]), "agents"),
            (self.race(agents=[dict(GOOD_AGENTS[0], model="boat"), GOOD_AGENTS[1]]), "agents[0].model"),
            (self.race(agents=[GOOD_AGENTS[0], dict(GOOD_AGENTS[1], planner="magic")]), "agents[1].planner"),
            (self.race(agents=[dict(GOOD_AGENTS[0], v_max=-1.0), GOOD_AGENTS[1]]), "agents[0].v_max"),
            (self.race(agents=[dict(GOOD_AGENTS[0], radius=-0.1), GOOD_AGENTS[1]]), "agents[0].radius"),
            (self.race(agents=[dict(GOOD_AGENTS[0], a_min=1.0), GOOD_AGENTS[1]]), "agents[0].a_min"),
            (self.race(planner={"d_min": -0.3}), "planner.d_min"),
            (self.race(planner={"max_iterations": 0}), "planner.max_iterations"),
            (self.race(planner={"solver": "mumps"}), "planner.solver"),
        ]
        for body, field in cases:
            with self.subTest(field=field, body=json.dumps(body)[:120]):
                self.assertApiError(422, "out_of_range", "POST", "/api/v1/races", body, field)

    def test_implausible_state(self):
        far = {"states": self.states(a0=[1000.0, 0.35, 1.0, 0.0])}
        err = self.assertApiError(422, "implausible_state", "POST", self.plan_path(), far)
        self.assertTrue(err["field"].startswith("states.a0"), err)
        fast = {"states": self.states(a1=[1.3, -0.35, 50.0, 0.0])}
        err = self.assertApiError(422, "implausible_state", "POST", self.plan_path(), fast)
        self.assertTrue(err["field"].startswith("states.a1"), err)
        # Slightly off the track (within the margin) is plausible: 200, a fallback.
        ans = self.client.plan(self.race_id, self.states(a0=[2.5, 1.5, 1.0, 0.0]))
        self.assertIn(ans["status"], ("solved_relaxed", "fallback_iterate", "fallback_shifted",
                                      "fallback_brake", "solved"))

    # -- HTTP-level errors ----------------------------------------------------------------------

    def raw(self, data: bytes, timeout: float = 10.0) -> bytes:
        """Sends raw bytes on a new connection; returns everything read until the daemon closes
        or ``timeout``."""
        import socket

        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=timeout) as s:
            s.sendall(data)
            chunks = []
            try:
                while True:
                    b = s.recv(65536)
                    if not b:
                        break
                    chunks.append(b)
                    if b"\r\n\r\n" in b"".join(chunks):
                        head, _, rest = b"".join(chunks).partition(b"\r\n\r\n")
                        m = re.search(rb"(?i)content-length:\s*(\d+)", head)
                        if m and len(rest) >= int(m.group(1)):
                            break
            except OSError:
                pass
        return b"".join(chunks)

    def raw_error(self, data: bytes) -> "tuple[int, Dict[str, Any]]":
        answer = self.raw(data)
        self.assertTrue(answer.startswith(b"HTTP/1.1 "), answer[:200])
        status = int(answer.split(b" ")[1])
        body = answer.partition(b"\r\n\r\n")[2]
        return status, json.loads(body)["error"]

    def test_malformed_request(self):
        for data in (b"GARBAGE\r\n\r\n", b"GET / HTTP/9.9\r\nHost: x\r\n\r\n",
                     b"GET /healthz HTTP/1.1\r\nno colon here\r\n\r\n"):
            with self.subTest(data=data):
                status, err = self.raw_error(data)
                self.assertEqual((status, err["code"]), (400, "malformed_request"), err)

    def test_header_too_large(self):
        data = (b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"y" * (17 * 1024) +
                b"\r\n\r\n")
        status, err = self.raw_error(data)
        self.assertEqual((status, err["code"]), (431, "header_too_large"), err)
        # 8 KiB of headers are fine.
        answer = self.raw(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"y" * 8192 +
                          b"\r\nConnection: close\r\n\r\n")
        self.assertTrue(answer.startswith(b"HTTP/1.1 200"), answer[:200])

    def test_upgrade_required_on_plain_get_of_the_stream(self):
        self.assertApiError(426, "upgrade_required", "GET", f"/api/v1/races/{self.race_id}/stream")

    # -- after all of it ------------------------------------------------------------------------

    def test_zz_still_serves(self):
        ans = self.client.plan(self.race_id, self.states())
        self.assertEqual(ans["ego"], "a0")
        self.assertEqual(len(ans["plans"]["a0"]["controls"]), 5)
        self.assertIn(self.race_id, [r["race_id"] for r in self.client.races()])


class LimitErrorTest(ErrorAssertions, unittest.TestCase):
    """Errors that need small limits: 429 too_many_requests (queue_per_race 1), 503 overloaded
    (max_connections 8), from a config file (--config)."""

    @classmethod
    def setUpClass(cls) -> None:
        cls.daemon = Daemon(config={"limits": {"queue_per_race": 1, "max_connections": 8,
                                              "request_timeout_ms": 1000}})
        try:
            cls.daemon.start()
        except BaseException as exc:
            text = cls.daemon.stderr_tail()
            cls.daemon.close()
            raise unittest.SkipTest(f"daemon refused the config {{'limits': ...}}: {exc}\n{text}")
        cls.client = cls.daemon.client()

    @classmethod
    def tearDownClass(cls) -> None:
        cls.client.close()
        cls.daemon.close()

    def test_config_is_reported(self):
        limits = self.client.info()["limits"]
        self.assertEqual(limits["queue_per_race"], 1, limits)
        self.assertEqual(limits["max_connections"], 8, limits)

    def test_request_timeout(self):
        import socket

        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=15) as s:
            s.sendall(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 100\r\n\r\n{\"track\":")
            data = b""
            try:
                while True:
                    b = s.recv(65536)
                    if not b:
                        break
                    data += b
            except OSError:
                pass
        self.assertTrue(data.startswith(b"HTTP/1.1 408"), data[:300])
        self.assertEqual(json.loads(data.partition(b"\r\n\r\n")[2])["error"]["code"], "request_timeout")
        self.assertEqual(self.client.health()["status"], "ok")

    def test_too_many_requests(self):
        # Slow plans (Ipopt, 6 agents, horizon 30) so that requests pile up.
        agents = [{"id": f"a{k}", "model": "dubins"} for k in range(6)]
        race_id = self.client.create_race(track="oval", agents=agents,
                                          planner={"horizon": 30, "solver": "ipopt"})
        grid = Track(self.client.track("oval")).grid(6, speed=2.0)
        states = {f"a{k}": grid[k] for k in range(6)}
        results = []
        retry_after: List[Any] = []
        lock = threading.Lock()

        def one() -> None:
            c = RapidClient(self.daemon.url)
            try:
                c.plan(race_id, states, ego="a0")
                r: Any = 200
            except RapidError as exc:
                r = (exc.status, exc.code)
                if exc.status == 429:
                    with lock:
                        retry_after.append(exc.retry_after_ms)
            except OSError as exc:
                r = ("oserror", repr(exc))
            finally:
                c.close()
            with lock:
                results.append(r)

        threads = [threading.Thread(target=one) for _ in range(5)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        self.assertIn((429, "too_many_requests"), results, results)
        self.assertIn(200, results, results)
        # Every refusal says when to retry (the worker's queue times its time per plan).
        self.assertTrue(all(isinstance(r, float) and r >= 1 for r in retry_after), retry_after)
        self.assertEqual(self.client.health()["status"], "ok")

    def test_overloaded_too_many_connections(self):
        import socket

        socks = []
        try:
            for _ in range(16):
                s = socket.create_connection(("127.0.0.1", self.daemon.port), timeout=5)
                socks.append(s)
            time.sleep(0.3)
            c = RapidClient(self.daemon.url, timeout=10)
            try:
                status, headers, payload = c.request_raw("GET", "/api/v1/info")
                self.assertEqual(status, 503, payload[:200])
                self.assertEqual(json.loads(payload)["error"]["code"], "overloaded")
                self.assertEqual(json.loads(payload)["error"]["retry_after_ms"], 1000)
                self.assertEqual({k.lower(): v for k, v in headers.items()}.get("retry-after"),
                                 "1", headers)
            except (ConnectionError, OSError) as exc:
                self.fail(f"connection over max_connections was not answered 503: {exc!r}")
            finally:
                c.close()
        finally:
            for s in socks:
                s.close()
        time.sleep(0.5)
        self.assertEqual(self.client.health()["status"], "ok")


class TokenTest(ErrorAssertions, unittest.TestCase):
    """401 unauthorized: a daemon with a bearer token refuses mutating routes without it."""

    TOKEN = "s3cret-token"

    @classmethod
    def setUpClass(cls) -> None:
        help_text = serve_help()
        if "--token" in help_text:
            cls.daemon = Daemon(args=["--token", cls.TOKEN])
        else:
            cls.daemon = Daemon(env={"RAPID_TOKEN": cls.TOKEN})
        try:
            cls.daemon.start()
        except BaseException as exc:
            cls.daemon.close()
            raise unittest.SkipTest(f"no way found to give the daemon a token: {exc}")
        cls.client = cls.daemon.client()
        cls.authed = cls.daemon.client(token=cls.TOKEN)

    @classmethod
    def tearDownClass(cls) -> None:
        cls.client.close()
        cls.authed.close()
        cls.daemon.close()

    def test_unauthorized(self):
        # Reads need no token.
        self.client.health()
        self.client.tracks()
        self.assertApiError(401, "unauthorized", "POST", "/api/v1/races",
                            {"track": "hairpin", "agents": GOOD_AGENTS})
        race_id = self.authed.create_race(track="hairpin", agents=GOOD_AGENTS)
        self.assertApiError(401, "unauthorized", "POST", f"/api/v1/races/{race_id}/plan",
                            {"states": {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}})
        self.assertApiError(401, "unauthorized", "DELETE", f"/api/v1/races/{race_id}")
        self.assertApiError(401, "unauthorized", "POST", "/api/v1/tracks", SQUARE_CSV,
                            content_type="text/csv", query={"name": "sq"})
        wrong = RapidClient(self.daemon.url, token="wrong")
        try:
            with self.assertRaises(RapidError) as ctx:
                wrong.create_race(track="hairpin", agents=GOOD_AGENTS)
            self.assertEqual((ctx.exception.status, ctx.exception.code), (401, "unauthorized"))
        finally:
            wrong.close()
        self.authed.plan(race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]})
        self.authed.delete_race(race_id)

    @unittest.skipUnless(have_websocket(), "no websocket module")
    def test_websocket_plans_need_the_token_watching_does_not(self):
        import websocket

        race_id = self.authed.create_race(track="hairpin", agents=GOOD_AGENTS)
        states = {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]}
        with self.client.stream(race_id) as ws:
            with self.assertRaises(RapidError) as ctx:
                ws.plan(states)
            self.assertEqual(ctx.exception.code, "unauthorized")
            it = ws.watch(from_seq=0, timeout=10)
            with self.assertRaises(RapidError):  # answered in order: the watch is on
                ws.plan(states)
            self.authed.plan(race_id, states, stamp=3.0)
            msg = next(it)
            self.assertEqual((msg["type"], msg["request"]["stamp"]), ("plan_served", 3.0))
        with self.authed.stream(race_id) as ws:
            self.assertEqual(ws.plan(states)["type"], "plan")
        # Browsers: ?token= on the upgrade.
        url = f"ws://127.0.0.1:{self.daemon.port}/api/v1/races/{race_id}/stream?token={self.TOKEN}"
        conn = websocket.create_connection(url, timeout=30)
        try:
            conn.send(json.dumps({"type": "plan", "id": 1, "states": states}))
            msg = json.loads(conn.recv())
            self.assertEqual((msg["type"], msg["id"]), ("plan", 1), msg)
        finally:
            conn.close()



class ProtectReadsTest(ErrorAssertions, unittest.TestCase):
    """--protect-reads (or "protect_reads": true in the config): with a token, reads need it
    too; only /healthz, /api/v1/info, /api/v1/openapi.json and the dashboard's files stay open."""

    TOKEN = "r3ads-too"

    @classmethod
    def setUpClass(cls) -> None:
        cls.daemon = Daemon(args=["--token", cls.TOKEN, "--protect-reads"])
        cls.daemon.start()
        cls.client = cls.daemon.client()
        cls.authed = cls.daemon.client(token=cls.TOKEN)
        cls.race_id = cls.authed.create_race(track="hairpin", agents=GOOD_AGENTS)
        cls.authed.plan(cls.race_id, {"a0": HAIRPIN_GRID[0], "a1": HAIRPIN_GRID[1]})

    @classmethod
    def tearDownClass(cls) -> None:
        cls.client.close()
        cls.authed.close()
        cls.daemon.close()

    READS = ["/api/v1/races", "/api/v1/races/{id}", "/api/v1/races/{id}/log",
             "/api/v1/races/{id}/simulation", "/api/v1/tracks", "/api/v1/tracks/hairpin",
             "/metrics"]

    def test_reads_need_the_token(self):
        for route in self.READS:
            path = route.replace("{id}", self.race_id)
            with self.subTest(path=path):
                err = self.assertApiError(401, "unauthorized", "GET", path)
                self.assertIn("protects reads", err["message"])
                status, headers, _ = self.client.request_raw("GET", path)
                self.assertEqual(headers.get("www-authenticate"), "Bearer")
                status, _, payload = self.authed.request_raw("GET", path)
                self.assertEqual(status, 200, payload[:300])
                status, _, payload = self.client.request_raw("GET", path,
                                                             query={"token": self.TOKEN})
                self.assertEqual(status, 200, payload[:300])
                status, _, _ = self.client.request_raw("GET", path, query={"token": "wrong"})
                self.assertEqual(status, 401)
        # Writes still need it, of course.
        self.assertApiError(401, "unauthorized", "DELETE", f"/api/v1/races/{self.race_id}")

    def test_what_stays_open(self):
        self.assertEqual(self.client.health()["status"], "ok")
        info = self.client.info()
        self.assertTrue(info["token_required"])
        self.assertTrue(info["reads_protected"])
        self.assertIn("paths", self.client.openapi())
        status, _, payload = self.client.request_raw("GET", "/")
        self.assertEqual(status, 200)
        self.assertIn(b"<html", payload[:500].lower())

    @unittest.skipUnless(have_websocket(), "no websocket module")
    def test_the_stream_needs_the_token_before_the_upgrade(self):
        import websocket

        url = f"ws://127.0.0.1:{self.daemon.port}/api/v1/races/{self.race_id}/stream"
        with self.assertRaises(websocket.WebSocketBadStatusException) as ctx:
            websocket.create_connection(url, timeout=30)
        self.assertEqual(ctx.exception.status_code, 401)
        conn = websocket.create_connection(url + "?token=" + self.TOKEN, timeout=30)
        try:
            conn.send(json.dumps({"type": "watch", "id": 1, "from": 1}))
            msg = json.loads(conn.recv())
            self.assertEqual(msg.get("replay"), True, msg)
        finally:
            conn.close()

    def test_protect_reads_without_a_token_is_refused_at_start(self):
        import subprocess
        import tempfile

        binary = find_binary()
        with tempfile.TemporaryDirectory() as state:
            env = {k: v for k, v in os.environ.items() if k != "RAPID_TOKEN"}
            out = subprocess.run([binary, "serve", "--listen", "127.0.0.1:0", "--state-dir", state,
                                  "--protect-reads"], capture_output=True, text=True, timeout=60,
                                 env=env)
        self.assertEqual(out.returncode, 2, out.stdout + out.stderr)
        self.assertIn("protect_reads needs a bearer token", out.stdout + out.stderr)

    def test_from_the_config_file(self):
        with Daemon(config={"protect_reads": True}, args=["--token", self.TOKEN]) as d:
            c = d.client()
            try:
                self.assertTrue(c.info()["reads_protected"])
                with self.assertRaises(RapidError) as ctx:
                    c.races()
                self.assertEqual((ctx.exception.status, ctx.exception.code), (401, "unauthorized"))
            finally:
                c.close()
        with Daemon(args=["--token", self.TOKEN]) as d:  # the default: reads open
            c = d.client()
            try:
                self.assertFalse(c.info()["reads_protected"])
                c.races()
            finally:
                c.close()


if __name__ == "__main__":
    unittest.main()


class SpecDetailTest(ErrorAssertions, DaemonTestCase):
    """Boundaries of the documented rules: names, ids, the plausibility margins, deadlines."""

    def test_race_ids_are_r_and_12_hex_digits(self):
        self.client.create_race(track="hairpin", agents=GOOD_AGENTS)
        ids = [r["race_id"] for r in self.client.races()]
        bad = [i for i in ids if i != "demo" and not re.fullmatch(r"r[0-9a-f]{12}", i)]
        self.assertFalse(bad, f"race ids not r + 12 hex digits: {bad}")

    def test_demo_race(self):
        # A fresh state directory: the built-in demo race, RAPID 2.4 vs reactive 2.5 on hairpin.
        races = {r["race_id"]: r for r in self.client.races()}
        self.assertIn("demo", races)
        d = self.client.race("demo")["definition"]
        self.assertEqual(d["track"], "hairpin")
        self.assertEqual([(a["planner"], a["v_max"]) for a in d["agents"]],
                         [("rapid", 2.4), ("reactive", 2.5)])
        with Daemon(args=["--demo", "off"]) as off:
            c = off.client()
            self.assertEqual(c.races(), [])
            c.close()

    def test_track_name_of_64_characters(self):
        name = "A-z_0" + "x" * 59
        self.assertEqual(len(name), 64)
        self.assertEqual(self.client.upload_track(name, SQUARE_CSV, "csv"), {"name": name})
        self.assertEqual(self.client.track(name)["name"], name)

    def test_agent_id_must_be_a_plain_identifier(self):
        for bad in ("a b", "x" * 65, "", "é"):
            with self.subTest(id=bad):
                body = {"track": "hairpin", "agents": [dict(GOOD_AGENTS[0], id=bad), GOOD_AGENTS[1]]}
                status, _, payload = self.client.request_raw("POST", "/api/v1/races", json.dumps(body),
                                                             "application/json")
                self.assertEqual(status, 400, payload[:300])
                self.assertEqual(json.loads(payload)["error"]["field"], "agents[0].id")

    def test_state_margin_and_max_speed_boundaries(self):
        race_id = self.client.create_race(track="hairpin", agents=GOOD_AGENTS)
        limits = self.client.info()["limits"]
        margin, vmax = float(limits["state_margin_m"]), float(limits["max_speed"])
        xmin, ymin, xmax, ymax = self.client.track("hairpin")["bbox"]
        path = f"/api/v1/races/{race_id}/plan"
        other = HAIRPIN_GRID[1]
        inside = [xmax + margin - 0.5, 0.0, 1.0, 0.0]
        ans = self.client.plan(race_id, {"a0": inside, "a1": other})
        self.assertTrue(ans["fallback"], ans["status"])
        for name, state in (("beyond xmax", [xmax + margin + 0.5, 0.0, 1.0, 0.0]),
                            ("below ymin", [5.0, ymin - margin - 0.5, 1.0, 0.0]),
                            ("speed", [2.5, 0.35, vmax + 0.5, 0.0]),
                            ("reverse speed", [2.5, 0.35, -(vmax + 0.5), 0.0])):
            with self.subTest(name):
                err = self.assertApiError(422, "implausible_state", "POST", path,
                                          {"states": {"a0": state, "a1": other}})
                self.assertTrue(err["field"].startswith("states.a0"), err)
        ans = self.client.plan(race_id, {"a0": [2.5, 0.35, vmax - 0.5, 0.0], "a1": other})
        self.assertIn("status", ans)

    def test_deadline_override_gives_a_time_limit_fallback(self):
        agents = [{"id": f"a{k}", "model": "dubins"} for k in range(6)]
        race_id = self.client.create_race(track="oval", agents=agents, planner={"horizon": 20})
        grid = Track(self.client.track("oval")).grid(6, speed=2.0)
        states = {f"a{k}": grid[k] for k in range(6)}
        ans = self.client.plan(race_id, states, deadline_ms=0.01)
        self.assertTrue(ans["fallback"], ans["status"])
        self.assertEqual(ans["reason"], "time_limit")
        self.assertNotEqual(ans["status"], "solved")
        self.assertEqual(len(ans["plans"]["a0"]["states"]), 21)

    @unittest.skipUnless(have_websocket(), "no websocket module")
    def test_websocket_plan_refused_while_simulating(self):
        race_id = self.client.create_race(track="oval", agents=GOOD_AGENTS,
                                          simulation={"max_steps": 20000})
        with self.client.stream(race_id) as ws:
            self.client.start(race_id, realtime=True)
            try:
                with self.assertRaises(RapidError) as ctx:
                    ws.plan({"a0": [0, -0.35, 1, 0], "a1": [-1.2, 0.35, 1, 0]})
                self.assertEqual(ctx.exception.code, "race_busy")
            finally:
                self.client.stop(race_id)

    @unittest.skipUnless(have_websocket(), "no websocket module")
    def test_websocket_unknown_field(self):
        race_id = self.client.create_race(track="hairpin", agents=GOOD_AGENTS)
        with self.client.stream(race_id) as ws:
            ws.send({"type": "plan", "id": 4, "states": {"a0": HAIRPIN_GRID[0]}, "colour": 1})
            msg = ws.recv(timeout=10)
            self.assertEqual((msg["type"], msg.get("id")), ("error", 4), msg)
            self.assertEqual(msg["error"]["code"], "unknown_field")
            self.assertEqual(msg["error"]["field"], "colour")
