#!/usr/bin/env python3
"""Draws the peak RSS of a job against its input size (bench_rss_curve.sh's JSON) as a PNG.

Plain Python (zlib, a built-in 5x7 font): the machine and CI have no plotting library, and
this figure is not worth adding one.
    python3 tests/bench/plot_rss_curve.py rss_curve.json docs/rss_curve.png
"""
import json
import struct
import sys
import zlib

FONT = {  # 5x7 glyphs, one string of 5 bits per row
    "0": "01110 10001 10011 10101 11001 10001 01110", "1": "00100 01100 00100 00100 00100 00100 01110",
    "2": "01110 10001 00001 00010 00100 01000 11111", "3": "11110 00001 00001 01110 00001 00001 11110",
    "4": "00010 00110 01010 10010 11111 00010 00010", "5": "11111 10000 11110 00001 00001 10001 01110",
    "6": "00110 01000 10000 11110 10001 10001 01110", "7": "11111 00001 00010 00100 01000 01000 01000",
    "8": "01110 10001 10001 01110 10001 10001 01110", "9": "01110 10001 10001 01111 00001 00010 01100",
    "A": "01110 10001 10001 11111 10001 10001 10001", "B": "11110 10001 10001 11110 10001 10001 11110",
    "C": "01110 10001 10000 10000 10000 10001 01110", "D": "11110 10001 10001 10001 10001 10001 11110",
    "E": "11111 10000 10000 11110 10000 10000 11111", "F": "11111 10000 10000 11110 10000 10000 10000",
    "G": "01110 10001 10000 10111 10001 10001 01111", "H": "10001 10001 10001 11111 10001 10001 10001",
    "I": "01110 00100 00100 00100 00100 00100 01110", "K": "10001 10010 10100 11000 10100 10010 10001",
    "L": "10000 10000 10000 10000 10000 10000 11111", "M": "10001 11011 10101 10101 10001 10001 10001",
    "N": "10001 11001 10101 10011 10001 10001 10001", "O": "01110 10001 10001 10001 10001 10001 01110",
    "P": "11110 10001 10001 11110 10000 10000 10000", "R": "11110 10001 10001 11110 10100 10010 10001",
    "S": "01111 10000 10000 01110 00001 00001 11110", "T": "11111 00100 00100 00100 00100 00100 00100",
    "U": "10001 10001 10001 10001 10001 10001 01110", "V": "10001 10001 10001 10001 10001 01010 00100",
    "W": "10001 10001 10001 10101 10101 10101 01010", "X": "10001 10001 01010 00100 01010 10001 10001",
    "Y": "10001 10001 01010 00100 00100 00100 00100", "Z": "11111 00001 00010 00100 01000 10000 11111",
    " ": "00000 00000 00000 00000 00000 00000 00000", ".": "00000 00000 00000 00000 00000 01100 01100",
    "/": "00001 00010 00010 00100 01000 01000 10000", "(": "00010 00100 01000 01000 01000 00100 00010",
    ")": "01000 00100 00010 00010 00010 00100 01000", "-": "00000 00000 00000 11111 00000 00000 00000",
    ",": "00000 00000 00000 00000 01100 00100 01000", ":": "00000 01100 01100 00000 01100 01100 00000",
    "=": "00000 00000 11111 00000 11111 00000 00000", "+": "00000 00100 00100 11111 00100 00100 00000",
}


class Canvas:
    def __init__(self, w, h):
        self.w, self.h = w, h
        self.px = bytearray(b"\xff" * (w * h * 3))

    def dot(self, x, y, c):
        if 0 <= x < self.w and 0 <= y < self.h:
            self.px[3 * (y * self.w + x):3 * (y * self.w + x) + 3] = bytes(c)

    def rect(self, x0, y0, x1, y1, c):
        for y in range(int(y0), int(y1) + 1):
            for x in range(int(x0), int(x1) + 1):
                self.dot(x, y, c)

    def line(self, x0, y0, x1, y1, c, width=1):
        n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        for i in range(n + 1):
            t = i / n
            x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
            self.rect(x - width // 2, y - width // 2, x + width // 2, y + width // 2, c)

    def text(self, x, y, s, c=(0, 0, 0), scale=2, anchor="left"):
        s = s.upper()
        wpx = len(s) * 6 * scale
        if anchor == "center":
            x -= wpx // 2
        elif anchor == "right":
            x -= wpx
        for k, ch in enumerate(s):
            rows = FONT.get(ch, FONT[" "]).split()
            for r, bits in enumerate(rows):
                for col, b in enumerate(bits):
                    if b == "1":
                        self.rect(x + (6 * k + col) * scale, y + r * scale, x + (6 * k + col) * scale + scale - 1, y + r * scale + scale - 1, c)

    def png(self, path):
        raw = b"".join(b"\x00" + bytes(self.px[3 * y * self.w:3 * (y + 1) * self.w]) for y in range(self.h))
        chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
        with open(path, "wb") as f:
            f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", self.w, self.h, 8, 2, 0, 0, 0)) +
                    chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def nice(top):
    for step in (50, 100, 200, 250, 500, 1000, 2000):
        if top / step <= 6:
            return step
    return 5000


def main():
    data = json.load(open(sys.argv[1]))
    runs = sorted(data["runs"], key=lambda r: r["points"])
    W, H, L, R, T, B = 900, 560, 110, 40, 70, 90
    c = Canvas(W, H)
    xmax = max(r["points"] for r in runs) / 1e6 * 1.08
    held = []  # holding every point: the measured baseline, in proportion to the points
    for b in data.get("baseline", []):
        held = [(r["points"] / 1e6, b["peak_rss_mib"] * r["points"] / b["points"]) for r in runs]
    ymax = max([r["peak_rss_mib"] for r in runs] + [data.get("budget_mib", 0)] + [v for _, v in held]) * 1.12
    X = lambda v: L + v / xmax * (W - L - R)
    Y = lambda v: H - B - v / ymax * (H - T - B)
    grey, ink = (220, 220, 220), (0, 0, 0)
    ys = nice(ymax)
    for v in range(0, int(ymax) + 1, ys):
        c.line(L, Y(v), W - R, Y(v), grey)
        c.text(L - 10, Y(v) - 7, str(v), anchor="right")
    xs = 25 if xmax <= 250 else 50
    for v in range(0, int(xmax) + 1, xs):
        c.line(X(v), T, X(v), H - B, grey)
        c.text(X(v), H - B + 10, str(v), anchor="center")
    c.line(L, H - B, W - R, H - B, ink, 2)
    c.line(L, T, L, H - B, ink, 2)
    if "budget_mib" in data:
        for x in range(L, W - R, 12):
            c.line(x, Y(data["budget_mib"]), min(x + 6, W - R), Y(data["budget_mib"]), (200, 60, 60), 2)
        c.text(W - R - 4, Y(data["budget_mib"]) - 20, "target %d MIB" % data["budget_mib"], (200, 60, 60), anchor="right")
    grey2 = (140, 140, 140)
    for (x0, y0), (x1, y1) in zip(held, held[1:]):
        for k in range(0, 40, 2):
            c.line(X(x0 + (x1 - x0) * k / 40), Y(y0 + (y1 - y0) * k / 40), X(x0 + (x1 - x0) * (k + 1) / 40), Y(y0 + (y1 - y0) * (k + 1) / 40), grey2, 2)
    for b in data.get("baseline", []):  # measured
        c.rect(X(b["points"] / 1e6) - 5, Y(b["peak_rss_mib"]) - 5, X(b["points"] / 1e6) + 5, Y(b["peak_rss_mib"]) + 5, grey2)
    if held:
        c.text(X(held[-1][0]) - 10, Y(held[-1][1]) - 50, "EVERY POINT HELD (%d MIB MEASURED," % data["baseline"][0]["peak_rss_mib"], grey2, anchor="right")
        c.text(X(held[-1][0]) - 10, Y(held[-1][1]) - 32, "IN PROPORTION BEYOND)", grey2, anchor="right")
    blue = (30, 90, 200)
    for a, b in zip(runs, runs[1:]):
        c.line(X(a["points"] / 1e6), Y(a["peak_rss_mib"]), X(b["points"] / 1e6), Y(b["peak_rss_mib"]), blue, 3)
    for k, r in enumerate(runs):
        x, y = X(r["points"] / 1e6), Y(r["peak_rss_mib"])
        c.rect(x - 5, y - 5, x + 5, y + 5, blue)
        dy = -42 if k % 2 == 0 else -80  # staggered: neighbours do not overlap
        c.text(x, y + dy, "%d MIB" % r["peak_rss_mib"], blue, anchor="center")
        c.text(x, y + dy + 18, "%.1f M PTS/S" % (r["points"] / r["seconds"] / 1e6), (90, 90, 90), anchor="center")
    c.text(W // 2, 20, data.get("title", "PEAK RSS AGAINST INPUT SIZE"), anchor="center")
    c.text(W // 2, H - 40, "INPUT POINTS (MILLIONS)", anchor="center")
    c.text(14, T - 30, "PEAK RSS (MIB)")
    c.png(sys.argv[2])


if __name__ == "__main__":
    main()
