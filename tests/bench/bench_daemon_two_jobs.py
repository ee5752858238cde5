#!/usr/bin/env python3
"""Two jobs side by side in one daemon (issue 20): peak memory of the daemon and its jobs.

    python3 tests/bench/bench_daemon_two_jobs.py SCENE_DIR [--bin build/bin/roomtrace] [--memory-mb 1024] [--workers 2]

Starts `roomtrace serve` on a free port with a temp data folder, uploads every scan of
SCENE_DIR/scans.json once, submits two jobs over them, and polls /proc every 0.2 s: the sum of
the resident memory of the daemon and its job processes (the figure job_memory_mb is about),
each job's own peak (VmHWM), and each job's state. Prints one JSON object.
"""
import argparse, json, os, re, shutil, subprocess, sys, tempfile, time, urllib.request


def rss_kb(pid, key="VmRSS"):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def children(pid):
    # Jobs are forked by the daemon's worker threads: each thread lists its own children.
    out = []
    try:
        for t in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{t}/children") as f:
                out += [int(x) for x in f.read().split()]
    except OSError:
        pass
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--bin", default="build/bin/roomtrace")
    ap.add_argument("--memory-mb", type=int, default=1024)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=0)
    a = ap.parse_args()
    data = tempfile.mkdtemp(prefix="rt-two-jobs-", dir=os.path.dirname(os.path.abspath(a.scene)))
    cfg = os.path.join(data, "config.json")
    with open(cfg, "w") as f:
        json.dump({"listen": "127.0.0.1:0", "data_dir": os.path.join(data, "d"), "workers": a.workers, "job_memory_mb": a.memory_mb,
                   "job_threads": a.threads, "job_timeout_s": 3600}, f)
    log = open(os.path.join(data, "serve.log"), "w+")
    d = subprocess.Popen([a.bin, "serve", "--config", cfg], stderr=log)
    port = None
    for _ in range(100):
        time.sleep(0.1)
        log.seek(0)
        m = re.search(r"listening on http://127.0.0.1:(\d+)", log.read())
        if m:
            port = int(m.group(1))
            break
    base = f"http://127.0.0.1:{port}"

    def call(method, path, body=None, ctype=None):
        req = urllib.request.Request(base + path, data=body, method=method)
        if ctype:
            req.add_header("Content-Type", ctype)
        with urllib.request.urlopen(req) as r:
            return json.loads(r.read())

    with open(os.path.join(a.scene, "scans.json")) as f:
        manifest = json.load(f)
    scans = []
    for s in manifest["scans"]:
        with open(os.path.join(a.scene, s["file"]), "rb") as f:
            up = call("POST", "/v1/uploads", f.read(), "application/octet-stream")
        e = {"upload": up["id"], "format": "ply"}
        if "origin" in s:
            e["origin"] = s["origin"]
        scans.append(e)
    jobs = [call("POST", "/v1/jobs", json.dumps({"scans": scans}).encode(), "application/json")["id"] for _ in range(2)]
    t0 = time.time()
    peak_total = 0
    job_hwm = {}  # child pid -> VmHWM kB
    seen = {j: {} for j in jobs}
    done = {}
    while len(done) < len(jobs):
        kids = children(d.pid)
        total = rss_kb(d.pid) + sum(rss_kb(k) for k in kids)
        peak_total = max(peak_total, total)
        for k in kids:
            job_hwm[k] = max(job_hwm.get(k, 0), rss_kb(k, "VmHWM"))
        for j in jobs:
            if j in done:
                continue
            st = call("GET", f"/v1/jobs/{j}")
            s = seen[j]
            if st["status"] == "running" and "running_at" not in s:
                s["running_at"] = round(time.time() - t0, 1)
            if st["status"] in ("successful", "failed"):
                s["finished_at"] = round(time.time() - t0, 1)
                s["status"] = st["status"]
                if "error" in st:
                    s["error"] = st["error"]
                if st["status"] == "successful":
                    model = call("GET", f"/v1/jobs/{j}/results")
                    s["rooms"] = len(model.get("rooms", []))
                    s["stage_peaks_mib"] = model.get("stats", {}).get("peak_rss_mb_by_stage", {})
                done[j] = st
        time.sleep(0.2)
    d.terminate()
    d.wait()
    for j in jobs:
        with open(os.path.join(data, "d", "jobs", j, "job.log")) as f:
            seen[j]["estimates"] = [l.strip() for l in f if "memory estimate" in l]
    log.seek(0)
    waits = [l.strip() for l in log if "memory" in l]
    out = {"bin": a.bin, "scene": a.scene, "workers": a.workers, "job_memory_mb": a.memory_mb,
           "peak_total_rss_mib": round(peak_total / 1024), "job_peak_rss_mib": sorted(round(v / 1024) for v in job_hwm.values()),
           "jobs": seen, "daemon_log_memory_lines": waits}
    print(json.dumps(out, indent=1))
    shutil.rmtree(data, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
