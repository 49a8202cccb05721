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

On a Slurm cluster (docs/sweep.md, "On Slurm"), --slurm N submits the same sweep as a job array
of N tasks, task K running shard K/N of every run (`rapid tournament --shard K/N`), and a merge
job that starts when every task succeeded (--dependency=afterok) and writes each run's JSON with
`rapid tournament merge`: the same files the local run writes, solve times and "machine" aside.

    scripts/sweep.py ... --slurm 8 --sbatch-arg=--partition=short   # submit and return
    scripts/sweep.py ... --slurm 8 --wait        # submit, wait for the merge, print the table

Protocols (as in the README's tables): T1 RAPID vs SE-IBR (Dubins, hairpin, 2.4 / 2.5 m/s),
T1r RAPID vs reactive MPC (same), T3 RAPID vs reactive MPC (quadrotor, hairpin, 1.5 / 1.8),
T1k RAPID vs reactive MPC (Dubins, kidney), T4 RAPID vs two reactive MPC (quadrotor, narrow,
1.5 / 1.65 / 1.8). --rule prints, per configuration, the defaults rule's figures (docs/sweep.md):
ego wins summed over the seeds and protocols, then ego-caused collisions, then ego off-track steps.
"""
import argparse
import json
import os
import shlex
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


def result_path(args, name, proto, seed):
    return os.path.join(args.out, f"{name}_{proto}_s{seed}.json")


def tournament_cmd(args, name, proto, seed):
    starts = args.starts if proto != "T4" else args.starts_t4
    return ["nice", "-n", "10", args.rapid, "tournament", *PROTOCOLS[proto], "--starts",
            str(starts), "--seed", str(seed), "--jobs", str(args.jobs), *GRID[name],
            *shlex.split(args.extra_flags)]


def execute(cmd, partial, path):
    """Runs cmd (which writes `partial`), then moves the file to `path`."""
    print(" ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.replace(partial, path)


def run(args, name, proto, seed):
    path = result_path(args, name, proto, seed)
    if os.path.exists(path) and not args.force:
        return path
    partial = path[:-5] + ".partial.json"
    execute(tournament_cmd(args, name, proto, seed) + ["--no-races", "--json", partial], partial,
            path)
    return path


def runs_of(args, names):
    return [(name, proto, seed) for name in names for proto in args.protocols.split(",")
            for seed in args.seeds]


def shard_path(args, name, proto, seed, k):
    return os.path.join(args.out, "shards", f"{name}_{proto}_s{seed}.{k}of{args.slurm}.json")


def slurm_shard_task(args, names):
    """Array task K: shard K/N of every run that has no result yet."""
    k = int(os.environ["SLURM_ARRAY_TASK_ID"])
    for name, proto, seed in runs_of(args, names):
        if os.path.exists(result_path(args, name, proto, seed)) and not args.force:
            continue
        path = shard_path(args, name, proto, seed, k)
        if os.path.exists(path) and not args.force:
            continue
        partial = path[:-5] + ".partial.json"
        execute(tournament_cmd(args, name, proto, seed) +
                ["--shard", f"{k}/{args.slurm}", "--json", partial], partial, path)


def slurm_merge_task(args, names):
    """After every array task: each run's shards merged into the run's JSON, then the table."""
    for name, proto, seed in runs_of(args, names):
        path = result_path(args, name, proto, seed)
        if os.path.exists(path) and not args.force:
            continue
        shards = [shard_path(args, name, proto, seed, k) for k in range(args.slurm)]
        partial = path[:-5] + ".partial.json"
        execute([args.rapid, "tournament", "merge", *shards, "--no-races", "--json", partial],
                partial, path)
    table(args, names)


def task_argv(args, names, task):
    """This script's command line for a Slurm task (absolute paths: tasks run elsewhere)."""
    argv = [sys.executable, os.path.abspath(__file__), "--rapid", args.rapid, "--seeds",
            ",".join(str(s) for s in args.seeds), "--starts", str(args.starts), "--starts-t4",
            str(args.starts_t4), "--jobs", str(args.jobs), "--out", args.out, "--only",
            ",".join(names), "--protocols", args.protocols, f"--extra-flags={args.extra_flags}",
            "--slurm", str(args.slurm), "--slurm-task", task]
    return argv + (["--force"] if args.force else [])


def slurm_submit(args, names):
    """The array (one shard per task) and the merge job after it; returns the merge's exit code
    with --wait, else 0 once both are queued."""
    logs = os.path.join(args.out, "slurm")
    os.makedirs(logs, exist_ok=True)
    os.makedirs(os.path.join(args.out, "shards"), exist_ok=True)
    common = ["--parsable", "--chdir", os.getcwd(), *args.sbatch_arg]
    array = subprocess.run(
        ["sbatch", *common, f"--array=0-{args.slurm - 1}", "--job-name", "rapid-sweep",
         "--cpus-per-task", str(args.jobs), "--output", os.path.join(logs, "shard_%A_%a.log"),
         "--wrap", shlex.join(task_argv(args, names, "shard"))],
        check=True, stdout=subprocess.PIPE, text=True).stdout.strip().split(";")[0]
    print(f"submitted job array {array} ({args.slurm} tasks)", file=sys.stderr, flush=True)
    merge_cmd = ["sbatch", *common, f"--dependency=afterok:{array}", "--kill-on-invalid-dep=yes",
                 "--job-name", "rapid-sweep-merge", "--output",
                 os.path.join(logs, f"merge_{array}.log"),
                 "--wrap", shlex.join(task_argv(args, names, "merge"))]
    if not args.wait:
        merge = subprocess.run(merge_cmd, check=True, stdout=subprocess.PIPE,
                               text=True).stdout.strip()
        print(f"submitted merge job {merge} (after {array}); the table: the same command with "
              f"--table, or {os.path.join(logs, f'merge_{array}.log')}", file=sys.stderr)
        return 0
    # sbatch --wait returns when the merge job ends, with its exit code. A failed array task
    # cancels the merge before it starts (--kill-on-invalid-dep), and then sbatch --wait
    # exits 0: the results the merge writes are the verdict, the job's state the explanation.
    done = subprocess.run(merge_cmd[:1] + ["--wait"] + merge_cmd[1:], stdout=subprocess.PIPE,
                          text=True)
    merge = done.stdout.strip()
    state = subprocess.run(["scontrol", "show", "job", "-o", merge], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True).stdout
    state = next((w.split("=", 1)[1] for w in state.split() if w.startswith("JobState=")), "?")
    missing = [result_path(args, *r) for r in runs_of(args, names)
               if not os.path.exists(result_path(args, *r))]
    print(f"merge job {merge} (after {array}) ended {state}, exit {done.returncode}",
          file=sys.stderr, flush=True)
    if done.returncode == 0 and missing:
        print(f"no result for {len(missing)} runs (a shard task failed? logs in {logs})",
              file=sys.stderr)
        return 1
    return done.returncode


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
    ap.add_argument("--extra-flags", default="",
                    help="more `rapid tournament` flags for every run, e.g. "
                         "--extra-flags='--max-steps 200' (with '=')")
    ap.add_argument("--slurm", type=int, default=0, metavar="N",
                    help="submit as a Slurm job array of N shard tasks and a merge job")
    ap.add_argument("--sbatch-arg", action="append", default=[],
                    help="passed to both sbatch calls (repeat), e.g. --sbatch-arg=--partition=x")
    ap.add_argument("--wait", action="store_true",
                    help="with --slurm: wait for the merge job, then print the table")
    ap.add_argument("--slurm-task", choices=["shard", "merge"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    args.seeds = [int(s) for s in args.seeds.split(",")]
    if 7 in args.seeds:
        sys.exit("seed 7 is the reporting seed: sweep on other seeds")
    names = [n for n in args.only.split(",") if n] or list(GRID)
    for n in names:
        if n not in GRID:
            sys.exit(f"unknown grid entry {n} (known: {', '.join(GRID)})")
    if args.slurm < 0 or (args.slurm_task and args.slurm < 1):
        sys.exit("--slurm N needs N >= 1")
    os.makedirs(args.out, exist_ok=True)
    if args.slurm_task == "shard":
        return slurm_shard_task(args, names)
    if args.slurm_task == "merge":
        return slurm_merge_task(args, names)
    pending = [r for r in runs_of(args, names) if args.force or
               not os.path.exists(result_path(args, *r))]
    if args.slurm and not args.table and pending:
        # Paths the tasks can use from wherever they run.
        args.out = os.path.abspath(args.out)
        if os.sep in args.rapid:
            args.rapid = os.path.abspath(args.rapid)
        code = slurm_submit(args, names)
        if code != 0 or not args.wait:
            sys.exit(code)
    elif not args.table:
        for name, proto, seed in runs_of(args, names):
            run(args, name, proto, seed)
    table(args, names)
    if args.rule:
        print()
        rule(args, names)


if __name__ == "__main__":
    main()
