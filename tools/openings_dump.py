#!/usr/bin/env python3
"""Lists a generated scene's true openings and a model's openings side by side, in world
coordinates (plan segment and z range), each model opening with its best IoU against a
true one on a parallel wall within 30 cm: the quick look at what the false ones are.

  tools/openings_dump.py SCENE/truth.json OUT/model.json
"""
import json
import math
import sys


def span(corners):
    """(x0, y0, x1, y1, z0, z1) of an opening's quad: its plan segment and height range."""
    xs = [c[0] for c in corners]; ys = [c[1] for c in corners]; zs = [c[2] for c in corners]
    # the plan segment runs between the two extreme corners along the wall
    a, b = corners[0], corners[3]
    return a[0], a[1], b[0], b[1], min(zs), max(zs)


def along(p, a, d):
    return (p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]


def iou_on(t, m):
    """IoU of model opening m in true opening t's wall line (both quads, world)."""
    a = t[0]; b = t[3]
    L = math.hypot(b[0] - a[0], b[1] - a[1]) or 1
    d = ((b[0] - a[0]) / L, (b[1] - a[1]) / L)
    n = (-d[1], d[0])
    off = abs((m[0][0] - a[0]) * n[0] + (m[0][1] - a[1]) * n[1])
    if off > 0.3:
        return 0.0
    tu = sorted([along(t[0], a, d), along(t[3], a, d)]); mu = sorted([along(m[0], a, d), along(m[3], a, d)])
    tz = (min(c[2] for c in t), max(c[2] for c in t)); mz = (min(c[2] for c in m), max(c[2] for c in m))
    w = min(tu[1], mu[1]) - max(tu[0], mu[0]); h = min(tz[1], mz[1]) - max(tz[0], mz[0])
    if w <= 0 or h <= 0:
        return 0.0
    i = w * h
    return i / ((tu[1] - tu[0]) * (tz[1] - tz[0]) + (mu[1] - mu[0]) * (mz[1] - mz[0]) - i)


def main():
    truth = json.load(open(sys.argv[1]))
    model = json.load(open(sys.argv[2]))
    off = model.get("origin_offset", [0, 0, 0])
    T = []
    for r in truth["rooms"]:
        for w in r["walls"]:
            for o in w["openings"]:
                T.append((w["id"], o))
    M = []
    for r in model["rooms"]:
        for s in r["surfaces"]:
            for o in s.get("openings", []):
                c = o["corners"]  # world already
                M.append((s["id"], o, c))
    print("truth:")
    for wid, o in T:
        x0, y0, x1, y1, z0, z1 = span(o["corners"])
        print(f"  {wid:6} {o['kind']:6} ({x0:5.2f},{y0:5.2f})-({x1:5.2f},{y1:5.2f}) z {z0:4.2f}-{z1:4.2f}  "
              f"w {o['width']:.2f} h {o['height']:.2f} pane {o.get('pane_depth', 0):.2f}")
    print("model:")
    for sid, o, c in M:
        best = max([(iou_on(t["corners"], c), t["kind"]) for _, t in T] or [(0, "")])
        x0, y0, x1, y1, z0, z1 = span(c)
        tag = "ok " if best[0] >= 0.5 else "FALSE"
        print(f"  {tag} {sid:6} {o['kind']:6} ({x0:5.2f},{y0:5.2f})-({x1:5.2f},{y1:5.2f}) z {z0:4.2f}-{z1:4.2f}  "
              f"w {o['width']:.2f} h {o['height']:.2f} conf {o['confidence']:.2f} leaf {o.get('leaf', '')!s:5} best IoU {best[0]:.2f} {best[1]}")


if __name__ == "__main__":
    main()
