#pragma once
// A solver worker process. MUMPS as Debian builds it is not thread-safe, so the daemon runs its
// solves in worker processes (one per core), each single-threaded: it holds the warm-started
// planners and the live simulations of the races assigned to it, and answers the daemon's
// requests in order over a Unix socket (frame.hpp).
//
// Requests (header JSON, "id" echoed in the reply):
//   {"op": "open_race", "race": ID, "definition": {...race_def_json...}, "track": "...track
//   JSON..."}
//   {"op": "close_race", "race": ID}
//   {"op": "plan", "race": ID, "call": {...plan_call_json...}, "queued_ns": T}  -> body: the answer
//   {"op": "simulate", "race": ID, "action": "start|pause|step|reset|stop", "realtime": bool}
//   {"op": "sim_state", "race": ID}                                          -> body: the state
// Replies: {"id", "ok": true, ...} or {"id", "ok": false, "error": {status, code, message, field}}.
// Events (unsolicited): {"event": "sim_step" | "sim_state", "race": ID}, body the watch message.
namespace rapid::server {

// Runs the worker loop on `fd` until the daemon closes it; returns the process exit code.
int run_worker(int fd);

}  // namespace rapid::server
