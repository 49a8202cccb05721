#!/usr/bin/env python3
"""The paper's tables (README) with each NLP solver on the same starts (issue 14's acceptance).

Runs `rapid tournament --solver S` for every solver, protocol and seed, the starts of a seed being
the same for every solver (they depend on the seed only), and prints per protocol one Markdown
row per (solver, seed) plus the judgement: on each seed, the difference between the solvers'
outcomes, against Ipopt's own seed-to-seed spread (max - min of its per-race rates over the
seeds). Standard library only; one JSON per run in --out (kept: runs whose JSON exists are not
run again, --force re-runs them).

    scripts/solver_tables.py --rapid build/release/apps/rapid/rapid --out out/solver_tables
    scripts/solver_tables.py ... --table     # re-print from the JSON files

Seeds: 7 with the README's race counts (T1 50, T1r 20, T3 20, T4 15) and the sweep's seeds
11, 12, 13 with the sweep's (12, T4 9). Protocols as scripts/sweep.py defines them.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sweep import PROTOCOLS  # noqa: E402  (the one definition of the protocols)
import sweep  # noqa: E402

README_STARTS = {"T1": 50, "T1r": 20, "T3": 20, "T4": 15}
SWEEP_STARTS = {"T1": 12, "T1r": 12, "T3": 12, "T4": 9}
# Per-race rates compared between solvers (T4: ego finishing first, any start).
METRICS = {
    "T1": ["wins", "overtakes", "defends", "collisions", "offtrack"],
    "T1r": ["wins", "overtakes", "defends", "collisions", "offtrack"],
    "T3": ["wins", "overtakes", "defends", "collisions", "offtrack"],
    "T4": ["wins", "collisions", "offtrack"],
}


def path_of(args, solver, proto, seed):
    return os.path.join(args.out, f"{solver}_{proto}_s{seed}.json")


def run(args, solver, proto, seed):
    starts = README_STARTS[proto] if seed == 7 else SWEEP_STARTS[proto]
    # sweep.run names its file <name>_<proto>_s<seed>.json and reads args.starts / starts_t4.
    ns = argparse.Namespace(out=args.out, force=args.force, starts=starts, starts_t4=starts,
                            rapid=args.rapid, jobs=args.jobs)
    return sweep.run(ns, solver, ["--solver", solver], proto, seed)


def outcome(d):
    n = d["starts"]
    wins = d["ego_wins"]
    return {
        "races": n,
        "wins": wins / n,
        "overtakes": d["overtakes"] / max(1, d["overtake_chances"]),
        "defends": d["defends"] / max(1, d["defend_chances"]),
        "collisions": d["collisions"] / n,
        "offtrack": d["ego_offtrack_steps"] / n,
        "text": (f"{wins}/{n} wins, ovt {d['overtakes']}/{d['overtake_chances']}, "
                 f"def {d['defends']}/{d['defend_chances']}, {d['collisions']} collisions "
                 f"({d['ego_collisions_caused']} ego-caused), {d['ego_offtrack_steps']} ego "
                 f"off-track steps, by start {d.get('ego_first_by_start')}; ego solve "
                 f"{d['solve_ms']['ego']['mean']:.2f} ms mean, fallbacks {d['ego_fallbacks']}"),
    }


def load(args, solver, proto, seed):
    p = path_of(args, solver, proto, seed)
    if not os.path.exists(p):
        return None
    with open(p) as f:
        return outcome(json.load(f))


def report(args):
    verdict_all = True
    for proto in args.protocols:
        print(f"\n### {proto}: {' '.join(PROTOCOLS[proto])}\n")
        print("| solver | seed | outcome |")
        print("| --- | --- | --- |")
        for seed in args.seeds:
            for solver in args.solvers:
                o = load(args, solver, proto, seed)
                print(f"| {solver} | {seed} | {o['text'] if o else '-'} |")
        ref = [load(args, args.solvers[0], proto, s) for s in args.seeds]
        if any(r is None for r in ref):
            continue
        print(f"\n{proto}: per-race rates; spread = max - min of {args.solvers[0]}'s over seeds "
              f"{', '.join(map(str, args.seeds))}; difference = |other - {args.solvers[0]}| on "
              "the same seed (same starts), largest over the seeds\n")
        print("| metric | spread | " + " | ".join(f"{s} difference" for s in args.solvers[1:])
              + " | within? |")
        print("| --- | --- |" + " --- |" * len(args.solvers[1:]) + " --- |")
        for m in METRICS[proto]:
            values = [r[m] for r in ref]
            spread = max(values) - min(values)
            cells, ok = [], True
            for solver in args.solvers[1:]:
                other = [load(args, solver, proto, s) for s in args.seeds]
                if any(o is None for o in other):
                    cells.append("-")
                    continue
                diff = max(abs(o[m] - r[m]) for o, r in zip(other, ref))
                cells.append(f"{diff:.3f}")
                ok = ok and diff <= spread + 1e-12
            verdict_all = verdict_all and ok
            print(f"| {m} | {spread:.3f} | " + " | ".join(cells) + f" | {'yes' if ok else 'no'} |")
    print(f"\nevery difference within the spread: {'yes' if verdict_all else 'no'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rapid", default="build/release/apps/rapid/rapid")
    ap.add_argument("--solvers", default="ipopt,ipm", help="the first is the reference")
    ap.add_argument("--seeds", default="7,11,12,13")
    ap.add_argument("--protocols", default="T1,T1r,T3,T4")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="out/solver_tables")
    ap.add_argument("--table", action="store_true", help="only print the tables")
    ap.add_argument("--force", action="store_true", help="re-run existing results")
    args = ap.parse_args()
    args.solvers = args.solvers.split(",")
    args.seeds = [int(s) for s in args.seeds.split(",")]
    args.protocols = args.protocols.split(",")
    for p in args.protocols:
        if p not in PROTOCOLS:
            sys.exit(f"unknown protocol {p} (known: {', '.join(PROTOCOLS)})")
    os.makedirs(args.out, exist_ok=True)
    if not args.table:
        # The fast solver first, so that a partial run already has every table once.
        for solver in reversed(args.solvers):
            for proto in args.protocols:
                for seed in args.seeds:
                    run(args, solver, proto, seed)
    report(args)


if __name__ == "__main__":
    main()
