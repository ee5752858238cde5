#!/usr/bin/env python3
"""Plan view of a raw point cloud (binary little-endian or ASCII PLY, or x y z text), to
check a model's rooms by eye: points between --zmin and --zmax (default: all) as a density
image, seen from above; with --model, the model's room polygons drawn over it in red and
their ids written beside.

  tools/plan_view.py cloud.ply -o plan_raw.png [--model out/model.json] [--cell 0.05]
                     [--zmin -0.5 --zmax 1.2]

Pure Python (no numpy): a few seconds per million points.
"""
import argparse
import json
import math
import struct
import sys
import zlib

SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
         "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}
FMT = {"char": "b", "uchar": "B", "int8": "b", "uint8": "B", "short": "h", "ushort": "H", "int16": "h", "uint16": "H",
       "int": "i", "uint": "I", "int32": "i", "uint32": "I", "float": "f", "float32": "f", "double": "d", "float64": "d"}


def read_points(path):
    with open(path, "rb") as f:
        head = f.read(4)
        f.seek(0)
        if head != b"ply\n" and head != b"ply\r":
            for line in f:
                t = line.split()
                if not t or t[0].startswith(b"#"):
                    continue
                try:
                    yield float(t[0]), float(t[1]), float(t[2])
                except (ValueError, IndexError):
                    continue
            return
        props, n, fmt = [], 0, "ascii"
        in_vertex = False
        while True:
            line = f.readline().decode("ascii", "replace").strip()
            t = line.split()
            if not t:
                continue
            if t[0] == "format":
                fmt = t[1]
            elif t[0] == "element":
                in_vertex = t[1] == "vertex"
                if in_vertex:
                    n = int(t[2])
            elif t[0] == "property" and in_vertex:
                props.append((t[-1], t[1]))
            elif t[0] == "end_header":
                break
        names = [p[0] for p in props]
        ix, iy, iz = names.index("x"), names.index("y"), names.index("z")
        if fmt == "ascii":
            for _ in range(n):
                t = f.readline().split()
                yield float(t[ix]), float(t[iy]), float(t[iz])
            return
        end = "<" if fmt == "binary_little_endian" else ">"
        st = struct.Struct(end + "".join(FMT[p[1]] for p in props))
        data = f.read(st.size * n)
        for v in st.iter_unpack(data[: st.size * (len(data) // st.size)]):
            yield v[ix], v[iy], v[iz]


def write_png(path, w, h, rgb):
    raw = b"".join(b"\x00" + bytes(rgb[r * w * 3:(r + 1) * w * 3]) for r in range(h))
    def chunk(t, d):
        c = struct.pack(">I", len(d)) + t + d
        return c + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cloud")
    ap.add_argument("-o", "--out", required=True)
    ap.add_argument("--model")
    ap.add_argument("--cell", type=float, default=0.05)
    ap.add_argument("--zmin", type=float, default=-math.inf)
    ap.add_argument("--zmax", type=float, default=math.inf)
    ap.add_argument("--clip", type=float, default=1.0, help="percentile (both ends) of x and y kept, against far outliers")
    a = ap.parse_args()
    pts = [(x, y) for x, y, z in read_points(a.cloud) if a.zmin <= z <= a.zmax]
    if not pts:
        sys.exit("plan_view: no points in the height range")
    xs, ys = sorted(p[0] for p in pts), sorted(p[1] for p in pts)
    k = int(len(xs) * a.clip / 100)
    x0, x1, y0, y1 = xs[k], xs[-1 - k], ys[k], ys[-1 - k]
    polys = []
    if a.model:
        m = json.load(open(a.model))
        for r in m["rooms"]:
            polys.append((r.get("name", r["id"]), r["polygon"]))
            for q in r["polygon"]:
                x0, x1, y0, y1 = min(x0, q[0]), max(x1, q[0]), min(y0, q[1]), max(y1, q[1])
    x0, y0, x1, y1 = x0 - 0.5, y0 - 0.5, x1 + 0.5, y1 + 0.5
    w, h = int((x1 - x0) / a.cell) + 1, int((y1 - y0) / a.cell) + 1
    cnt = [0] * (w * h)
    for x, y in pts:
        i, j = int((x - x0) / a.cell), int((y1 - y) / a.cell)
        if 0 <= i < w and 0 <= j < h:
            cnt[j * w + i] += 1
    top = sorted(c for c in cnt if c)[int(0.95 * sum(1 for c in cnt if c))] if any(cnt) else 1
    rgb = bytearray(w * h * 3)
    for k2, c in enumerate(cnt):
        v = 255 - int(255 * min(1.0, c / max(1, top)))
        rgb[3 * k2:3 * k2 + 3] = bytes((v, v, v))
    def dot(i, j, col):
        if 0 <= i < w and 0 <= j < h:
            rgb[3 * (j * w + i):3 * (j * w + i) + 3] = bytes(col)
    for name, poly in polys:
        for s in range(len(poly)):
            (ax, ay), (bx, by) = poly[s][:2], poly[(s + 1) % len(poly)][:2]
            steps = int(max(abs(bx - ax), abs(by - ay)) / a.cell * 2) + 1
            for t in range(steps + 1):
                x, y = ax + (bx - ax) * t / steps, ay + (by - ay) * t / steps
                i, j = int((x - x0) / a.cell), int((y1 - y) / a.cell)
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        dot(i + di, j + dj, (220, 0, 0))
    write_png(a.out, w, h, rgb)
    print(f"plan_view: {len(pts)} points, {w}x{h} px at {a.cell} m, x {x0:.1f}..{x1:.1f} y {y0:.1f}..{y1:.1f}, {len(polys)} rooms -> {a.out}")


if __name__ == "__main__":
    main()
