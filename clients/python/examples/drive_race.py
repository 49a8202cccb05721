#!/usr/bin/env python3
"""Drive a two-agent race to the finish through the daemon's /plan route.

The client is the simulator here: every step each agent asks for its own plan (ego = itself,
from the true states of all racing agents), the first control of its own plan is clamped to its
bounds and applied with the model's dynamics (explicit Euler, exactly solver/src/dynamics.cpp),
time advances dt. An agent finishes in the step whose two snapshots straddle the finish line
(progress s from the daemon's answers, unwrapped); its finish time is linear in s between them,
as `rapid sim` counts it. A finished agent leaves the other agents' requests.

    .venv/bin/python clients/python/examples/drive_race.py --url http://127.0.0.1:8080 --track hairpin

with the installed client (clients/python/README.md: pip install ./clients/python).
"""
from __future__ import annotations

import argparse
import sys
from typing import Dict, List, Optional

from rapid_client import RapidClient, RapidError, Track, clamp_control, step_dynamics


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080", help="daemon base URL")
    parser.add_argument("--track", default="hairpin", help="a built-in or uploaded track")
    parser.add_argument("--steps", type=int, default=600, help="step limit")
    parser.add_argument("--token", default=None, help="bearer token, if the daemon needs one")
    parser.add_argument("--planners", default="rapid,reactive",
                        help="planner of each agent (rapid | reactive | seibr)")
    parser.add_argument("--vmax", default="2.4,2.5", help="v_max of each agent [m/s]")
    parser.add_argument("--keep", action="store_true", help="do not delete the race at the end")
    args = parser.parse_args(argv)

    planners = args.planners.split(",")
    vmax = [float(v) for v in args.vmax.split(",")]
    if len(planners) != 2 or len(vmax) != 2:
        parser.error("--planners and --vmax take two values")

    client = RapidClient(args.url, token=args.token)
    track = Track(client.track(args.track))
    ids = ["a0", "a1"]
    race_id = client.create_race(track=args.track, agents=[
        {"id": ids[k], "model": "dubins", "v_max": vmax[k], "planner": planners[k]}
        for k in range(2)])
    race = client.race(race_id)
    definition = race.get("definition", {})
    dt = float(definition.get("planner", {}).get("dt", 0.1))
    agents = {a["id"]: a for a in definition.get("agents", [])}
    # The race's own initial states when the daemon reports them, else the default grid.
    grid = track.grid(2)
    states: Dict[str, List[float]] = {}
    for k, agent_id in enumerate(ids):
        x0 = agents.get(agent_id, {}).get("initial_state")
        states[agent_id] = [float(v) for v in x0] if x0 else grid[k]
    limits = {i: agents.get(i, {"v_max": vmax[k]}) for k, i in enumerate(ids)}

    print(f"race {race_id} on {track.name}: finish at s = {track.finish_s:.2f} m, dt {dt} s")
    racing = list(ids)
    progress: Dict[str, float] = {}
    finish_time: Dict[str, float] = {}
    step = 0
    try:
        while racing and step < args.steps:
            snapshot = {i: states[i] for i in racing}
            controls: Dict[str, List[float]] = {}
            line = []
            for agent_id in racing:
                answer = client.plan(race_id, snapshot, ego=agent_id, stamp=step * dt)
                progress[agent_id] = float(answer["progress"][agent_id]["s"])
                own = answer["plans"][agent_id]
                controls[agent_id] = clamp_control("dubins", own["controls"][0], limits[agent_id])
                line.append(f"{agent_id} s={progress[agent_id]:6.2f} v={states[agent_id][2]:4.2f} "
                            f"{answer['status']:<16} {answer['solve_ms']:6.2f} ms")
            print(f"step {step:4d} t={step * dt:6.2f} | " + " | ".join(line))
            for agent_id in list(racing):
                if step == 0 and progress[agent_id] >= track.finish_s:
                    finish_time[agent_id] = 0.0  # started beyond the line
                    racing.remove(agent_id)
                    continue
                states[agent_id] = step_dynamics("dubins", states[agent_id], controls[agent_id], dt)
                # Progress of the new snapshot, near the last one: did it straddle the line?
                s_old = progress[agent_id]
                s_new = track.project(states[agent_id][0], states[agent_id][1], hint=s_old)[0]
                if s_old < track.finish_s <= s_new:
                    finish_time[agent_id] = (step + (track.finish_s - s_old) / (s_new - s_old)) * dt
                    progress[agent_id] = s_new
                    racing.remove(agent_id)
                    print(f"  {agent_id} finished at t = {finish_time[agent_id]:.3f} s")
            step += 1
    except RapidError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        if not args.keep:
            try:
                client.delete_race(race_id)
            except (RapidError, OSError):
                pass

    if finish_time:
        # Ties: the earlier interpolated time, then the lower grid index.
        winner = min(finish_time, key=lambda i: (finish_time[i], ids.index(i)))
        print(f"winner: {winner} ({finish_time[winner]:.3f} s); "
              + ", ".join(f"{i}: {finish_time[i]:.3f} s" if i in finish_time else f"{i}: DNF"
                          for i in ids))
    else:
        print(f"no winner after {step} steps: "
              + ", ".join(f"{i} at s = {progress.get(i, 0.0):.2f}" for i in ids))
    return 0


if __name__ == "__main__":
    sys.exit(main())
