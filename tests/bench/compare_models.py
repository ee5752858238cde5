#!/usr/bin/env python3
"""Compares two `reconstruct` output folders (a binary before and after a change).

    python3 tests/bench/compare_models.py OUT_A OUT_B [--tolerance 0.005] [--no-ply]

Prints, and fails (exit 1) on, any difference in what the model says: rooms, walls,
openings, connections, each surface's grid and label fractions (more than --tolerance
apart; 0.005 = 0.5 % of the surface's cells), warnings. model.json's stats are compared
but for the timings, the memory and the rates made from them. Then the surface images and
`reconstructed.ply` are compared byte for byte (reported, not a failure: a change may
move a pixel without changing the model; --no-ply skips the cloud, which is GBs at a
storey's size).
"""
import argparse
import hashlib
import json
import os
import sys

# Stats that measure the run, not the model.
VOLATILE = {"timings_s", "cpu_s", "peak_rss_mb", "peak_rss_mb_by_stage", "seconds", "ray_seconds", "voxel_steps_per_s"}


def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in VOLATILE and not k.endswith("_per_s")}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x


def diff(a, b, path, out, tol):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'B' if k not in a else 'A'}")
            else:
                diff(a[k], b[k], f"{path}.{k}", out, tol)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} vs {len(b)} entries")
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out, tol)
    elif isinstance(a, float) and isinstance(b, float) and ".labels." in path + ".":
        if abs(a - b) > tol:
            out.append(f"{path}: {a:.5f} vs {b:.5f}")
    elif a != b:
        out.append(f"{path}: {a!r} vs {b!r}")


def md5(path):
    h = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--tolerance", type=float, default=0.005)
    ap.add_argument("--no-ply", action="store_true")
    o = ap.parse_args()
    ma = json.load(open(os.path.join(o.a, "model.json")))
    mb = json.load(open(os.path.join(o.b, "model.json")))
    out = []
    diff(strip(ma), strip(mb), "model", out, o.tolerance)
    for line in out[:50]:
        print("DIFF " + line)
    if len(out) > 50:
        print(f"... {len(out) - 50} more")
    rooms = len(ma.get("rooms", []))
    walls = len(ma.get("walls", []))
    openings = sum(len(s.get("openings", [])) for r in ma.get("rooms", []) for s in r.get("surfaces", []))
    print(f"model: {'the same' if not out else f'{len(out)} differences'} ({rooms} rooms, {walls} walls, {openings} openings)")
    sa, sb = os.path.join(o.a, "surfaces"), os.path.join(o.b, "surfaces")
    names = sorted(set(os.listdir(sa)) | set(os.listdir(sb))) if os.path.isdir(sa) and os.path.isdir(sb) else []
    moved = [n for n in names if not (os.path.exists(os.path.join(sa, n)) and os.path.exists(os.path.join(sb, n)))
             or md5(os.path.join(sa, n)) != md5(os.path.join(sb, n))]
    print(f"surface images: {len(names) - len(moved)} of {len(names)} byte for byte the same" + (f" (differ: {', '.join(moved[:8])})" if moved else ""))
    if not o.no_ply:
        pa, pb = os.path.join(o.a, "reconstructed.ply"), os.path.join(o.b, "reconstructed.ply")
        if os.path.exists(pa) and os.path.exists(pb):
            print("reconstructed.ply: " + ("byte for byte the same" if md5(pa) == md5(pb) else "differs"))
    return 1 if out else 0


if __name__ == "__main__":
    sys.exit(main())
