// The daemon's public API (docs/api.md), and nothing else: HTTP/JSON routes and the WebSocket
// watch mode. Every failure becomes an ApiError whose message says what went wrong in words a
// person can act on (the daemon is down, a field is out of range, ...).

export class ApiError extends Error {
  constructor(message, { status = 0, code = "", field = "", unreachable = false } = {}) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.code = code;
    this.field = field;
    this.unreachable = unreachable;
  }
}

const BASE = "/api/v1";

// The bearer token of a daemon that wants one (GET /api/v1/info says token_required, and
// reads_protected when reading needs it too); kept for this tab only, sent with every request
// and, as ?token= (browsers cannot set WebSocket headers), on the stream.
let token = sessionStorage.getItem("rapid.token") || "";
export function setToken(t) {
  token = t;
  if (t) sessionStorage.setItem("rapid.token", t); else sessionStorage.removeItem("rapid.token");
}
export function hasToken() { return token !== ""; }

async function request(method, path, body, { text = false } = {}) {
  const init = { method, headers: {} };
  if (token) init.headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (e) {
    throw new ApiError(`The daemon at ${location.host} is unreachable (${e.message}). Is rapid serve running?`,
                       { unreachable: true });
  }
  const raw = await response.text().catch(() => "");
  if (!response.ok) {
    let err = null;
    try { err = JSON.parse(raw).error; } catch { /* not the daemon's error shape */ }
    if (err && err.code) {
      const where = err.field ? ` (field ${err.field})` : "";
      throw new ApiError(`${method} ${path}: ${response.status} ${err.code}: ${err.message}${where}`,
                         { status: response.status, code: err.code, field: err.field || "" });
    }
    // A proxy or a dead daemon behind one answers without our error shape.
    throw new ApiError(`${method} ${path}: HTTP ${response.status} ${response.statusText}`,
                       { status: response.status, unreachable: response.status >= 502 });
  }
  if (text) return raw;
  try {
    return JSON.parse(raw);
  } catch {
    throw new ApiError(`${method} ${path}: the answer is not JSON`, { status: response.status });
  }
}

export const api = {
  info: () => request("GET", `${BASE}/info`),
  tracks: () => request("GET", `${BASE}/tracks`),
  track: (name) => request("GET", `${BASE}/tracks/${encodeURIComponent(name)}`),
  races: () => request("GET", `${BASE}/races`),
  race: (id) => request("GET", `${BASE}/races/${encodeURIComponent(id)}`),
  createRace: (definition) => request("POST", `${BASE}/races`, definition),
  simulate: (id, action, realtime = true) =>
    request("POST", `${BASE}/races/${encodeURIComponent(id)}/simulate`, { action, realtime }),
  simulation: (id) => request("GET", `${BASE}/races/${encodeURIComponent(id)}/simulation`),
  // The recorded log as records {seq, kind, ...}, in order.
  async log(id, from = 1) {
    const raw = await request("GET", `${BASE}/races/${encodeURIComponent(id)}/log?from=${from}`,
                              undefined, { text: true });
    return raw.split("\n").filter((l) => l.trim() !== "").map((l) => JSON.parse(l));
  },
};

// A log record as the WebSocket would have sent it: {type, seq, ...}.
export function recordAsMessage(record) {
  const { kind, ...rest } = record;
  return { type: kind === "plan" ? "plan_served" : kind, ...rest };
}

// Watches a race: the recorded log first over HTTP (a long log cannot be replayed through the
// socket: the daemon refuses a replay of more than its 256-message queue), then the WebSocket in
// watch mode from the next seq. Reconnects after a drop or a slow_consumer close, catching up from
// the log again, so every event reaches onMessage exactly once and in seq order.
export class RaceWatcher {
  constructor(raceId, { onMessage, onStatus }) {
    this.raceId = raceId;
    this.onMessage = onMessage;
    this.onStatus = onStatus || (() => {});
    this.lastSeq = 0;
    this.closed = false;
    this.socket = null;
    this.retryTimer = null;
  }

  async start() {
    await this.catchUp();
    this.connect();
  }

  async catchUp() {
    const records = await api.log(this.raceId, this.lastSeq + 1);
    for (const r of records) this.deliver(recordAsMessage(r));
  }

  deliver(message) {
    if (typeof message.seq === "number") {
      if (message.seq <= this.lastSeq) return;  // already seen (log and socket overlap)
      this.lastSeq = message.seq;
    }
    this.onMessage(message);
  }

  connect() {
    if (this.closed) return;
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const query = token ? `?token=${encodeURIComponent(token)}` : "";
    const url = `${scheme}://${location.host}${BASE}/races/${encodeURIComponent(this.raceId)}/stream${query}`;
    const socket = new WebSocket(url);
    this.socket = socket;
    socket.onopen = () => {
      socket.send(JSON.stringify({ type: "watch", from: this.lastSeq + 1 }));
      this.onStatus({ live: true });
    };
    socket.onmessage = (event) => {
      let message;
      try { message = JSON.parse(event.data); } catch { return; }
      if (message.type === "error") {
        this.onStatus({ live: false, error: message.error });
        return;  // slow_consumer: the daemon closes the socket; onclose reconnects
      }
      this.deliver(message);
      if (message.type === "race_deleted") this.close();
    };
    socket.onerror = () => { /* onclose follows and says what happened */ };
    socket.onclose = () => {
      if (this.socket !== socket || this.closed) return;
      this.onStatus({ live: false, reconnecting: true });
      this.retryTimer = setTimeout(() => this.reconnect(), 1000);
    };
  }

  async reconnect() {
    if (this.closed) return;
    try {
      await this.catchUp();
      this.connect();
    } catch (e) {
      this.onStatus({ live: false, reconnecting: true, error: { message: e.message } });
      if (e.status === 404) { this.close(); return; }
      this.retryTimer = setTimeout(() => this.reconnect(), 2000);
    }
  }

  close() {
    this.closed = true;
    clearTimeout(this.retryTimer);
    if (this.socket) {
      const s = this.socket;
      this.socket = null;
      s.onclose = null;
      s.onmessage = null;
      // Closing a socket that is still connecting makes the browser log an error: wait for it.
      if (s.readyState === WebSocket.CONNECTING) s.onopen = () => s.close();
      else if (s.readyState === WebSocket.OPEN) s.close();
    }
    this.onStatus({ live: false });
  }
}
