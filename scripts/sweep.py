#!/usr/bin/env python3
"""Parameter sweep of RAPID's settings over the paper's tournament protocols (docs/sweep.md).

Runs `rapid tournament` for every (configuration, protocol, seed) and prints one Markdown table
row per configuration, the seeds pooled. Standard library only. Reporting seed 7 is refused: the
sweep chooses defaults, seed 7 then reports them (README).

    scripts/sweep.py --rapid build/release/apps/rapid/rapid --seeds 11,12,13 --starts 12 \
        --protocols T1,T3 --out out/sweep     # the grid below, one JSON per run in out/sweep/
    scripts/sweep.py ... --only base,aa0.3      # a subset of the grid, by name
    scripts/sweep.py ... --table                # re-print the table from the JSON files

Runs whose JSON exists are not run again (--force re-runs them). docs/sweep.md has the results.

Protocols (as in the README's tables): T1 RAPID vs SE-IBR (Dubins, hairpin, 2.4 / 2.5 m/s),
T1r RAPID vs reactive MPC (same), T3 RAPID vs reactive MPC (quadrotor, hairpin, 1.5 / 1.8),
T1k RAPID vs reactive MPC (Dubins, kidney), T4 RAPID vs two reactive MPC (quadrotor, narrow,
1.5 / 1.65 / 1.8). --rule prints, per configuration, the defaults rule's figures (docs/sweep.md):
ego wins summed over the seeds and protocols, then ego-caused collisions, then ego off-track steps.
"""
import argparse
import json
import os
import subprocess
import sys

# name -> flags of `rapid tournament`. One setting at a time around the defaults of commit 9cdf879
# (alpha_active 0.1, alpha_inactive 0, D 2.25 m^2, d_min 0.3 m, safety margin 0.1 m, horizon 5),
# every entry explicit so that the table does not move with later defaults (the sweep chose
# safety margin 0.2 m, the default since).
OLD_MARGIN = ["--safety-margin", "0.1"]
GRID = {
    "base": OLD_MARGIN,
    "aa0.03": OLD_MARGIN + ["--alpha-active", "0.03"],
    "aa0.3": OLD_MARGIN + ["--alpha-active", "0.3"],
    "aa1": OLD_MARGIN + ["--alpha-active", "1.0"],
    "ai0.03": OLD_MARGIN + ["--alpha-inactive", "0.03"],
    "D1": OLD_MARGIN + ["--active-threshold-m2", "1.0"],
    "D4": OLD_MARGIN + ["--active-threshold-m2", "4.0"],
    "D9": OLD_MARGIN + ["--active-threshold-m2", "9.0"],
    "sm0.05": ["--safety-margin", "0.05"],
    "sm0.2": ["--safety-margin", "0.2"],
    "dmin0.4": OLD_MARGIN + ["--d-min", "0.4"],
    "H8": OLD_MARGIN + ["--horizon", "8"],
    # Equilibrium selection (docs/equilibrium.md), around the defaults of 2026-12 (margin 0.2).
    "eq_pot": ["--equilibrium", "potential"],
    "eq_best2": ["--equilibrium", "ego_best", "--equilibrium-starts", "2"],
    "eq_best3": ["--equilibrium", "ego_best", "--equilibrium-starts", "3"],
}

PROTOCOLS = {
    "T1": ["--track", "hairpin", "--ego", "rapid", "--opponent", "seibr"],
    "T1r": ["--track", "hairpin", "--ego", "rapid", "--opponent", "reactive"],
    "T3": ["--track", "hairpin", "--model", "quadrotor", "--ego", "rapid", "--opponent",
           "reactive"],
    "T1k": ["--track", "tests/data/kidney.csv", "--ego", "rapid", "--opponent", "reactive"],
    "T4": ["--agents", "3", "--model", "quadrotor", "--ego", "rapid", "--opponent", "reactive"],
}


def run(args, name, flags, proto, seed):
    path = os.path.join(args.out, f"{name}_{proto}_s{seed}.json")
    if os.path.exists(path) and not args.force:
        return path
    starts = args.starts if proto != "T4" else args.starts_t4
    cmd = ["nice", "-n", "10", args.rapid, "tournament", *PROTOCOLS[proto], "--starts",
           str(starts), "--seed", str(seed), "--jobs", str(args.jobs), "--no-races", "--json",
           path[:-5] + ".partial.json", *flags]
    print(" ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.replace(path[:-5] + ".partial.json", path)
    return path


def pooled(args, name, proto):
    tot = {}
    for seed in args.seeds:
        path = os.path.join(args.out, f"{name}_{proto}_s{seed}.json")
        if not os.path.exists(path):
            return None
        with open(path) as f:
            d = json.load(f)
        for k in ("starts", "ego_wins", "overtakes", "overtake_chances", "defends",
                  "defend_chances", "collisions", "ego_collisions_caused", "ego_offtrack_steps"):
            tot[k] = tot.get(k, 0) + d[k]
        by = d.get("ego_first_by_start", [])
        tot["by_start"] = [[a[0] + b[0], a[1] + b[1]]
                           for a, b in zip(tot.get("by_start", [[0, 0]] * len(by)), by)]
        tot["ego_ms"] = tot.get("ego_ms", []) + [d["solve_ms"]["ego"]["mean"]]
    return tot


def table(args, names):
    protos = args.protocols.split(",")
    head = ["config", "flags"]
    if "T1" in protos:
        head += ["T1 wins", "T1 ovt / def", "T1 coll (ego-caused)", "T1 ego off"]
    if "T1r" in protos:
        head += ["T1r ovt / def", "T1r coll (ego-caused)"]
    if "T1k" in protos:
        head += ["T1k ovt / def", "T1k coll (ego-caused)"]
    if "T3" in protos:
        head += ["T3 ovt / def", "T3 coll (ego-caused)"]
    if "T4" in protos:
        head += ["T4 1st from 1st / 2nd / 3rd", "T4 coll (ego-caused)"]
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for name in names:
        cells = [name, " ".join(GRID[name])]
        for proto in protos:
            t = pooled(args, name, proto)
            width = {"T1": 4, "T1r": 2, "T1k": 2, "T3": 2, "T4": 2}[proto]
            if not t:
                cells += ["-"] * width
                continue
            coll = f"{t['collisions']} ({t['ego_collisions_caused']})"
            if proto == "T4":
                cells += [" / ".join(f"{w}/{n}" for w, n in t["by_start"]), coll]
                continue
            ovt_def = (f"{t['overtakes']}/{t['overtake_chances']} / "
                       f"{t['defends']}/{t['defend_chances']}")
            if proto == "T1":
                cells += [f"{t['ego_wins']}/{t['starts']}", ovt_def, coll,
                          str(t["ego_offtrack_steps"])]
            else:
                cells += [ovt_def, coll]
        print("| " + " | ".join(cells) + " |")


def rule(args, names):
    """The defaults rule: most ego wins, then fewest ego-caused collisions, then off-track steps."""
    rows = []
    for name in names:
        totals = [pooled(args, name, proto) for proto in args.protocols.split(",")]
        if any(t is None for t in totals):
            continue
        rows.append((name, sum(t["ego_wins"] for t in totals),
                     sum(t["ego_collisions_caused"] for t in totals),
                     sum(t["ego_offtrack_steps"] for t in totals)))
    rows.sort(key=lambda r: (-r[1], r[2], r[3]))
    print("| config | ego wins | ego-caused collisions | ego off-track steps |")
    print("| --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rapid", default="build/release/apps/rapid/rapid")
    ap.add_argument("--seeds", default="11,12,13")
    ap.add_argument("--starts", type=int, default=12, help="races per seed (T1, T1r, T3)")
    ap.add_argument("--starts-t4", type=int, default=9, help="races per seed (T4)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="out/sweep")
    ap.add_argument("--only", default="", help="comma-separated grid names")
    ap.add_argument("--protocols", default="T1,T1r,T3,T4")
    ap.add_argument("--table", action="store_true", help="only print the table")
    ap.add_argument("--force", action="store_true", help="re-run existing results")
    ap.add_argument("--rule", action="store_true", help="also print the defaults rule's ranking")
    args = ap.parse_args()
    args.seeds = [int(s) for s in args.seeds.split(",")]
    if 7 in args.seeds:
        sys.exit("seed 7 is the reporting seed: sweep on other seeds")
    names = [n for n in args.only.split(",") if n] or list(GRID)
    for n in names:
        if n not in GRID:
            sys.exit(f"unknown grid entry {n} (known: {', '.join(GRID)})")
    os.makedirs(args.out, exist_ok=True)
    if not args.table:
        for name in names:
            for proto in args.protocols.split(","):
                for seed in args.seeds:
                    run(args, name, GRID[name], proto, seed)
    table(args, names)
    if args.rule:
        print()
        rule(args, names)


if __name__ == "__main__":
    main()
