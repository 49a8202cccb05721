// Everything the dashboard knows about one race, built from the daemon's events in seq order
// (WebSocket watch messages or log records turned into them): one frame per snapshot, each with
// the counters as of that snapshot, so the live view and the replay slider draw the same thing.
//
// A frame of a simulated race is the snapshot after step k (sim_step's `next`: states, progress,
// off-track, collisions, finishers) with the plans and solve times of step k that led there. A
// frame of a race driven from outside is one stamp of plan requests (plan_served): the states the
// client sent, the planned horizons and progress the daemon answered; off-track and collisions
// there are the dashboard's own check (the daemon does not judge snapshots it is only sent).

import { agentColor } from "./colors.js";

const FALLBACK_FREE = new Set(["", "solved"]);

export class RaceModel {
  constructor(raceId, race, track) {
    this.raceId = raceId;
    this.track = track;
    const def = race.definition;
    this.definition = def;
    this.options = def.planner;
    this.agents = def.agents.map((a, i) => ({
      index: i, id: a.id, planner: a.planner, model: a.model, vMax: a.v_max,
      radius: a.radius, color: agentColor(i),
    }));
    this.byId = new Map(this.agents.map((a) => [a.id, a]));
    this.simState = race.simulation || "idle";
    this.clear();
  }

  clear() {
    this.frames = [];
    this.events = [];
    this.eventVersion = 0;
    this.result = null;
    this.mode = null;  // "sim" or "plan"
    this.lastSeq = 0;
    this.runStartSeq = 0;
  }

  get last() { return this.frames.length - 1; }

  // Applies one event; returns true when something to draw changed.
  apply(m) {
    if (typeof m.seq === "number") this.lastSeq = m.seq;
    switch (m.type) {
      case "sim_step": return this.applySimStep(m);
      case "plan_served": return this.applyPlan(m);
      case "sim_reset":
        this.clear();
        this.runStartSeq = m.seq || 0;
        this.simState = "idle";
        return true;
      case "sim_state":
        this.simState = m.state;
        if (m.result) this.applyResult(m.result);
        return true;
      case "race_deleted":
        this.simState = "deleted";
        this.pushEvent("state", this.now(), "the race was deleted", []);
        return true;
      default:
        return false;
    }
  }

  now() { return this.frames.length ? this.frames[this.last].time : 0; }

  startFrame(kind, seq) {
    const prev = this.frames.length ? this.frames[this.last] : null;
    const f = {
      seq, kind, step: prev ? prev.step + 1 : 0, time: 0,
      states: prev ? { ...prev.states } : {},
      progress: prev ? { ...prev.progress } : {},
      plans: prev ? { ...prev.plans } : {},       // each agent's latest own plan
      joint: prev ? { ...prev.joint } : {},       // what each planner predicted for the others
      status: prev ? { ...prev.status } : {},
      reason: prev ? { ...prev.reason } : {},
      alpha: prev ? { ...prev.alpha } : {},
      solveNow: {},                               // solve times of this frame only
      offtrack: [], collisions: [], finishedNow: [],
      counts: prev ? structuredClone(prev.counts) : this.zeroCounts(),
      finishTime: prev ? { ...prev.finishTime } : {},
      fresh: {},                                  // agents that planned in this frame
    };
    this.frames.push(f);
    return f;
  }

  zeroCounts() {
    const c = {};
    for (const a of this.agents) c[a.id] = { collisions: 0, offtrack: 0, fallbacks: 0, plans: 0 };
    return c;
  }

  applySimStep(m) {
    if (this.mode !== "sim" || (m.step === 0 && this.frames.length)) {
      // A new run: after a reset, or a start after a finished run (no reset record then).
      this.clear();
      this.runStartSeq = m.seq || 0;
    }
    this.mode = "sim";
    if (m.step === 0 || !this.frames.length) {
      // The initial snapshot, so trails start on the grid.
      const f0 = this.startFrame("sim", m.seq);
      f0.step = m.step;
      f0.time = m.time;
      f0.states = { ...m.states };
      // sim_step carries the events of the snapshot it led to, never those of the initial one
      // (the result counts them): the same rule, applied here, keeps the board equal to it.
      if (m.step === 0) this.judgeCollisions(f0);
    }
    const prevProgress = this.frames[this.last].progress;
    const f = this.startFrame("sim", m.seq);
    f.step = m.step + 1;  // the snapshot this step led to
    f.time = m.next.time;
    f.states = { ...f.states, ...m.next.states };
    f.progress = { ...f.progress, ...m.next.progress };
    for (const [id, plan] of Object.entries(m.plans || {})) { f.plans[id] = plan; f.fresh[id] = true; }
    for (const [id, j] of Object.entries(m.joint_plans || {})) f.joint[id] = j;
    const planTime = m.time;
    for (const a of this.agents) {
      const id = a.id;
      const st = (m.status || {})[id] ?? "";
      if (st === "") continue;  // did not plan (finished)
      f.status[id] = st;
      f.reason[id] = (m.reason || {})[id] ?? "";
      f.alpha[id] = (m.alpha || {})[id] ?? null;
      const ms = (m.solve_ms || {})[id];
      const fallback = !FALLBACK_FREE.has(st);
      f.counts[id].plans += 1;
      if (fallback) {
        f.counts[id].fallbacks += 1;
        const was = this.frames.length > 1 ? this.frames[this.last - 1].status[id] : "solved";
        if (was !== st) this.pushEvent("fallback", planTime, `${id}: ${st} (${f.reason[id] || "?"})`, [id]);
      }
      if (typeof ms === "number") f.solveNow[id] = { t: planTime, ms, fallback, status: st };
    }
    this.noteOfftrack(f, m.next.offtrack || []);
    for (const c of m.next.collisions || []) this.noteCollision(f, c);
    for (const id of m.next.finished || []) {
      const s0 = prevProgress[id]?.s, s1 = f.progress[id]?.s;
      let t = f.time;
      if (s0 !== undefined && s1 !== undefined && s1 > s0) {
        const dt = f.time - this.frames[this.last - 1].time;
        t = f.time - dt + dt * Math.min(1, Math.max(0, (this.track.finishS - s0) / (s1 - s0)));
      }
      f.finishTime[id] = t;
      f.finishedNow.push(id);
      this.pushEvent("finished", f.time, `${id} finished (${t.toFixed(2)} s)`, [id]);
    }
    return true;
  }

  applyPlan(m) {
    const req = m.request || {}, res = m.response || {};
    const ego = res.ego || req.ego || this.agents[0].id;
    const stamp = typeof req.stamp === "number" ? req.stamp : (res.stamp ?? 0);
    if (this.mode !== "plan") { this.clear(); this.runStartSeq = m.seq || 0; }
    this.mode = "plan";
    let f = this.frames.length ? this.frames[this.last] : null;
    // One stamp, many egos (a client asks once per agent it drives): one frame.
    const newFrame = !f || f.time !== stamp || f.fresh[ego];
    if (newFrame) {
      f = this.startFrame("plan", m.seq);
      f.time = stamp;
      f.step = this.frames.length - 1;
      // Agents left out of the request are out of the race (finished or removed).
      f.states = {};
      f.progress = {};
    }
    for (const [id, x] of Object.entries(req.states || {})) f.states[id] = x;
    for (const [id, p] of Object.entries(res.progress || {})) f.progress[id] = p;
    const plans = res.plans || {};
    if (plans[ego]) f.plans[ego] = plans[ego];
    const others = {};
    for (const [id, p] of Object.entries(plans)) if (id !== ego) others[id] = p;
    f.joint[ego] = others;
    f.fresh[ego] = true;
    f.status[ego] = res.status || "";
    f.reason[ego] = res.reason || "";
    f.alpha[ego] = res.alpha ?? null;
    if (f.counts[ego]) {
      f.counts[ego].plans += 1;
      if (res.fallback) {
        f.counts[ego].fallbacks += 1;
        const was = this.frames.length > 1 ? this.frames[this.last - 1].status[ego] : "solved";
        if (was !== res.status) this.pushEvent("fallback", stamp, `${ego}: ${res.status} (${res.reason})`, [ego]);
      }
    }
    if (typeof res.solve_ms === "number") {
      f.solveNow[ego] = { t: stamp, ms: res.solve_ms, fallback: !!res.fallback, status: res.status };
    }
    if (newFrame) this.judgeSnapshot(f);
    return true;
  }

  // Off-track and collisions of a snapshot sent from outside, by the simulator's rules
  // (docs/race_log.md): centre beyond a half-width minus the radius; centres closer than d_min.
  judgeSnapshot(f) {
    const off = [];
    for (const [id, p] of Object.entries(f.progress)) {
      const a = this.byId.get(id);
      if (!a) continue;
      const [wl, wr] = this.track.widthsAt(p.s);
      if (p.e > wl - a.radius || p.e < -(wr - a.radius)) off.push(id);
    }
    this.noteOfftrack(f, off);
    this.judgeCollisions(f);
  }

  judgeCollisions(f) {
    const ids = Object.keys(f.states).filter((id) => this.byId.has(id));
    for (let i = 0; i < ids.length; i++) {
      for (let j = i + 1; j < ids.length; j++) {
        const xa = f.states[ids[i]], xb = f.states[ids[j]];
        const d = Math.hypot(xa[0] - xb[0], xa[1] - xb[1]);
        if (d < this.options.d_min) {
          const [a, b] = this.byId.get(ids[i]).index < this.byId.get(ids[j]).index
            ? [ids[i], ids[j]] : [ids[j], ids[i]];
          this.noteCollision(f, { a, b, distance: d, x: (xa[0] + xb[0]) / 2, y: (xa[1] + xb[1]) / 2 });
        }
      }
    }
  }

  noteOfftrack(f, ids) {
    const before = this.frames.length > 1 ? this.frames[this.last - 1].offtrack : [];
    for (const id of ids) {
      if (!f.counts[id]) continue;
      f.counts[id].offtrack += 1;
      f.offtrack.push(id);
      if (!before.includes(id)) this.pushEvent("offtrack", f.time, `${id} off the track`, [id]);
    }
  }

  noteCollision(f, c) {
    f.collisions.push(c);
    if (f.counts[c.a]) f.counts[c.a].collisions += 1;
    if (f.counts[c.b]) f.counts[c.b].collisions += 1;
    // A pair that stays in contact is one entry in the list, with the snapshots counted.
    const before = this.frames.length > 1 ? this.frames[this.last - 1].collisions : [];
    if (before.some((p) => p.a === c.a && p.b === c.b)) {
      const e = this.events.findLast((x) => x.kind === "collision" && x.agents[0] === c.a && x.agents[1] === c.b);
      if (e) {
        e.repeat = (e.repeat || 1) + 1;
        e.text = `collision ${c.a} / ${c.b} (${c.distance.toFixed(2)} m apart), ${e.repeat} snapshots in contact`;
        this.eventVersion += 1;
        return;
      }
    }
    this.pushEvent("collision", f.time,
                   `collision ${c.a} / ${c.b} (${c.distance.toFixed(2)} m apart)`, [c.a, c.b]);
  }

  // The summary of a finished or stopped simulation: the exact finish times.
  applyResult(result) {
    this.result = result;
    if (!this.frames.length) return;
    const f = this.frames[this.last];
    (result.agents || []).forEach((a, i) => {
      const id = a.id ?? this.agents[i]?.id;
      if (id && typeof result.finish_time?.[i] === "number") f.finishTime[id] = result.finish_time[i];
    });
  }

  pushEvent(kind, time, text, agents) {
    this.eventVersion += 1;
    this.events.push({ kind, time, text, agents, frame: this.frames.length - 1 });
  }

  // ---- views of frame k (the live view is k = last) ----

  trail(id, k) {
    const out = [];
    for (let i = 0; i <= k && i < this.frames.length; i++) {
      const x = this.frames[i].states[id];
      if (x) out.push([x[0], x[1]]);
    }
    return out;
  }

  solveSeries(k) {
    const series = new Map(this.agents.map((a) => [a.id, []]));
    for (let i = 0; i <= k && i < this.frames.length; i++) {
      for (const [id, p] of Object.entries(this.frames[i].solveNow)) series.get(id)?.push(p);
    }
    return series;
  }

  collisionsUpTo(k) {
    const out = [];
    for (let i = 0; i <= k && i < this.frames.length; i++) out.push(...this.frames[i].collisions);
    return out;
  }

  eventsUpTo(k) { return this.events.filter((e) => e.frame <= k); }

  // When agent `id` reached arc length s, looking back from frame k (linear between frames).
  timeAtS(id, s, k) {
    for (let i = k; i > 0; i--) {
      const p1 = this.frames[i].progress[id], p0 = this.frames[i - 1].progress[id];
      if (!p1 || !p0) continue;
      if (p0.s <= s && s <= p1.s) {
        const f = p1.s > p0.s ? (s - p0.s) / (p1.s - p0.s) : 1;
        return this.frames[i - 1].time + f * (this.frames[i].time - this.frames[i - 1].time);
      }
    }
    return null;
  }

  // Rows in race order: finished agents by finish time, then the others by progress.
  leaderboard(k) {
    const f = this.frames[k];
    if (!f) return this.agents.map((a, i) => ({ agent: a, position: i + 1, empty: true }));
    const rows = this.agents.map((a) => {
      const p = f.progress[a.id];
      const x = f.states[a.id];
      return {
        agent: a,
        s: p ? p.s : null,
        e: p ? p.e : null,
        speed: x && a.model === "dubins" ? x[2] : this.speedFromStates(a.id, k),
        finishTime: f.finishTime[a.id],
        status: f.status[a.id] || "",
        reason: f.reason[a.id] || "",
        alpha: f.alpha[a.id],
        counts: f.counts[a.id],
        offtrackNow: f.offtrack.includes(a.id),
        collidingNow: f.collisions.some((c) => c.a === a.id || c.b === a.id),
        present: !!x,
      };
    });
    rows.sort((r1, r2) => {
      const f1 = r1.finishTime !== undefined, f2 = r2.finishTime !== undefined;
      if (f1 && f2) return r1.finishTime - r2.finishTime;
      if (f1 !== f2) return f1 ? -1 : 1;
      return (r2.s ?? -Infinity) - (r1.s ?? -Infinity);
    });
    const lead = rows[0];
    rows.forEach((r, i) => {
      r.position = i + 1;
      if (i === 0 || r.s === null) { r.gapM = null; r.gapS = null; return; }
      if (r.finishTime !== undefined && lead.finishTime !== undefined) {
        r.gapS = r.finishTime - lead.finishTime;
        r.gapM = 0;
        return;
      }
      r.gapM = (lead.s ?? r.s) - r.s;
      const t = this.timeAtS(lead.agent.id, r.s, k);
      r.gapS = t === null ? null : f.time - t;
    });
    return rows;
  }

  speedFromStates(id, k) {
    if (k < 1) return null;
    const a = this.frames[k].states[id], b = this.frames[k - 1].states[id];
    const dt = this.frames[k].time - this.frames[k - 1].time;
    if (!a || !b || !(dt > 0)) return null;
    return Math.hypot(a[0] - b[0], a[1] - b[1]) / dt;
  }

  isAlphaActive(alpha) {
    return typeof alpha === "number" && alpha > (this.options.alpha_inactive ?? 0) + 1e-12;
  }

  // The race as JSON: its definition, the track's name, every frame and event, the result.
  toJSON() {
    return {
      schema: "rapid.dashboard/1",
      race_id: this.raceId,
      exported: new Date().toISOString(),
      track: this.track.name,
      definition: this.definition,
      simulation: this.simState,
      mode: this.mode,
      result: this.result,
      frames: this.frames.map((f) => ({
        seq: f.seq, kind: f.kind, step: f.step, time: f.time, states: f.states,
        progress: f.progress, status: f.status, reason: f.reason, alpha: f.alpha,
        solve_ms: Object.fromEntries(Object.entries(f.solveNow).map(([id, p]) => [id, p.ms])),
        plans: Object.fromEntries(Object.keys(f.fresh).map((id) => [id, f.plans[id]])),
        offtrack: f.offtrack, collisions: f.collisions, finished: f.finishedNow,
        finish_time: f.finishTime,
      })),
      events: this.events,
    };
  }
}

// A race's log cut into runs: a simulation from its step 0 (after a reset, or a start after a
// finished run) or a stretch of plan requests. Each run is a list of watch-mode messages.
export function splitRuns(messages) {
  const runs = [];
  let cur = null;
  for (const m of messages) {
    const kind = m.type === "sim_step" ? "sim" : m.type === "plan_served" ? "plan" : null;
    const boundary = !cur || m.type === "sim_reset" || (kind === "sim" && m.step === 0 && cur.count > 0) ||
      (kind && cur.kind && kind !== cur.kind);
    if (boundary) {
      cur = { messages: [], kind: null, count: 0, firstSeq: m.seq, lastSeq: m.seq };
      runs.push(cur);
    }
    cur.messages.push(m);
    cur.lastSeq = m.seq;
    if (kind) { cur.kind = kind; cur.count += 1; }
  }
  return runs.filter((r) => r.count > 0);
}
