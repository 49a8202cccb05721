#!/usr/bin/env python3
"""Wall time, CPU time and peak memory of a command together with the processes it starts (e.g.
`rapid tournament --jobs 2 --processes`, whose workers /usr/bin/time -v does not add up: its
maximum resident set size is the largest single process's). Every 20 ms it reads each process of
the tree's VmHWM (peak RSS; it only grows, so the last reading is the peak) and Pss (shared pages
split between the processes sharing them), keeps each process's largest, and sums them. CPU time
is the command's and the children it waited for. Standard library only; prints one line.

    scripts/tree_memory.py build/release/apps/rapid/rapid tournament --track oval --jobs 2
"""
import os
import subprocess
import sys
import time


def children(pid):
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(x) for x in f.read().split()]
    except OSError:
        pass  # exited meanwhile
    return out


def kib(path, name):
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(name):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    start = time.monotonic()
    proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    hwm, pss = {}, {}
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            break
        stack = [proc.pid]
        while stack:
            q = stack.pop()
            h = kib(f"/proc/{q}/status", "VmHWM:")
            s = kib(f"/proc/{q}/smaps_rollup", "Pss:")
            if h:
                hwm[q] = max(hwm.get(q, 0), h)
            if s:
                pss[q] = max(pss.get(q, 0), s)
            stack += children(q)
        time.sleep(0.02)
    wall = time.monotonic() - start
    mib = lambda v: round(v / 1024, 1)
    print(f"wall {wall:.2f} s, cpu {usage.ru_utime + usage.ru_stime:.2f} s, "
          f"exit {os.waitstatus_to_exitcode(status)}, processes {len(hwm)}, "
          f"peak rss sum {mib(sum(hwm.values()))} MiB {[mib(v) for v in hwm.values()]}, "
          f"peak pss sum {mib(sum(pss.values()))} MiB {[mib(v) for v in pss.values()]}")


if __name__ == "__main__":
    main()
