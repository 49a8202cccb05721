"""Python client of the RAPID planning daemon (``rapid serve``), API v1 (docs/api.md).

Standard library only for HTTP; the WebSocket stream needs the ``websocket`` module
(websocket-client, Debian package ``python3-websocket``): the ``ws`` extra,
``pip install './clients/python[ws]'``. Installing: clients/python/README.md.

    from rapid_client import RapidClient, RapidError

    client = RapidClient("http://127.0.0.1:8080")
    race_id = client.create_race(track="hairpin", agents=[
        {"id": "ego", "model": "dubins", "v_max": 2.4},
        {"id": "opp", "model": "dubins", "v_max": 2.5, "planner": "reactive"}])
    plan = client.plan(race_id, {"ego": [2.5, 0.35, 1.0, 0.0], "opp": [1.3, -0.35, 1.0, 0.0]})
    a, omega = plan["plans"]["ego"]["controls"][0]

One ``RapidClient`` keeps one HTTP/1.1 keep-alive connection, reconnecting when the daemon closed
it, so a 10-100 Hz planning loop pays for no TCP handshake. Calls on one client are serialised by
a lock; use one client per thread for parallel requests.
"""
from __future__ import annotations

import http.client
import json
import math
import socket
import threading
import urllib.parse
from collections import deque
from typing import Any, Deque, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

__all__ = [
    "RapidClient",
    "RapidError",
    "RaceStream",
    "Track",
    "step_dynamics",
    "clamp_control",
]

__version__ = "1.0"  # the package's version too (pyproject.toml reads it)

JsonDict = Dict[str, Any]
"""A decoded JSON object of the daemon's answers (docs/api.md describes each)."""
States = Mapping[str, Sequence[float]]
"""A snapshot: agent id -> state vector (Dubins ``[px, py, v, theta]``)."""


class RapidError(Exception):
    """An error answer of the daemon: ``{"error": {"code", "message", "field"}}``.

    ``status`` is the HTTP status (None for an error received over the WebSocket, which has no
    status), ``code`` the stable code of docs/api.md's error table, ``field`` the JSON path of the
    offending input ("" when none). ``body`` is the raw answer text. ``retry_after_ms`` is, for a
    refusal under load (429 too_many_requests, 503 overloaded; and a fleet balancer's 503
    daemon_unavailable), the daemon's estimate of when a retry may be served (also sent as the HTTP ``Retry-After`` header in whole seconds); None
    when the error carries none.
    """

    def __init__(self, status: Optional[int], code: str, message: str = "", field: str = "",
                 body: str = "", retry_after_ms: Optional[float] = None) -> None:
        self.status = status
        self.code = code
        self.message = message
        self.field = field
        self.body = body
        self.retry_after_ms = retry_after_ms
        where = f" (field {field})" if field else ""
        super().__init__(f"{status} {code}: {message}{where}")

    @classmethod
    def from_body(cls, status: Optional[int], text: str) -> "RapidError":
        """Builds the error from an answer body; a body that is not the documented error object
        gives code ``"http_<status>"`` and the text as message."""
        try:
            doc = json.loads(text) if text else None
        except ValueError:
            doc = None
        if isinstance(doc, dict) and isinstance(doc.get("error"), dict):
            return cls.from_error_object(status, doc["error"], text)
        return cls(status, f"http_{status}", text.strip()[:500], "", text)

    @classmethod
    def from_error_object(cls, status: Optional[int], err: Mapping[str, Any],
                          text: str = "") -> "RapidError":
        """From the inner ``{"code", "message", "field"[, "retry_after_ms"]}`` object."""
        retry = err.get("retry_after_ms")
        return cls(status, str(err.get("code", "")), str(err.get("message", "")),
                   str(err.get("field", "") or ""), text,
                   float(retry) if isinstance(retry, (int, float)) else None)


class RapidClient:
    """Client of one daemon. Every route of docs/api.md is one method.

    ``base_url``: ``http://host:port`` (a path prefix is kept). ``token``: sent as
    ``Authorization: Bearer TOKEN`` on every request (the daemon requires it on mutating routes
    when it was started with one). ``timeout``: seconds per socket operation.
    """

    def __init__(self, base_url: str = "http://127.0.0.1:8080", token: Optional[str] = None,
                 timeout: float = 30.0) -> None:
        parts = urllib.parse.urlsplit(base_url if "//" in base_url else "http://" + base_url)
        if parts.scheme not in ("http", ""):
            raise ValueError(f"unsupported scheme {parts.scheme!r} (only http)")
        self.base_url = base_url.rstrip("/")
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or 80
        self.prefix = parts.path.rstrip("/")
        self.token = token
        self.timeout = timeout
        self._conn: Optional[http.client.HTTPConnection] = None
        self._lock = threading.Lock()

    # -- plumbing -------------------------------------------------------------------------------

    def close(self) -> None:
        """Closes the keep-alive connection (the next call opens a new one)."""
        with self._lock:
            self._drop()

    def __enter__(self) -> "RapidClient":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _drop(self) -> None:
        if self._conn is not None:
            try:
                self._conn.close()
            finally:
                self._conn = None

    def _new_connection(self) -> http.client.HTTPConnection:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
        conn.connect()
        # Small request/answer pairs: do not let Nagle hold the request back.
        conn.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return conn

    def _headers(self, content_type: Optional[str], extra: Optional[Mapping[str, str]]) -> Dict[str, str]:
        headers = {"Accept": "application/json"}
        if content_type:
            headers["Content-Type"] = content_type
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if extra:
            headers.update(extra)
        return headers

    def url(self, path: str, query: Optional[Mapping[str, Any]] = None) -> str:
        """The request target for ``path`` (relative to the base URL) with ``query``."""
        target = self.prefix + path
        if query:
            items = {k: v for k, v in query.items() if v is not None}
            if items:
                target += "?" + urllib.parse.urlencode(items)
        return target

    def request_raw(self, method: str, path: str, body: Union[bytes, str, None] = None,
                    content_type: Optional[str] = None,
                    query: Optional[Mapping[str, Any]] = None,
                    headers: Optional[Mapping[str, str]] = None) -> Tuple[int, Dict[str, str], bytes]:
        """One request on the keep-alive connection: ``(status, headers, body bytes)``, errors
        included (no exception for a 4xx/5xx). Reconnects once if the daemon had closed an idle
        connection before answering."""
        data = body.encode("utf-8") if isinstance(body, str) else body
        target = self.url(path, query)
        hdrs = self._headers(content_type, headers)
        with self._lock:
            for attempt in (0, 1):
                reused = self._conn is not None
                try:
                    if self._conn is None:
                        self._conn = self._new_connection()
                    try:
                        self._conn.request(method, target, body=data, headers=hdrs)
                    except (BrokenPipeError, ConnectionResetError):
                        # The daemon may answer (413) and close before reading a large body:
                        # its answer is still in the socket's buffer.
                        if not data or len(data) < 65536:
                            raise
                    resp = self._conn.getresponse()
                    payload = resp.read()
                except (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError,
                        http.client.BadStatusLine, ConnectionAbortedError) as exc:
                    self._drop()
                    # A reused connection the daemon closed while idle: nothing was served, retry.
                    if reused and attempt == 0:
                        continue
                    raise ConnectionError(f"{method} {target}: {exc!r}") from exc
                except BaseException:
                    self._drop()
                    raise
                resp_headers = {k.lower(): v for k, v in resp.getheaders()}
                if resp.will_close:
                    self._drop()
                return resp.status, resp_headers, payload
        raise AssertionError("unreachable")

    def request(self, method: str, path: str, body: Any = None,
                query: Optional[Mapping[str, Any]] = None,
                content_type: Optional[str] = None) -> Any:
        """One JSON request: ``body`` (not bytes/str) is sent as JSON; returns the decoded JSON
        answer, raises ``RapidError`` for an error status."""
        if body is not None and not isinstance(body, (bytes, str)):
            body = json.dumps(body, allow_nan=False)
            content_type = content_type or "application/json"
        status, headers, payload = self.request_raw(method, path, body, content_type, query)
        text = payload.decode("utf-8", errors="replace")
        if status >= 400:
            raise RapidError.from_body(status, text)
        if not text:
            return None
        if "json" not in headers.get("content-type", "application/json"):
            return text
        return json.loads(text)

    # -- service --------------------------------------------------------------------------------

    def health(self) -> JsonDict:
        """``GET /healthz``: ``{"status": "ok", "workers": N, "races": N}``."""
        return self.request("GET", "/healthz")

    def metrics(self) -> str:
        """``GET /metrics``: the Prometheus text."""
        status, _, payload = self.request_raw("GET", "/metrics")
        text = payload.decode("utf-8", errors="replace")
        if status >= 400:
            raise RapidError.from_body(status, text)
        return text

    def info(self) -> JsonDict:
        """``GET /api/v1/info``: version, models, planners, limits, planner defaults."""
        return self.request("GET", "/api/v1/info")

    def openapi(self) -> JsonDict:
        """``GET /api/v1/openapi.json``."""
        return self.request("GET", "/api/v1/openapi.json")

    # -- tracks ---------------------------------------------------------------------------------

    def tracks(self) -> List[JsonDict]:
        """``GET /api/v1/tracks``: the list of ``{"name", "builtin", "closed", "length"}``."""
        return self.request("GET", "/api/v1/tracks")["tracks"]

    def track(self, name: str) -> JsonDict:
        """``GET /api/v1/tracks/{name}``: centerline, widths, start and finish lines."""
        return self.request("GET", "/api/v1/tracks/" + urllib.parse.quote(name, safe=""))

    def upload_track(self, name: str, data: Union[str, bytes, Mapping[str, Any]],
                     format: Optional[str] = None, closed: Optional[bool] = None) -> JsonDict:
        """``POST /api/v1/tracks?name=NAME[&closed=true|false]``. ``data``: a dict (our track
        JSON, docs/tracks.md) or the text of a TUM CSV / track JSON file; ``format`` ``"csv"`` or
        ``"json"`` (default: JSON for a dict or text starting with ``{``, else CSV). ``closed``
        forces the track closed (``True``) or open (``False``); ``None`` lets the daemon decide
        (a CSV whose last point lies a few spacings before its first is closed, docs/tracks.md).
        Returns ``{"name": NAME}``."""
        if isinstance(data, Mapping):
            body: Union[str, bytes] = json.dumps(data, allow_nan=False)
            format = format or "json"
        else:
            body = data
            if format is None:
                head = body.lstrip()[:1]
                format = "json" if head in ("{", b"{") else "csv"
        content_type = {"csv": "text/csv", "json": "application/json"}.get(format, format)
        query: Dict[str, Any] = {"name": name}
        if closed is not None:
            query["closed"] = "true" if closed else "false"
        return self.request("POST", "/api/v1/tracks", body, query=query,
                            content_type=content_type)

    def upload_track_file(self, path: str, name: Optional[str] = None,
                          closed: Optional[bool] = None) -> JsonDict:
        """Uploads a ``.csv`` or ``.json`` track file; ``name`` defaults to the file's stem;
        ``closed`` as for :meth:`upload_track`."""
        import os

        stem, ext = os.path.splitext(os.path.basename(path))
        with open(path, "rb") as f:
            data = f.read()
        return self.upload_track(name or stem, data, "json" if ext.lower() == ".json" else "csv",
                                 closed)

    # -- races ----------------------------------------------------------------------------------

    def create_race(self, definition: Optional[Mapping[str, Any]] = None, *,
                    track: Optional[str] = None,
                    agents: Optional[Sequence[Mapping[str, Any]]] = None,
                    planner: Optional[Mapping[str, Any]] = None,
                    simulation: Optional[Mapping[str, Any]] = None,
                    race_id: Optional[str] = None) -> str:
        """``POST /api/v1/races``; returns the race id. Either a whole ``definition`` dict or its
        parts as keywords (keywords override the dict's keys).

        ``race_id``: the race's id, chosen by the caller (``PUT /api/v1/races/{id}``, a plain
        identifier ``[A-Za-z0-9_-]{1,64}``), as a fleet of daemons behind a balancer needs
        (docs/deploy.md). Creating it again with the same definition is not an error (the daemon
        answers 200 instead of 201); with another definition it is a 409 ``race_exists``."""
        body: Dict[str, Any] = dict(definition or {})
        for key, value in (("track", track), ("agents", agents), ("planner", planner),
                           ("simulation", simulation)):
            if value is not None:
                body[key] = value
        if race_id is not None:
            return self.request("PUT", "/api/v1/races/" + urllib.parse.quote(race_id, safe=""),
                                body)["race_id"]
        return self.request("POST", "/api/v1/races", body)["race_id"]

    def races(self) -> List[JsonDict]:
        """``GET /api/v1/races``: race summaries in creation order."""
        return self.request("GET", "/api/v1/races")["races"]

    def race(self, race_id: str) -> JsonDict:
        """``GET /api/v1/races/{id}``: summary plus ``definition`` with defaults filled in."""
        return self.request("GET", f"/api/v1/races/{race_id}")

    def delete_race(self, race_id: str) -> JsonDict:
        """``DELETE /api/v1/races/{id}``: ``{"deleted": id}``."""
        return self.request("DELETE", f"/api/v1/races/{race_id}")

    @staticmethod
    def plan_body(states: States, ego: Optional[str] = None, stamp: Optional[float] = None,
                  certify: Optional[bool] = None, deadline_ms: Optional[float] = None,
                  **extra: Any) -> JsonDict:
        """The JSON body of a plan request (also the WebSocket plan message without type/id)."""
        body: Dict[str, Any] = {"states": {k: [float(v) for v in x] for k, x in states.items()}}
        if stamp is not None:
            body["stamp"] = stamp
        if ego is not None:
            body["ego"] = ego
        if certify is not None:
            body["certify"] = certify
        if deadline_ms is not None:
            body["deadline_ms"] = deadline_ms
        body.update(extra)
        return body

    def plan(self, race_id: str, states: States, ego: Optional[str] = None,
             stamp: Optional[float] = None, certify: Optional[bool] = None,
             deadline_ms: Optional[float] = None, **extra: Any) -> JsonDict:
        """``POST /api/v1/races/{id}/plan``: one snapshot (agent id -> state) -> one plan.

        ``ego`` defaults (daemon side) to the race's first agent; an agent left out of
        ``states`` has left the race. Returns the answer: ``status``, ``plans[agent]["states"]``
        (horizon + 1 rows) and ``["controls"]`` (horizon rows), ``progress``, ..."""
        return self.request("POST", f"/api/v1/races/{race_id}/plan",
                            self.plan_body(states, ego, stamp, certify, deadline_ms, **extra))

    # -- simulation -----------------------------------------------------------------------------

    def simulate(self, race_id: str, action: str, realtime: Optional[bool] = None) -> JsonDict:
        """``POST /api/v1/races/{id}/simulate`` with ``action`` start | pause | step | reset |
        stop; returns the simulation state."""
        body: Dict[str, Any] = {"action": action}
        if realtime is not None:
            body["realtime"] = realtime
        return self.request("POST", f"/api/v1/races/{race_id}/simulate", body)

    def start(self, race_id: str, realtime: bool = False) -> JsonDict:
        """Starts (or resumes) the daemon's simulation of the race."""
        return self.simulate(race_id, "start", realtime)

    def pause(self, race_id: str) -> JsonDict:
        return self.simulate(race_id, "pause")

    def step(self, race_id: str) -> JsonDict:
        """Advances the simulation one step (from idle or paused)."""
        return self.simulate(race_id, "step")

    def reset(self, race_id: str) -> JsonDict:
        """Back to the initial states; clears the race's log."""
        return self.simulate(race_id, "reset")

    def stop(self, race_id: str) -> JsonDict:
        """Ends the simulation; its result is kept."""
        return self.simulate(race_id, "stop")

    def simulation(self, race_id: str) -> JsonDict:
        """``GET /api/v1/races/{id}/simulation``: ``state``, ``step``, ``time``, ``realtime`` and,
        once finished or stopped, ``result``."""
        return self.request("GET", f"/api/v1/races/{race_id}/simulation")

    def wait_simulation(self, race_id: str, states: Sequence[str] = ("finished", "stopped"),
                        timeout: float = 120.0, poll: float = 0.1) -> JsonDict:
        """Polls the simulation until its state is one of ``states``; TimeoutError otherwise."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            sim = self.simulation(race_id)
            if sim.get("state") in states:
                return sim
            if time.monotonic() > deadline:
                raise TimeoutError(f"simulation of {race_id} still {sim.get('state')!r}")
            time.sleep(poll)

    # -- log ------------------------------------------------------------------------------------

    def log(self, race_id: str, from_seq: Optional[int] = None,
            limit: Optional[int] = None) -> Iterator[JsonDict]:
        """``GET /api/v1/races/{id}/log``: iterates over the records (``seq``, ``kind``, ...) as
        they arrive. Uses its own connection, so other calls may be made while iterating; the
        error (RapidError) is raised on the first ``next()``."""
        target = self.url(f"/api/v1/races/{race_id}/log", {"from": from_seq, "limit": limit})
        conn = self._new_connection()
        try:
            conn.request("GET", target, headers=self._headers(None, {"Accept": "application/x-ndjson"}))
            resp = conn.getresponse()
            if resp.status >= 400:
                raise RapidError.from_body(resp.status, resp.read().decode("utf-8", "replace"))
            while True:
                line = resp.readline()
                if not line:
                    break
                line = line.strip()
                if line:
                    yield json.loads(line)
        finally:
            conn.close()

    # -- WebSocket ------------------------------------------------------------------------------

    def stream(self, race_id: str, timeout: Optional[float] = None) -> "RaceStream":
        """Opens ``/api/v1/races/{id}/stream`` (needs the ``websocket`` module, Debian's
        ``python3-websocket``). Use as a context manager."""
        return RaceStream(self, race_id, self.timeout if timeout is None else timeout)


def _import_websocket() -> Any:
    try:
        import websocket  # type: ignore
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise ImportError(
            "RapidClient.stream() needs the 'websocket' module (websocket-client): "
            "install the client with its ws extra (pip install './clients/python[ws]'), "
            "or pip install websocket-client, or on Debian apt-get install python3-websocket "
            "(a venv made with --system-site-packages sees it)") from exc
    if not hasattr(websocket, "create_connection"):
        raise ImportError("the 'websocket' module found is not websocket-client "
                          "(no create_connection); install python3-websocket / websocket-client")
    return websocket


class RaceStream:
    """One WebSocket connection to a race: plan exchange and watch mode.

    Messages that are not the answer being waited for (watch events arriving during ``plan()``)
    are kept in order and handed out by ``watch()`` / ``recv()``.
    """

    def __init__(self, client: RapidClient, race_id: str, timeout: float) -> None:
        websocket = _import_websocket()
        self.race_id = race_id
        path = client.url(f"/api/v1/races/{race_id}/stream")
        self.url = f"ws://{client.host}:{client.port}{path}"
        header = [f"Authorization: Bearer {client.token}"] if client.token else []
        self._pending: Deque[JsonDict] = deque()
        self._next_id = 1
        try:
            self.ws = websocket.create_connection(self.url, header=header, timeout=timeout,
                                                  enable_multithread=True)
        except websocket.WebSocketBadStatusException as exc:
            body = getattr(exc, "resp_body", None) or b""
            if isinstance(body, bytes):
                body = body.decode("utf-8", "replace")
            raise RapidError.from_body(getattr(exc, "status_code", None), body or str(exc)) from exc
        self._websocket = websocket

    def __enter__(self) -> "RaceStream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass

    def send(self, message: Mapping[str, Any]) -> None:
        """Sends one JSON message as a text frame."""
        self.ws.send(json.dumps(message, allow_nan=False))

    def _read(self) -> JsonDict:
        text = self.ws.recv()
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        if text == "":
            raise ConnectionError("WebSocket closed by the daemon")
        return json.loads(text)

    def recv(self, timeout: Optional[float] = None) -> JsonDict:
        """The next message from the daemon (kept ones first). ``timeout`` in seconds (None: the
        stream's timeout); raises the websocket module's timeout exception when it expires."""
        if self._pending:
            return self._pending.popleft()
        if timeout is not None:
            old = self.ws.gettimeout()
            self.ws.settimeout(timeout)
            try:
                return self._read()
            finally:
                self.ws.settimeout(old)
        return self._read()

    def send_plan(self, states: States, ego: Optional[str] = None, stamp: Optional[float] = None,
                  certify: Optional[bool] = None, deadline_ms: Optional[float] = None,
                  id: Optional[int] = None, **extra: Any) -> int:
        """Sends a plan request without waiting; returns its id (answers come in order)."""
        if id is None:
            id = self._next_id
            self._next_id += 1
        msg: Dict[str, Any] = {"type": "plan", "id": id}
        msg.update(RapidClient.plan_body(states, ego, stamp, certify, deadline_ms, **extra))
        self.send(msg)
        return id

    def wait_answer(self, id: int) -> JsonDict:
        """Reads until the answer of plan request ``id``; raises RapidError for an error answer."""
        while True:
            msg = self._read()
            if msg.get("type") in ("plan", "error") and msg.get("id") == id:
                if msg["type"] == "error":
                    err = msg.get("error") or {}
                    raise RapidError.from_error_object(err.get("status"), err, json.dumps(msg))
                return msg
            if msg.get("type") == "error" and "id" not in msg:
                err = msg.get("error") or {}
                raise RapidError.from_error_object(err.get("status"), err, json.dumps(msg))
            self._pending.append(msg)

    def plan(self, states: States, ego: Optional[str] = None, stamp: Optional[float] = None,
             certify: Optional[bool] = None, deadline_ms: Optional[float] = None,
             **extra: Any) -> JsonDict:
        """The WebSocket plan exchange: same body and answer as ``RapidClient.plan`` (the
        answer also carries ``type`` and ``id``)."""
        return self.wait_answer(self.send_plan(states, ego, stamp, certify, deadline_ms, **extra))

    def watch(self, from_seq: Optional[int] = 0, timeout: Optional[float] = None) -> Iterator[JsonDict]:
        """Enters watch mode (``{"type": "watch", "from": from_seq}``) and iterates over the
        daemon's messages: ``plan_served``, ``sim_step``, ``sim_state``, ``sim_reset``,
        ``race_deleted``, ``error``. ``from_seq`` >= 1 first replays the recorded log from that
        seq (those messages carry ``"replay": true``; 1: the whole log); 0 (or None): live
        events only. Ends when the daemon closes the connection or after ``race_deleted``;
        ``timeout`` (seconds without a message) ends it too. Watching needs no token
        unless the daemon protects reads (then the stream itself needs it)."""
        msg: Dict[str, Any] = {"type": "watch"}
        if from_seq is not None:
            msg["from"] = from_seq
        self.send(msg)
        return self.messages(timeout)

    def messages(self, timeout: Optional[float] = None) -> Iterator[JsonDict]:
        """Iterates over incoming messages until the connection closes, ``race_deleted``, or
        ``timeout`` seconds pass without one."""
        ws_mod = self._websocket
        while True:
            try:
                msg = self.recv(timeout)
            except (ws_mod.WebSocketTimeoutException, socket.timeout):
                return
            except (ws_mod.WebSocketConnectionClosedException, ConnectionError):
                return
            yield msg
            if msg.get("type") == "race_deleted":
                return


# -- models ------------------------------------------------------------------------------------

def step_dynamics(model: str, x: Sequence[float], u: Sequence[float], dt: float) -> List[float]:
    """One step of the daemon's model (explicit Euler, as solver/src/dynamics.cpp):

    Dubins ``[px, py, v, theta]``, ``[a, omega]``: px += v cos(theta) dt, py += v sin(theta) dt,
    v += a dt, theta += omega dt (the position uses the old v and theta).
    Quadrotor ``[px, py, pz, roll, pitch, yaw]``, ``[vx, vy, vz, p, q, r]``: x += u dt.
    """
    if model == "dubins":
        px, py, v, th = x
        a, om = u
        return [px + v * math.cos(th) * dt, py + v * math.sin(th) * dt, v + a * dt, th + om * dt]
    if model == "quadrotor":
        return [xi + ui * dt for xi, ui in zip(x, u)]
    raise ValueError(f"unknown model {model!r}")


def clamp_control(model: str, u: Sequence[float], limits: Mapping[str, float]) -> List[float]:
    """The simulator's clamp of an applied control into the agent's bounds (``a_min``,
    ``a_max``, ``omega_max``; quadrotor planar speed <= ``v_max``, the rest zero)."""
    if model == "dubins":
        a = min(max(u[0], limits.get("a_min", -4.0)), limits.get("a_max", 2.0))
        w = limits.get("omega_max", 3.0)
        return [a, min(max(u[1], -w), w)]
    vx, vy = u[0], u[1]
    speed = math.hypot(vx, vy)
    vmax = limits.get("v_max", 1.8)
    if speed > vmax:
        vx, vy = vx * vmax / speed, vy * vmax / speed
    return [vx, vy, 0.0, 0.0, 0.0, 0.0]


# -- track geometry ----------------------------------------------------------------------------

class Track:
    """The geometry of ``GET /api/v1/tracks/{name}`` for client-side checks: the centerline
    polyline (sampled every ~0.1 m by the daemon) with its widths, point-at-s and projection.

    The polyline approximates the daemon's spline to ~1e-3 m on the built-in tracks.
    """

    def __init__(self, doc: Mapping[str, Any]) -> None:
        self.doc = doc
        self.name: str = doc["name"]
        self.closed: bool = bool(doc["closed"])
        self.length: float = float(doc["length"])
        self.start_s: float = float(doc["start_s"])
        self.finish_s: float = float(doc["finish_s"])
        self.s: List[float] = [float(v) for v in doc["s"]]
        self.xy: List[List[float]] = [[float(p[0]), float(p[1])] for p in doc["centerline"]]
        self.w_left: List[float] = [float(v) for v in doc["w_left"]]
        self.w_right: List[float] = [float(v) for v in doc["w_right"]]
        n = len(self.s)
        # Segments i -> i + 1; a closed track also joins its last sample to its first.
        self._segments = n if self.closed and self.s[-1] < self.length - 1e-9 else n - 1

    def _seg(self, i: int) -> Tuple[float, float, float, float, float, float, int, int]:
        n = len(self.s)
        j = (i + 1) % n
        s0, s1 = self.s[i], self.s[j]
        if j == 0:
            s1 = self.length
        x0, y0 = self.xy[i]
        x1, y1 = self.xy[j]
        return s0, s1, x0, y0, x1, y1, i, j

    def _index_near(self, s: float) -> int:
        import bisect

        if self.closed:
            s = s % self.length
        i = bisect.bisect_right(self.s, s) - 1
        return min(max(i, 0), self._segments - 1)

    def point(self, s: float) -> Tuple[float, float, float]:
        """``(x, y, heading)`` on the centerline at arc length ``s`` (wrapped on closed tracks;
        open tracks extend straight beyond their ends)."""
        i = self._index_near(s)
        s0, s1, x0, y0, x1, y1, _, _ = self._seg(i)
        ss = s % self.length if self.closed else s
        t = (ss - s0) / (s1 - s0)
        return x0 + t * (x1 - x0), y0 + t * (y1 - y0), math.atan2(y1 - y0, x1 - x0)

    def pose(self, s: float, e: float) -> Tuple[float, float, float]:
        """``(x, y, heading)`` at arc length ``s`` and lateral offset ``e`` (positive left)."""
        x, y, th = self.point(s)
        return x - e * math.sin(th), y + e * math.cos(th), th

    def project(self, x: float, y: float, hint: Optional[float] = None,
                window: float = 4.0) -> Tuple[float, float, float, float]:
        """``(s, e, w_left, w_right)`` of the closest centerline point (within ``window`` m of
        arc length around ``hint`` when given; ``s`` unwrapped near the hint on closed tracks).
        ``e`` > 0: left of the driving direction."""
        candidates: Sequence[int]
        if hint is None:
            candidates = range(self._segments)
        else:
            step = max(self.length / max(len(self.s) - 1, 1), 1e-3)
            k = int(window / step) + 2
            c = self._index_near(hint)
            if self.closed:
                candidates = [(c + d) % self._segments for d in range(-k, k + 1)]
            else:
                candidates = range(max(c - k, 0), min(c + k, self._segments - 1) + 1)
        best: Optional[Tuple[float, float, float, float, float]] = None  # d2, s, e, w_left, w_right
        for i in candidates:
            s0, s1, x0, y0, x1, y1, a, b = self._seg(i)
            dx, dy = x1 - x0, y1 - y0
            l2 = dx * dx + dy * dy
            t = ((x - x0) * dx + (y - y0) * dy) / l2 if l2 > 0 else 0.0
            # Open ends continue straight; elsewhere clamp to the segment.
            lo = -math.inf if (not self.closed and i == 0) else 0.0
            hi = math.inf if (not self.closed and i == self._segments - 1) else 1.0
            t = min(max(t, lo), hi)
            px, py = x0 + t * dx, y0 + t * dy
            d2 = (x - px) ** 2 + (y - py) ** 2
            if best is None or d2 < best[0]:
                norm = math.sqrt(l2) if l2 > 0 else 1.0
                e = (-(x - px) * dy + (y - py) * dx) / norm
                tt = min(max(t, 0.0), 1.0)
                wl = self.w_left[a] + tt * (self.w_left[b] - self.w_left[a])
                wr = self.w_right[a] + tt * (self.w_right[b] - self.w_right[a])
                best = (d2, s0 + t * (s1 - s0), e, wl, wr)
        assert best is not None
        s = best[1]
        if self.closed and hint is not None:
            s = hint + ((s - hint + 0.5 * self.length) % self.length) - 0.5 * self.length
        return s, best[2], best[3], best[4]

    def grid(self, n: int, gap: float = 1.2, lateral: float = 0.35, speed: float = 1.0,
             front_s: Optional[float] = None) -> List[List[float]]:
        """The simulator's default starting grid for ``n`` Dubins cars: agent k ``k * gap``
        behind ``front_s`` (default 0.5 m behind the start line), at +lateral (k even) or
        -lateral (k odd), heading along the track, at ``speed``."""
        front = self.start_s - 0.5 if front_s is None else front_s
        out: List[List[float]] = []
        for k in range(n):
            x, y, th = self.pose(front - k * gap, lateral if k % 2 == 0 else -lateral)
            out.append([x, y, speed, th])
        return out
