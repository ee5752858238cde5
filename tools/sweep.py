#!/usr/bin/env python3
"""Sweeps generated scenes over many seeds: synth -> reconstruct -> eval, one line per scene
and a table per preset (share of scenes with every room found at plan IoU >= 0.9 and every
wall within 2 cm, opening precision/recall over all scenes, median time).

  tools/sweep.py --presets corridor,office --seeds 1000-1019 [--step 0.25] [--jobs 2]
  tools/sweep.py --presets office,seminar,basement --seeds 3000-3019 --merged --spacing 0.06 --wall-tol 3

Seeds the unit tests use are 1-10, 101-110, 200-210 and 301: sweep others (1000+).
"""
import argparse
import concurrent.futures as cf
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BIN = os.environ.get("ROOMTRACE_BIN", os.path.join(HERE, "..", "build", "bin", "roomtrace"))


def seeds_arg(s):
    out = []
    for part in s.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def one(preset, seed, step, rooms, keep, extra, synth_extra=(), wall_tol=2.0):
    d = tempfile.mkdtemp(prefix=f"sweep_{preset}_{seed}_")
    try:
        cmd = [BIN, "synth", "--preset", preset, "--seed", str(seed), "-o", d + "/scan"]
        if step:
            cmd += ["--step", str(step)]
        if rooms:
            cmd += ["--rooms", str(rooms)]
        cmd += list(synth_extra)
        subprocess.run(cmd, check=True, capture_output=True)
        t0 = time.time()
        r = subprocess.run([BIN, "reconstruct", "--manifest", d + "/scan/scans.json", "-o", d + "/out"] + extra,
                           capture_output=True, text=True)
        secs = time.time() - t0
        if r.returncode != 0:
            return {"preset": preset, "seed": seed, "ok": False, "error": r.stderr.strip().splitlines()[-1] if r.stderr else "failed",
                    "seconds": secs}
        e = subprocess.run([BIN, "eval", "--truth", d + "/scan/truth.json", "--model", d + "/out/model.json"],
                           capture_output=True, text=True, check=True)
        rep = json.loads(e.stdout)
        rooms_rep = rep["rooms"]
        walls = rep["surfaces"]["wall"]
        offs = [m["offset_cm"] for m in rep["surfaces"]["matches"] if m["kind"] == "wall"] if "matches" in rep["surfaces"] else []
        max_off = rep["surfaces"].get("max_offset_cm", 0)
        rooms_ok = rooms_rep["matched"] == rooms_rep["truth"] == rooms_rep["model"] and rooms_rep["min_iou"] >= 0.9
        walls_ok = walls["missed"] == 0 and walls["spurious"] == 0 and max_off <= wall_tol
        o = rep["openings"]
        with open(d + "/out/model.json") as f:
            mj = json.load(f)
        prof = mj.get("profile", {}).get("picked", "")
        tilt = mj.get("frame", {}).get("tilt_deg", 0)
        return {"preset": preset, "seed": seed, "ok": rooms_ok and walls_ok, "profile": prof, "tilt_deg": tilt, "rooms_ok": rooms_ok, "walls_ok": walls_ok,
                "rooms": f'{rooms_rep["matched"]}/{rooms_rep["truth"]} (model {rooms_rep["model"]})', "min_iou": rooms_rep["min_iou"],
                "walls": f'{walls["matched"]}/{walls["truth"]} sp {walls["spurious"]}', "max_off_cm": max_off,
                "op_tp": o.get("matched", 0), "op_truth": o.get("truth", 0), "op_model": o.get("model", 0),
                "op_kind_ok": round(o.get("kind_accuracy", 0) * o.get("matched", 0)),
                "doors_p": rooms_rep["doors"]["precision"], "doors_r": rooms_rep["doors"]["recall"], "seconds": secs}
    finally:
        if keep:
            print("kept", d, file=sys.stderr)
        else:
            shutil.rmtree(d, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", default="office,seminar,basement,multiscan,lshape,skewed,floor,corridor,heights,beams")
    ap.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1000-1019"))
    ap.add_argument("--step", type=float, default=0.0, help="synth angular step (deg); 0 = the preset's default")
    ap.add_argument("--rooms", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--merged", action="store_true", help="synth --merged: one cloud, no origins, cropped, resampled")
    ap.add_argument("--spacing", type=float, default=0.0, help="with --merged: synth --spacing (m); 0 = synth's default")
    ap.add_argument("--wall-tol", type=float, default=2.0, help="largest wall offset (cm) of a scene whose walls are right")
    ap.add_argument("--keep", action="store_true", help="keep the scene folders (printed)")
    ap.add_argument("--json", help="write every scene's result here")
    ap.add_argument("extra", nargs="*", help="extra reconstruct arguments (after --)")
    a = ap.parse_args()
    results = []
    with cf.ThreadPoolExecutor(max_workers=a.jobs) as ex:
        synth_extra = (["--merged"] if a.merged else []) + (["--spacing", str(a.spacing)] if a.spacing else [])
        futs = [ex.submit(one, p, s, a.step, a.rooms, a.keep, a.extra, synth_extra, a.wall_tol) for p in a.presets.split(",") for s in a.seeds]
        for f in cf.as_completed(futs):
            r = f.result()
            results.append(r)
            print(json.dumps(r), flush=True)
    print()
    print(f'{"preset":10} {"scenes":>6} {"all right":>9} {"rooms ok":>8} {"walls ok":>8} {"open P":>6} {"open R":>6} {"kind":>5} {"door P":>6} {"door R":>6} {"median s":>8}')
    for p in a.presets.split(","):
        rs = [r for r in results if r["preset"] == p]
        if not rs:
            continue
        n = len(rs)
        good = sum(r["ok"] for r in rs)
        rok = sum(r.get("rooms_ok", False) for r in rs)
        wok = sum(r.get("walls_ok", False) for r in rs)
        tp = sum(r.get("op_tp", 0) for r in rs)
        nt = sum(r.get("op_truth", 0) for r in rs)
        nm = sum(r.get("op_model", 0) for r in rs)
        kok = sum(r.get("op_kind_ok", 0) for r in rs)
        med = statistics.median(r["seconds"] for r in rs)
        # The storey's door graph (mean over scenes): a false door link shows here only.
        dp = statistics.mean(r.get("doors_p", 1.0) for r in rs)
        dr = statistics.mean(r.get("doors_r", 1.0) for r in rs)
        print(f'{p:10} {n:6d} {good / n:9.2f} {rok / n:8.2f} {wok / n:8.2f} {tp / nm if nm else 1:6.2f} {tp / nt if nt else 1:6.2f} '
              f'{kok / tp if tp else 1:5.2f} {dp:6.2f} {dr:6.2f} {med:8.1f}')
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
