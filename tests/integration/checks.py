"""What a plan answer must satisfy (docs/api.md), checked independently of the daemon, and the
closed loop that feeds simulated states back to /plan."""
from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from harness import RapidClient, Track

STATUSES = {"solved", "solved_relaxed", "fallback_iterate", "fallback_shifted", "fallback_brake"}
REASONS = {"none", "time_limit", "iteration_limit", "infeasible", "solver_error",
           "infeasible_start"}
DYN_TOL = 1e-6
BOUND_TOL = 1e-6
# The daemon's centerline samples every ~0.1 m approximate its spline to ~1e-3 m.
TRACK_TOL = 5e-3
NX = {"dubins": 4, "quadrotor": 6}
NU = {"dubins": 2, "quadrotor": 6}
# First planned step whose position the solver constrains (architecture.md: the Dubins position
# at t = 1 depends on x0 only and is a constant).
POSITION_LAG = {"dubins": 2, "quadrotor": 1}

# Grid of a hairpin race (what `rapid sim` starts from): agent 0 ahead on the left.
HAIRPIN_GRID = [[2.5, 0.35, 1.0, 0.0], [1.3, -0.35, 1.0, 0.0], [0.1, 0.35, 1.0, 0.0],
                [-1.1, -0.35, 1.0, 0.0]]


def f(model: str, x: Sequence[float], u: Sequence[float], dt: float) -> List[float]:
    """solver/src/dynamics.cpp, written again here."""
    if model == "dubins":
        return [x[0] + x[2] * math.cos(x[3]) * dt, x[1] + x[2] * math.sin(x[3]) * dt,
                x[2] + u[0] * dt, x[3] + u[1] * dt]
    return [a + b * dt for a, b in zip(x, u)]


def clamp(model: str, u: Sequence[float], agent: Mapping[str, Any]) -> List[float]:
    if model == "dubins":
        return [min(max(u[0], agent["a_min"]), agent["a_max"]),
                min(max(u[1], -agent["omega_max"]), agent["omega_max"])]
    speed = math.hypot(u[0], u[1])
    k = agent["v_max"] / speed if speed > agent["v_max"] else 1.0
    return [u[0] * k, u[1] * k, 0.0, 0.0, 0.0, 0.0]


class RaceInfo:
    """A race's definition (defaults filled in by the daemon, else /api/v1/info's) and track."""

    def __init__(self, client: RapidClient, race_id: str, info: Optional[Dict[str, Any]] = None,
                 track: Optional[Track] = None) -> None:
        self.race_id = race_id
        race = client.race(race_id)
        self.race = race
        d = race.get("definition", {})
        self.definition = d
        info = info or client.info()
        planner = dict(_planner_defaults(info))
        planner.update(d.get("planner", {}))
        self.planner = planner
        self.horizon = int(planner["horizon"])
        self.dt = float(planner["dt"])
        self.d_min = float(planner["d_min"])
        self.agents: Dict[str, Dict[str, Any]] = {}
        self.order: List[str] = []
        for a in d.get("agents", []):
            model = a.get("model", "dubins")
            merged = dict(_model_limits(info, model))
            merged.update(a)
            merged.setdefault("planner", "rapid")
            self.agents[a["id"]] = merged
            self.order.append(a["id"])
        self.track = track or Track(client.track(d.get("track") or race["track"]))


def _planner_defaults(info: Mapping[str, Any]) -> Mapping[str, Any]:
    for key in ("planner_defaults", "planner", "defaults"):
        v = info.get(key)
        if isinstance(v, Mapping):
            return v.get("planner", v) if key == "defaults" else v
    return {"horizon": 5, "dt": 0.1, "d_min": 0.3}


def _model_limits(info: Mapping[str, Any], model: str) -> Mapping[str, Any]:
    models = info.get("models")
    entry: Any = None
    if isinstance(models, Mapping):
        entry = models.get(model)
    elif isinstance(models, list):
        entry = next((m for m in models if isinstance(m, Mapping) and m.get("name") == model), None)
    fallback = {"v_max": 2.5, "v_min": 0.0, "a_min": -4.0, "a_max": 2.0, "omega_max": 3.0,
                "radius": 0.15}
    if model == "quadrotor":
        fallback["v_max"] = 1.8
    if isinstance(entry, Mapping):
        limits = entry.get("defaults") or entry.get("limits") or entry.get("default_limits") or {}
        fallback.update({k: v for k, v in limits.items() if isinstance(v, (int, float))})
    return fallback


def close(a: Sequence[float], b: Sequence[float], tol: float) -> bool:
    return len(a) == len(b) and all(abs(x - y) <= tol for x, y in zip(a, b))


def plan_problems(answer: Mapping[str, Any], sent: Mapping[str, Sequence[float]], ego: str,
                  race: RaceInfo, check_track: bool = True) -> List[str]:
    """Everything wrong with one plan answer ([] when it is right)."""
    p: List[str] = []
    T = race.horizon
    ego_agent = race.agents[ego]
    if answer.get("ego") != ego:
        p.append(f"ego {answer.get('ego')!r} != {ego!r}")
    if answer.get("planner") != ego_agent["planner"]:
        p.append(f"planner {answer.get('planner')!r} != {ego_agent['planner']!r}")
    status = answer.get("status")
    if status not in STATUSES:
        p.append(f"status {status!r}")
    if answer.get("fallback") != (status != "solved"):
        p.append(f"fallback {answer.get('fallback')!r} with status {status!r}")
    if answer.get("reason") not in REASONS:
        p.append(f"reason {answer.get('reason')!r}")
    for key in ("solver_status", "alpha", "solve_ms", "iterations", "constraint_violation",
                "plan_violation", "progress", "plans"):
        if key not in answer:
            p.append(f"missing {key}")
    if p:
        return p
    for agent_id in sent:
        if agent_id not in answer["progress"]:
            p.append(f"progress lacks {agent_id}")
    plans = answer["plans"]
    if ego not in plans:
        return p + [f"no plan for the ego {ego}"]
    if ego_agent["planner"] == "rapid" and set(plans) != set(sent):
        p.append(f"RAPID plans {sorted(plans)} != present agents {sorted(sent)}")
    if ego_agent["planner"] == "reactive" and set(plans) != {ego}:
        p.append(f"reactive plans {sorted(plans)} != the ego's")
    for agent_id, plan in plans.items():
        if agent_id not in race.agents:
            p.append(f"plan of unknown agent {agent_id}")
            continue
        a = race.agents[agent_id]
        model = a["model"]
        xs, us = plan.get("states"), plan.get("controls")
        if not isinstance(xs, list) or not isinstance(us, list):
            p.append(f"{agent_id}: states/controls missing")
            continue
        if len(xs) != T + 1 or len(us) != T:
            p.append(f"{agent_id}: {len(xs)} states / {len(us)} controls for horizon {T}")
            continue
        if any(len(x) != NX[model] for x in xs) or any(len(u) != NU[model] for u in us):
            p.append(f"{agent_id}: wrong row sizes")
            continue
        if agent_id in sent and not close(xs[0], sent[agent_id], DYN_TOL):
            p.append(f"{agent_id}: states[0] {xs[0]} != sent {list(sent[agent_id])}")
        for t in range(T):
            want = f(model, xs[t], us[t], race.dt)
            if not close(xs[t + 1], want, DYN_TOL):
                err = max(abs(x - y) for x, y in zip(xs[t + 1], want))
                p.append(f"{agent_id}: states[{t + 1}] != f(states[{t}], controls[{t}]) "
                         f"(max error {err:.3g})")
        for t, u in enumerate(us):
            if model == "dubins":
                if not (a["a_min"] - BOUND_TOL <= u[0] <= a["a_max"] + BOUND_TOL):
                    p.append(f"{agent_id}: controls[{t}] a={u[0]} outside [{a['a_min']}, {a['a_max']}]")
                if abs(u[1]) > a["omega_max"] + BOUND_TOL:
                    p.append(f"{agent_id}: controls[{t}] omega={u[1]} beyond {a['omega_max']}")
            else:
                if math.hypot(u[0], u[1]) > a["v_max"] + BOUND_TOL:
                    p.append(f"{agent_id}: controls[{t}] planar speed beyond {a['v_max']}")
        if model == "dubins":
            for t in range(1, T + 1):
                v = xs[t][2]
                if not (a["v_min"] - BOUND_TOL <= v <= a["v_max"] + BOUND_TOL):
                    p.append(f"{agent_id}: states[{t}] v={v} outside [{a['v_min']}, {a['v_max']}]")
        if check_track and status == "solved":
            hint = answer["progress"].get(agent_id, {}).get("s")
            for t in range(POSITION_LAG[model], T + 1):
                s, e, wl, wr = race.track.project(xs[t][0], xs[t][1], hint)
                r = a["radius"]
                if wl - e < r - TRACK_TOL or wr + e < r - TRACK_TOL:
                    p.append(f"{agent_id}: states[{t}] off the track margins: s={s:.3f} e={e:.4f} "
                             f"w_left={wl:.3f} w_right={wr:.3f} radius={r}")
    if status == "solved" and ego_agent["planner"] == "rapid":
        ids = [i for i in plans if i in race.agents]
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                xi, xj = plans[ids[i]]["states"], plans[ids[j]]["states"]
                lag = max(POSITION_LAG[race.agents[ids[i]]["model"]],
                          POSITION_LAG[race.agents[ids[j]]["model"]])
                for t in range(lag, min(len(xi), len(xj))):
                    d = math.hypot(xi[t][0] - xj[t][0], xi[t][1] - xj[t][1])
                    if d < race.d_min - BOUND_TOL:
                        p.append(f"{ids[i]}-{ids[j]}: planned distance {d:.4f} < d_min "
                                 f"{race.d_min} at t={t}")
    return p


def drive(client: RapidClient, race: RaceInfo, states: Dict[str, List[float]], steps: int,
          egos: Optional[Sequence[str]] = None, certify_every: int = 0,
          stream: Any = None) -> List[Tuple[Dict[str, Any], Dict[str, Any], List[str]]]:
    """The closed loop: every step each ego (default: every agent) plans from the current states
    of the racing agents; each agent that planned applies the first control of its own plan
    (clamped, as the simulator does); the others keep a constant control (zero). Agents past the
    finish line leave. Returns (request, answer, problems) per plan. ``stream``: a RaceStream
    to plan over the WebSocket instead of HTTP."""
    egos = list(egos or race.order)
    out: List[Tuple[Dict[str, Any], Dict[str, Any], List[str]]] = []
    racing = [i for i in race.order if i in states]
    progress: Dict[str, float] = {}
    for k in range(steps):
        if not racing:
            break
        snapshot = {i: list(states[i]) for i in racing}
        controls: Dict[str, List[float]] = {}
        for ego in [e for e in egos if e in racing]:
            certify = bool(certify_every) and k % certify_every == 0 and \
                race.agents[ego]["planner"] == "rapid"
            request = {"states": snapshot, "ego": ego, "stamp": k * race.dt}
            if certify:
                request["certify"] = True
            if stream is not None:
                answer = stream.plan(snapshot, ego=ego, stamp=k * race.dt,
                                     certify=True if certify else None)
            else:
                answer = client.plan(race.race_id, snapshot, ego=ego, stamp=k * race.dt,
                                     certify=True if certify else None)
            problems = plan_problems(answer, snapshot, ego, race)
            if certify and "nash_gap" not in answer:
                problems.append("certify: true but no nash_gap")
            out.append((request, answer, problems))
            for i, pr in answer.get("progress", {}).items():
                if isinstance(pr, Mapping) and isinstance(pr.get("s"), (int, float)):
                    progress[i] = float(pr["s"])
            a = race.agents[ego]
            controls[ego] = clamp(a["model"], answer["plans"][ego]["controls"][0], a)
        for i in list(racing):
            a = race.agents[i]
            u = controls.get(i, [0.0] * NU[a["model"]])
            states[i] = f(a["model"], states[i], u, race.dt)
            s = race.track.project(states[i][0], states[i][1], progress.get(i))[0]
            if s >= race.track.finish_s:
                racing.remove(i)
    return out


def same(a: Any, b: Any, tol: float = 1e-12) -> bool:
    """Equal JSON values (numbers to a relative 1e-12: a float's text round trip)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b or abs(a - b) <= tol * max(abs(a), abs(b), 1.0)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k], tol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y, tol) for x, y in zip(a, b))
    return a == b


def diff(a: Any, b: Any, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{path}: keys {sorted(a)} vs {sorted(b)}"
        for k in a:
            d = diff(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return ""
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = diff(x, y, f"{path}[{i}]")
            if d:
                return d
        return ""
    return "" if same(a, b) else f"{path}: {a!r} vs {b!r}"
