#!/usr/bin/env python3
"""CPU-seconds (user + sys) of the processes of a benchmark, from /proc (tests/bench/bench_scaleout.sh).

  cpu_account.py snap NAME=PID[,PID...] ... > A.json    cumulative figures now
  cpu_account.py diff A.json B.json JOBS                 what was spent between two snaps

For each group, "self" is the CPU of its PIDs' own threads and "tree" adds every live
descendant and the children they have reaped (cutime/cstime: Linux adds a child's time to its
parent's when it is waited for), so a job process that came and went between the snaps is
counted. The machine line of /proc/stat gives the whole machine's busy time, other users'
builds included; the groups are what the benchmark itself spent.
"""
import json
import os
import sys
import time

HZ = os.sysconf("SC_CLK_TCK")


def procs():
    """pid -> (ppid, own ticks, reaped children's ticks)."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                s = f.read()
        except OSError:
            continue  # gone meanwhile
        rest = s[s.rindex(")") + 2:].split()
        out[int(d)] = (int(rest[1]), int(rest[11]) + int(rest[12]), int(rest[13]) + int(rest[14]))
    return out


def snap(specs):
    p = procs()
    kids = {}
    for pid, (ppid, _, _) in p.items():
        kids.setdefault(ppid, []).append(pid)
    groups = {}
    for spec in specs:
        name, pids = spec.split("=", 1)
        own = tree = 0
        for pid in (int(x) for x in pids.split(",") if x):
            if pid not in p:
                continue
            own += p[pid][1]
            todo = [pid]
            while todo:
                q = todo.pop()
                tree += p[q][1] + p[q][2]
                todo.extend(kids.get(q, []))
        groups[name] = {"self": own / HZ, "tree": tree / HZ}
    with open("/proc/stat") as f:
        cpu = [int(x) for x in f.readline().split()[1:]]
    # user nice system idle iowait irq softirq steal
    busy = cpu[0] + cpu[1] + cpu[2] + cpu[5] + cpu[6] + (cpu[7] if len(cpu) > 7 else 0)
    return {"t": time.monotonic(), "machine_busy": busy / HZ, "groups": groups}


def diff(a, b, jobs):
    wall = b["t"] - a["t"]
    d = lambda g, k: b["groups"][g][k] - a["groups"][g][k]
    r = {"wall": wall, "machine": b["machine_busy"] - a["machine_busy"]}
    r["daemons"] = d("daemons", "self")
    r["jobs"] = d("daemons", "tree") - r["daemons"]  # the run-job processes the daemons spawned
    r["postgres"] = d("postgres", "tree")
    r["bench"] = d("bench", "tree")  # the script, curl, psql, this helper
    r["ours"] = r["daemons"] + r["jobs"] + r["postgres"] + r["bench"]
    r["other"] = r["machine"] - r["ours"]  # other users, kernel threads
    r["per_job"] = r["ours"] / jobs
    r["job_per_job"] = r["jobs"] / jobs
    r["side_per_job"] = (r["daemons"] + r["postgres"]) / jobs  # the daemons and the database per job
    r["cores"] = r["ours"] / wall  # busy cores of the benchmark's own processes
    r["machine_cores"] = r["machine"] / wall
    return {k: round(v, 3) for k, v in r.items()}


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "snap":
        print(json.dumps(snap(sys.argv[2:])))
    elif len(sys.argv) == 5 and sys.argv[1] == "diff":
        print(json.dumps(diff(json.load(open(sys.argv[2])), json.load(open(sys.argv[3])), int(sys.argv[4]))))
    else:
        sys.exit(__doc__)
