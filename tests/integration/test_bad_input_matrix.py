"""The bad-input matrix: malformed and hostile requests, one row each, against one daemon that
requires a token; every row gets its documented status and error code (docs/api.md), and the
daemon serves normally afterwards (a closed loop of plans, a new race, its log).

Rows are sent on raw sockets (http.client for well-formed HTTP, a socket for the rest), so the
requests are exactly what a hostile client would send, not what a client library would allow.
"""
from __future__ import annotations

import http.client
import json
import socket
import time
import unittest
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Union

from checks import HAIRPIN_GRID
from harness import TIMEOUT_SCALE, Daemon, RapidClient

TOKEN = "matrix-token-0123456789"
AGENTS = [{"id": "a0", "model": "dubins", "v_max": 2.4},
          {"id": "a1", "model": "dubins", "v_max": 2.5, "planner": "reactive"}]
GRID = {"a0": list(HAIRPIN_GRID[0]), "a1": list(HAIRPIN_GRID[1])}


def race(**changes: Any) -> str:
    body: Dict[str, Any] = {"track": "hairpin", "agents": json.loads(json.dumps(AGENTS))}
    body.update(changes)
    return json.dumps(body)


def agents_with(index: int, **changes: Any) -> List[Dict[str, Any]]:
    out = json.loads(json.dumps(AGENTS))
    out[index].update(changes)
    return out


def plan(**changes: Any) -> str:
    body: Dict[str, Any] = {"states": json.loads(json.dumps(GRID))}
    body.update(changes)
    return json.dumps(body)


def states(**changes: Any) -> Dict[str, Any]:
    s = json.loads(json.dumps(GRID))
    s.update(changes)
    return s


def nested(depth: int) -> str:
    return '{"track": ' + "[" * depth + "]" * depth + "}"


class Row(NamedTuple):
    name: str
    method: str
    path: str  # {race} is replaced by a race of the daemon
    body: Union[str, bytes, None]
    status: int
    code: Optional[str]  # None: a 200 whose JSON is checked by `check`
    field: Optional[str] = None
    token: Optional[str] = TOKEN
    content_type: str = "application/json"
    raw: Optional[bytes] = None  # sent as is on a socket instead (path/body unused)
    check: Optional[Callable[[Dict[str, Any]], Optional[str]]] = None  # None if fine, else why


def fallback_named(answer: Dict[str, Any]) -> Optional[str]:
    if answer.get("fallback") is not True:
        return f"expected a fallback plan, got fallback={answer.get('fallback')!r}"
    if not answer.get("status") or answer.get("status") == "solved":
        return f"the status must name why: {answer.get('status')!r}"
    if "a0" not in answer.get("plans", {}):
        return "no plan for the ego"
    return None


GET_LOG = "/api/v1/races/{race}/log"
PLAN = "/api/v1/races/{race}/plan"
RACES = "/api/v1/races"
BIG = 1 << 20  # limits.max_body_bytes, asserted against /api/v1/info below

ROWS: List[Row] = [
    # -- malformed JSON ---------------------------------------------------------------------------
    Row("truncated JSON", "POST", RACES, '{"track": "hairpin",', 400, "malformed_json"),
    Row("not JSON at all", "POST", RACES, "track=hairpin", 400, "malformed_json"),
    Row("empty body", "POST", RACES, "", 400, "malformed_json"),
    Row("trailing garbage", "POST", RACES, race() + " xyz", 400, "malformed_json"),
    Row("NaN literal", "POST", PLAN, '{"states": {"a0": [NaN, 0, 0, 0]}}', 400, "malformed_json"),
    Row("Infinity literal", "POST", PLAN, '{"stamp": Infinity}', 400, "malformed_json"),
    Row("invalid UTF-8", "POST", RACES, b'{"track": "\xff\xfe"}', 400, "malformed_json"),
    Row("nesting 33 deep", "POST", RACES, nested(33), 400, "malformed_json"),
    Row("nesting 100000 deep", "POST", RACES, nested(100000), 400, "malformed_json"),
    Row("a JSON array, not an object", "POST", RACES, "[1, 2, 3]", 400, "invalid_type"),
    # -- huge numbers, NaN, infinities ---------------------------------------------------------
    Row("1e400 in a state", "POST", PLAN,
        '{"states": {"a0": [1e400, 0, 0, 0], "a1": %s}}' % json.dumps(GRID["a1"]), 400,
        "not_finite", "states.a0[0]"),
    Row("-1e999 stamp", "POST", PLAN, plan().replace("{", '{"stamp": -1e999, ', 1), 400,
        "not_finite", "stamp"),
    Row("1e400 horizon", "POST", RACES, race().replace("{", '{"planner": {"horizon": 1e400}, ', 1),
        400, "not_finite", "planner.horizon"),
    Row("30-digit integer dt", "POST", RACES,
        race().replace("{", '{"planner": {"dt": 123456789012345678901234567890}, ', 1), 422,
        "out_of_range", "planner.dt"),
    # -- wrong types ----------------------------------------------------------------------------
    Row("track is a number", "POST", RACES, race(track=5), 400, "invalid_type", "track"),
    Row("agents is a string", "POST", RACES, race(agents="a0,a1"), 400, "invalid_type", "agents"),
    Row("v_max is a string", "POST", RACES, race(agents=agents_with(0, v_max="fast")), 400,
        "invalid_type", "agents[0].v_max"),
    Row("horizon is a bool", "POST", RACES, race(planner={"horizon": True}), 400, "invalid_type",
        "planner.horizon"),
    Row("certify is a string", "POST", PLAN, plan(certify="yes"), 400, "invalid_type", "certify"),
    Row("stamp is a string", "POST", PLAN, plan(stamp="now"), 400, "invalid_type", "stamp"),
    Row("states is an array", "POST", PLAN, plan(states=[[0, 0, 0, 0]]), 400, "invalid_type",
        "states"),
    Row("a state entry is a string", "POST", PLAN, plan(states=states(a1=[0, 0, "1", 0])), 400,
        "invalid_type", "states.a1[2]"),
    # -- wrong lengths ----------------------------------------------------------------------------
    Row("state of 3", "POST", PLAN, plan(states=states(a0=[0, 0, 0])), 400, "wrong_size",
        "states.a0"),
    Row("state of 5", "POST", PLAN, plan(states=states(a0=[0, 0, 0, 0, 0])), 400, "wrong_size",
        "states.a0"),
    Row("empty state", "POST", PLAN, plan(states=states(a1=[])), 400, "wrong_size", "states.a1"),
    # -- unknown, missing and duplicate ids and fields -------------------------------------------
    Row("unknown top-level field", "POST", RACES, race(colour="red"), 400, "unknown_field",
        "colour"),
    Row("unknown planner field", "POST", RACES, race(planner={"turbo": 1}), 400, "unknown_field",
        "planner.turbo"),
    Row("unknown agent in states", "POST", PLAN, plan(states=states(zz=[0, 0, 0, 0])), 400,
        "unknown_agent", "states.zz"),
    Row("ego that is no agent", "POST", PLAN, plan(ego="nobody"), 400, "unknown_agent", "ego"),
    Row("no states", "POST", PLAN, json.dumps({"stamp": 1.0}), 400, "missing_field", "states"),
    Row("no track", "POST", RACES, json.dumps({"agents": AGENTS}), 400, "missing_field", "track"),
    Row("duplicate agent ids", "POST", RACES, race(agents=agents_with(1, id="a0")), 400,
        "duplicate_agent", "agents[1].id"),
    Row("agent id with a slash", "POST", RACES, race(agents=agents_with(1, id="a/1")), 400,
        "invalid_name", "agents[1].id"),
    # -- definitions out of range ------------------------------------------------------------------
    Row("horizon 0", "POST", RACES, race(planner={"horizon": 0}), 422, "out_of_range",
        "planner.horizon"),
    Row("horizon a million", "POST", RACES, race(planner={"horizon": 1000000}), 422,
        "out_of_range", "planner.horizon"),
    Row("dt negative", "POST", RACES, race(planner={"dt": -0.1}), 422, "out_of_range",
        "planner.dt"),
    Row("no agents", "POST", RACES, race(agents=[]), 422, "out_of_range", "agents"),
    Row("500 agents", "POST", RACES,
        race(agents=[{"id": f"x{k}", "model": "dubins"} for k in range(500)]), 422,
        "out_of_range", "agents"),
    Row("unknown model", "POST", RACES, race(agents=agents_with(0, model="submarine")), 422,
        "out_of_range", "agents[0].model"),
    Row("unknown planner", "POST", RACES, race(agents=agents_with(1, planner="magic")), 422,
        "out_of_range", "agents[1].planner"),
    Row("unknown track", "POST", RACES, race(track="nowhere"), 404, "not_found", "track"),
    # -- implausible and infeasible states ---------------------------------------------------------
    Row("a state 1 km away", "POST", PLAN, plan(states=states(a1=[1000.0, 0, 0, 0])), 422,
        "implausible_state", "states.a1"),
    Row("a speed of 1000 m/s", "POST", PLAN,
        plan(states=states(a0=[GRID["a0"][0], GRID["a0"][1], 1000.0, GRID["a0"][3]])), 422,
        "implausible_state", "states.a0[2]"),
    Row("agents overlapping", "POST", PLAN, plan(states=states(a1=list(GRID["a0"]))), 200, None,
        check=fallback_named),
    Row("a start just off the track", "POST", PLAN,
        plan(states=states(a0=[GRID["a0"][0], GRID["a0"][1] + 1.9, 0.0, GRID["a0"][3]])), 200,
        None, check=fallback_named),
    # -- sizes and timing --------------------------------------------------------------------------
    Row("a body over the limit (Content-Length)", "POST", RACES,
        '{"pad": "' + "x" * (BIG + 16) + '"}', 413, "body_too_large"),
    Row("a chunked body over the limit", "", "", None, 413, "body_too_large",
        raw=(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
             TOKEN.encode() + b"\r\nContent-Type: application/json\r\n"
             b"Transfer-Encoding: chunked\r\n\r\n" +
             b"".join(b"10000\r\n" + b"x" * 0x10000 + b"\r\n" for _ in range(20)) +
             b"0\r\n\r\n")),
    Row("headers over 16 KiB", "", "", None, 431, "header_too_large",
        raw=b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"p" * 20000 + b"\r\n\r\n"),
    Row("a body that never arrives (slow client)", "", "", None, 408, "request_timeout",
        raw=(b"POST /api/v1/races HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " +
             TOKEN.encode() + b"\r\nContent-Type: application/json\r\n"
             b"Content-Length: 200\r\n\r\n{\"track\":")),
    Row("not HTTP", "", "", None, 400, "malformed_request",
        raw=b"HELLO THERE\r\n\r\n"),
    # -- paths: traversal, names, routes -------------------------------------------------------
    Row("static traversal ../", "", "", None, 404, "not_found",
        raw=b"GET /../../../../etc/passwd HTTP/1.1\r\nHost: x\r\n\r\n"),
    Row("static traversal %2e%2e", "GET", "/%2e%2e/%2e%2e/%2e%2e/etc/passwd", None, 404,
        "not_found"),
    Row("static traversal %2f", "GET", "/..%2f..%2f..%2fetc%2fpasswd", None, 404, "not_found"),
    Row("static absolute path", "GET", "//etc/passwd", None, 404, "not_found"),
    # Decoded, the target leaves the tracks route: no route, no file read.
    Row("track name traversal", "GET", "/api/v1/tracks/..%2f..%2fetc%2fpasswd", None, 404,
        "not_found"),
    Row("track name with a dot", "GET", "/api/v1/tracks/hair.pin", None, 400, "invalid_name",
        "name"),
    Row("upload with a path as name", "POST", "/api/v1/tracks?name=../evil",
        "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n5,0,1,1\n10,0,1,1\n", 400, "invalid_name",
        "name", content_type="text/csv"),
    Row("a CSV that is no track", "POST", "/api/v1/tracks?name=junk", "a,b\nc,d\n", 400,
        "invalid_track", content_type="text/csv"),
    Row("upload of another media type", "POST", "/api/v1/tracks?name=pic", "GIF89a", 415,
        "unsupported_media_type", content_type="image/gif"),
    Row("a malformed query", "GET", GET_LOG + "?from=abc", None, 400, "invalid_query", "from"),
    Row("an unknown race", "POST", "/api/v1/races/r000000000000/plan", plan(), 404, "not_found"),
    Row("a known path, another method", "PUT", RACES, race(), 405, "method_not_allowed"),
    Row("an unknown simulate action", "POST", "/api/v1/races/{race}/simulate",
        json.dumps({"action": "explode"}), 422, "out_of_range", "action"),
    # -- the token ----------------------------------------------------------------------------------
    Row("no token", "POST", RACES, race(), 401, "unauthorized", token=None),
    Row("a wrong token", "POST", PLAN, plan(), 401, "unauthorized", token="guess"),
    Row("the token with another scheme", "DELETE", "/api/v1/races/{race}", None, 401,
        "unauthorized", token="Basic " + TOKEN),
    Row("the token as a prefix", "POST", RACES, race(), 401, "unauthorized",
        token=TOKEN[:-1]),
]


class BadInputMatrixTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls) -> None:
        # 1 s for the slow body's 408; it also bounds the wait for a worker, longer in slow builds.
        cls.daemon = Daemon(config={"limits": {"request_timeout_ms": int(1000 * TIMEOUT_SCALE)}},
                            args=["--token", TOKEN])
        try:
            cls.daemon.start()
        except BaseException:
            cls.daemon.close()
            raise
        cls.client = RapidClient(cls.daemon.url, token=TOKEN)
        cls.race_id = cls.client.create_race(track="hairpin", agents=AGENTS)

    @classmethod
    def tearDownClass(cls) -> None:
        cls.client.close()
        cls.daemon.close()

    def send(self, row: Row) -> tuple:
        """(status, body bytes) of the row's request."""
        if row.raw is not None:
            return self.send_raw(row.raw)
        path = row.path.replace("{race}", self.race_id)
        conn = http.client.HTTPConnection("127.0.0.1", self.daemon.port, timeout=30)
        try:
            headers = {}
            if row.token is not None:
                headers["Authorization"] = (row.token if row.token.startswith("Basic ")
                                            else "Bearer " + row.token)
            body = row.body.encode() if isinstance(row.body, str) else row.body
            if body is not None:
                headers["Content-Type"] = row.content_type
            try:
                conn.request(row.method, path, body=body, headers=headers)
                resp = conn.getresponse()
                return resp.status, resp.read()
            except (BrokenPipeError, ConnectionResetError):
                # The daemon may answer (413) and close before the whole body is sent.
                resp = conn.getresponse()
                return resp.status, resp.read()
        finally:
            conn.close()

    def send_raw(self, data: bytes) -> tuple:
        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=30) as s:
            try:
                s.sendall(data)
            except (BrokenPipeError, ConnectionResetError):
                pass
            got = b""
            try:
                while True:
                    chunk = s.recv(65536)
                    if not chunk:
                        break
                    got += chunk
                    head, sep, rest = got.partition(b"\r\n\r\n")
                    if sep:
                        length = [int(line.split(b":", 1)[1]) for line in head.split(b"\r\n")
                                  if line.lower().startswith(b"content-length:")]
                        if length and len(rest) >= length[0]:
                            break
            except (ConnectionResetError, socket.timeout):
                pass
        head, _, rest = got.partition(b"\r\n\r\n")
        status_line = head.split(b"\r\n", 1)[0].split()
        self.assertGreaterEqual(len(status_line), 2, f"no HTTP answer: {got[:200]!r}")
        return int(status_line[1]), rest

    def test_matrix(self):
        self.assertGreaterEqual(len(ROWS), 40)
        limits = self.client.info()["limits"]
        self.assertEqual(limits["max_body_bytes"], BIG, "the rows assume this body limit")
        for row in ROWS:
            with self.subTest(row.name):
                t0 = time.monotonic()
                status, body = self.send(row)
                text = body.decode("utf-8", "replace")
                where = f"{row.name}: {status} {text[:300]}"
                self.assertEqual(status, row.status, where)
                doc = json.loads(text)
                if row.code is None:
                    self.assertIsNone(row.check(doc) if row.check else None, where)
                else:
                    err = doc.get("error")
                    self.assertIsInstance(err, dict, where)
                    self.assertEqual(err.get("code"), row.code, where)
                    self.assertTrue(err.get("message"), where)
                    if row.field is not None:
                        self.assertEqual(err.get("field"), row.field, where)
                # The daemon is still there after each row, and answered in reasonable time.
                self.assertEqual(self.client.health()["status"], "ok", where)
                self.assertLess(time.monotonic() - t0, 10.0 * TIMEOUT_SCALE, where)

    def test_token_never_reaches_the_log(self):
        # Browsers send the token in the query (WebSocket upgrades cannot carry headers).
        conn = http.client.HTTPConnection("127.0.0.1", self.daemon.port, timeout=30)
        try:
            conn.request("POST", f"/api/v1/races?token={TOKEN}&x=1", body=race(),
                         headers={"Content-Type": "application/json"})
            resp = conn.getresponse()
            self.assertEqual(resp.status, 201, resp.read()[:300])
            resp.read()
            conn.request("GET", f"/api/v1/races/{self.race_id}/log?token={TOKEN}")
            resp = conn.getresponse()
            self.assertEqual(resp.status, 200)
            resp.read()
            # The key percent-encoded is the token too (the daemon decodes it), and was logged
            # in clear (fuzz_request_target checks it; corpus regression-encoded-token-key.txt).
            conn.request("POST", f"/api/v1/races?%74oken={TOKEN}", body=race(),
                         headers={"Content-Type": "application/json"})
            resp = conn.getresponse()
            self.assertEqual(resp.status, 201, resp.read()[:300])
            resp.read()
        finally:
            conn.close()
        time.sleep(0.3)  # the daemon's log lines are flushed per line; give the write a moment
        with open(self.daemon.stderr_path, encoding="utf-8", errors="replace") as f:
            text = f.read()
        self.assertIn("token=***", text, "the requests were expected in the log, redacted")
        self.assertNotIn(TOKEN, text)

    def test_zz_serves_normally_afterwards(self):
        # (Runs after test_matrix: unittest orders tests by name.) A closed loop of plans on the race the matrix was aimed at, and on a new one.
        for race_id in (self.race_id, self.client.create_race(track="hairpin", agents=AGENTS)):
            x = {k: list(v) for k, v in GRID.items()}
            for step in range(20):
                answer = self.client.plan(race_id, x, stamp=0.1 * step)
                self.assertFalse(answer["fallback"], answer.get("status"))
                x = {k: answer["plans"][k]["states"][1] for k in ("a0", "a1")
                     if k in answer["plans"]}
                if "a1" not in x:
                    x["a1"] = list(GRID["a1"])
            log = list(self.client.log(race_id))
            self.assertGreaterEqual(len(log), 20)


if __name__ == "__main__":
    unittest.main()
