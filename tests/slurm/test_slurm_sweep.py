#!/usr/bin/env python3
"""scripts/sweep.py on a real Slurm: a single-node cluster started here, for this test only.

Starts its own munged (own key and socket) and a slurmctld + slurmd pair (a generated
slurm.conf: this host as the one node on 127.0.0.1, free ports, every directory in a temp dir,
no cgroups used: proctrack/linuxproc, task/none, and a cgroup.conf that keeps slurmd from
requiring a mounted cgroup filesystem), then runs a sweep of two grid cells twice: locally
(as without Slurm), and with --slurm 2 --wait (a two-task job array, task K running shard K/2
of both cells, then the merge job with --dependency=afterok). Each merged JSON must equal the
local run's, solve times and "machine" aside (wall clock, facts of the runs). Stops the daemons
it started, by their PIDs.

    tests/slurm/test_slurm_sweep.py --rapid build/release/apps/rapid/rapid

Exit 77 (ctest's skip) only when the Slurm or MUNGE programs are not installed
(scripts/install_deps.sh --tests installs slurm-wlm and munge).
"""
import argparse
import glob
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SWEEP = os.path.join(ROOT, "scripts", "sweep.py")
PROGRAMS = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "scontrol"]
# Two grid cells of one protocol and seed, whole races (RAPID vs reactive MPC: ~0.1 s each).
# The --extra-flags value (the default start speed) goes through sbatch --wrap's quoting.
SWEEP_ARGS = ["--only", "base,sm0.2", "--protocols", "T1r", "--seeds", "11", "--starts", "6",
              "--jobs", "1", "--extra-flags=--start-speed 1.0"]


# The daemons are in /usr/sbin, which a non-login PATH may lack.
os.environ["PATH"] = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(what, predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise RuntimeError(f"timed out after {timeout} s waiting for {what}")


def without_wall_clock(d):
    d = dict(d)
    d.pop("machine", None)
    d.pop("solve_ms", None)
    if "races" in d:
        d["races"] = [{k: v for k, v in r.items() if k != "solve_ms"} for r in d["races"]]
    return d


class Cluster:
    """munged, slurmctld and slurmd in the foreground, children of this process."""

    def __init__(self, tmp):
        self.tmp = tmp
        self.procs = []
        self.env = dict(os.environ, SLURM_CONF=os.path.join(tmp, "slurm.conf"))

    def start(self):
        munge = os.path.join(self.tmp, "munge")
        os.makedirs(munge)
        os.chmod(munge, 0o711)  # munged refuses a socket directory others may write
        key = os.path.join(munge, "munge.key")
        with open(key, "wb") as f:
            f.write(os.urandom(1024))
        os.chmod(key, 0o400)
        sock = os.path.join(munge, "munge.socket")
        self.spawn("munged", ["munged", "--foreground", "--force", f"--socket={sock}",
                              f"--key-file={key}", f"--log-file={munge}/munged.log",
                              f"--pid-file={munge}/munged.pid", f"--seed-file={munge}/seed"])
        wait_for("munged's socket", lambda: os.path.exists(sock), 20)

        host = socket.gethostname().split(".")[0]
        for d in ("state", "spool", "log"):
            os.makedirs(os.path.join(self.tmp, d))
        conf = f"""# A one-node cluster for tests/slurm/test_slurm_sweep.py (no systemd, no cgroups).
ClusterName=rapidtest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
StateSaveLocation={self.tmp}/state
SlurmdSpoolDir={self.tmp}/spool
SlurmctldPidFile={self.tmp}/slurmctld.pid
SlurmdPidFile={self.tmp}/slurmd.pid
SlurmctldLogFile={self.tmp}/log/slurmctld.log
SlurmdLogFile={self.tmp}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} State=UNKNOWN
PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""
        with open(self.env["SLURM_CONF"], "w") as f:
            f.write(conf)
        # slurmd 22.05 initialises a cgroup plugin whatever the proctrack and task plugins are;
        # the default (autodetect) fails where /sys/fs/cgroup is not mounted (the fresh-machine
        # chroot: "No filesystem mounted on /sys/fs/cgroup", slurmd exits 1). The v1 plugin
        # touches no hierarchy until a cgroup plugin uses one, and none does here (22.05 has no
        # "disabled"): slurmd starts with or without cgroups mounted.
        with open(os.path.join(os.path.dirname(self.env["SLURM_CONF"]), "cgroup.conf"), "w") as f:
            f.write("CgroupPlugin=cgroup/v1\n")
        self.spawn("slurmctld", ["slurmctld", "-D", "-f", self.env["SLURM_CONF"]])
        self.spawn("slurmd", ["slurmd", "-D", "-N", host, "-f", self.env["SLURM_CONF"]])

        def idle():
            self.check_alive()
            r = subprocess.run(["sinfo", "-h", "-o", "%T"], env=self.env, capture_output=True,
                               text=True)
            return r.returncode == 0 and r.stdout.strip() == "idle"
        wait_for("the node to be idle (sinfo)", idle, 60)

    def spawn(self, name, argv):
        log = open(os.path.join(self.tmp, f"{name}.out"), "w")
        p = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL)
        self.procs.append((name, p))

    def check_alive(self):
        for name, p in self.procs:
            if p.poll() is not None:
                raise RuntimeError(f"{name} exited with {p.returncode}: {self.logs()}")

    def logs(self):
        text = ""
        for path in sorted(glob.glob(os.path.join(self.tmp, "*.out")) +
                           glob.glob(os.path.join(self.tmp, "log", "*.log"))):
            with open(path, errors="replace") as f:
                text += f"\n== {path}\n" + "".join(f.readlines()[-15:])
        return text

    def stop(self):
        for name, p in reversed(self.procs):  # slurmd, slurmctld, then munged
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rapid", required=True)
    ap.add_argument("--keep", action="store_true", help="keep the temp dir (to read the logs)")
    args = ap.parse_args()
    missing = [p for p in PROGRAMS if shutil.which(p) is None]
    if missing:
        print(f"SKIP: not installed: {', '.join(missing)} (Debian: slurm-wlm, munge; "
              "scripts/install_deps.sh --tests)")
        return 77
    rapid = os.path.abspath(args.rapid)
    tmp = tempfile.mkdtemp(prefix="rapid_slurm_")
    cluster = Cluster(tmp)
    failures = []
    try:
        cluster.start()
        t0 = time.monotonic()
        local = os.path.join(tmp, "local")
        subprocess.run([sys.executable, SWEEP, "--rapid", rapid, "--out", local, *SWEEP_ARGS],
                       check=True, cwd=tmp, stdout=subprocess.DEVNULL)
        t_local = time.monotonic() - t0
        t0 = time.monotonic()
        slurm = os.path.join(tmp, "slurm")
        run = subprocess.run([sys.executable, SWEEP, "--rapid", rapid, "--out", slurm,
                              *SWEEP_ARGS, "--slurm", "2", "--wait"],
                             cwd=tmp, env=cluster.env, capture_output=True, text=True)
        t_slurm = time.monotonic() - t0
        if run.returncode != 0:
            raise RuntimeError(f"sweep.py --slurm 2 --wait exited {run.returncode}:\n"
                               f"{run.stdout}\n{run.stderr}\n{cluster.logs()}")
        results = sorted(os.path.basename(p) for p in glob.glob(os.path.join(local, "*.json")))
        if results != ["base_T1r_s11.json", "sm0.2_T1r_s11.json"]:
            failures.append(f"local results: {results}")
        for name in results:
            with open(os.path.join(local, name)) as f:
                a = json.load(f)
            path = os.path.join(slurm, name)
            if not os.path.exists(path):
                failures.append(f"{name}: not written by the Slurm sweep")
                continue
            with open(path) as f:
                b = json.load(f)
            if without_wall_clock(a) != without_wall_clock(b):
                diff = [k for k in set(a) | set(b) if
                        without_wall_clock(a).get(k) != without_wall_clock(b).get(k)]
                failures.append(f"{name}: the merged JSON differs from the local run in {diff}")
            shards = [s["shard"] for s in b.get("machine", {}).get("shards", [])]
            if shards != [{"index": 0, "count": 2}, {"index": 1, "count": 2}]:
                failures.append(f"{name}: merged from {shards}, expected shards 0/2 and 1/2")
            if a["starts"] != 6 or b["starts"] != 6:
                failures.append(f"{name}: starts {a['starts']} / {b['starts']}, expected 6")
            if a["no_winner"] == a["starts"]:
                failures.append(f"{name}: no race finished (nothing compared but stalls)")
        # Each array task ran (two logs) and the merge job printed the table.
        tasks = glob.glob(os.path.join(slurm, "slurm", "shard_*_*.log"))
        if len(tasks) != 2:
            failures.append(f"array task logs: {tasks}, expected 2")
        merges = glob.glob(os.path.join(slurm, "slurm", "merge_*.log"))
        table = open(merges[0]).read() if len(merges) == 1 else ""
        if "| base |" not in table or "| sm0.2 |" not in table:
            failures.append(f"merge job log has no table: {merges} {table[:400]}")
        if "| base |" not in run.stdout:
            failures.append("sweep.py --wait printed no table")
        # A task that fails (a flag rapid refuses) cancels the merge (afterok), and --wait says so.
        bad = os.path.join(tmp, "bad")
        run = subprocess.run([sys.executable, SWEEP, "--rapid", rapid, "--out", bad,
                              *[a for a in SWEEP_ARGS if not a.startswith("--extra-flags")],
                              "--extra-flags=--no-such-flag", "--slurm", "2", "--wait"],
                             cwd=tmp, env=cluster.env, capture_output=True, text=True)
        if run.returncode == 0:
            failures.append("a sweep whose tasks fail exited 0")
        if glob.glob(os.path.join(bad, "*.json")):
            failures.append("a sweep whose tasks fail wrote results")
        print(f"local sweep {t_local:.1f} s, Slurm sweep (2 tasks + merge) {t_slurm:.1f} s")
    except Exception as e:  # noqa: BLE001 (the test's verdict, with the cluster's logs)
        failures.append(f"{e}")
    finally:
        cluster.stop()
        if failures or args.keep:
            print(f"temp dir kept: {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    for f in failures:
        print(f"FAIL: {f}")
    print(f"{0 if failures else 1} passed, {1 if failures else 0} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
