#!/usr/bin/env python3
"""Opening precision/recall of a model.json against per-point door/window instances.

For labelled clouds such as ScanNet (text columns x y z ... class instance): each door or
window instance is projected onto the model wall it lies on (nearest plane, most points
inside the wall, at most --max-distance in front of it or --max-recess behind it), its
2nd-98th percentile box is the true opening; instances whose boxes
overlap on one wall (a door leaf and its frame) are one opening. A model opening matches
a true one at IoU >= 0.5.

usage: instance_openings_eval.py MODEL.json CLOUD.txt [--door 8] [--window 9]
       [--class-col 6] [--instance-col 7] [--max-distance 0.4] [--max-recess 1.0]
"""
import argparse, json, sys


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, max(0, int(q * (len(v) - 1))))]


def iou(a, b):
    w = min(a[2], b[2]) - max(a[0], b[0]); h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0: return 0.0
    i = w * h
    return i / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - i)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('model'); ap.add_argument('cloud')
    ap.add_argument('--door', type=int, default=8); ap.add_argument('--window', type=int, default=9)
    ap.add_argument('--class-col', type=int, default=6); ap.add_argument('--instance-col', type=int, default=7)
    ap.add_argument('--max-distance', type=float, default=0.4, help='m, an instance farther in front of every wall (in the room) is not on one')
    ap.add_argument('--max-recess', type=float, default=1.0,
                    help='m, how far behind a wall (outside the room, within its extent) an instance may be and still be that '
                         "wall's: a door set deep in a reveal, or at the back of an alcove between built-in cabinets, is "
                         'reached through the wall\'s face (its opening is there)')
    a = ap.parse_args()
    m = json.load(open(a.model))
    walls = [s for r in m['rooms'] for s in r['surfaces'] if s['kind'] == 'wall']
    off = m.get('origin_offset', [0, 0, 0])
    inst = {}
    for ln, line in enumerate(open(a.cloud), 1):
        if line.startswith('#') or not line.strip(): continue
        f = line.split()
        c = int(float(f[a.class_col]))
        if c not in (a.door, a.window): continue
        inst.setdefault((c, int(float(f[a.instance_col]))), []).append((float(f[0]), float(f[1]), float(f[2])))
    truth = []  # [wall id, kind, rect, instances]
    for (c, i), pts in sorted(inst.items()):
        best = None
        for w in walls:
            n, d, g = w['plane']['normal'], w['plane']['d'], w['grid']
            o = [g['origin'][k] - off[k] for k in range(3)] if False else g['origin']
            # Signed, + into the room (the schema's normals face it): in front an instance may
            # be a leaf swung open or another object, behind it lies in the wall's reveal.
            dist = sorted(n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + d for p in pts)
            sd = dist[len(dist) // 2]
            md = abs(sd)
            uv = [(sum((p[k] - o[k]) * g['u'][k] for k in range(3)), sum((p[k] - o[k]) * g['v'][k] for k in range(3))) for p in pts]
            W, H = g['width'] * g['cell'], g['height'] * g['cell']
            inside = sum(1 for u, v in uv if -0.1 <= u <= W + 0.1 and -0.1 <= v <= H + 0.1) / len(uv)
            if inside >= 0.5 and -a.max_recess <= sd <= a.max_distance and (best is None or md < best[0]):
                best = (md, w['id'], uv)
        kind = 'door' if c == a.door else 'window'
        if best is None:
            print(f'  {kind} instance {i} ({len(pts)} pts): on no model wall', file=sys.stderr)
            truth.append([None, kind, None, [i]])
            continue
        us, vs = [u for u, _ in best[2]], [v for _, v in best[2]]
        truth.append([best[1], kind, [pct(us, .02), pct(vs, .02), pct(us, .98), pct(vs, .98)], [i]])
    merged = True
    while merged:  # a leaf and its frame, two halves of one door: one opening
        merged = False
        for x in range(len(truth)):
            for y in range(x + 1, len(truth)):
                A, B = truth[x], truth[y]
                if A[0] is None or A[0] != B[0] or A[1] != B[1]: continue
                ra, rb = A[2], B[2]
                w = min(ra[2], rb[2]) - max(ra[0], rb[0]); h = min(ra[3], rb[3]) - max(ra[1], rb[1])
                small = min((ra[2] - ra[0]) * (ra[3] - ra[1]), (rb[2] - rb[0]) * (rb[3] - rb[1]))
                if w > 0 and h > 0 and w * h >= 0.5 * small:
                    A[2] = [min(ra[0], rb[0]), min(ra[1], rb[1]), max(ra[2], rb[2]), max(ra[3], rb[3])]
                    A[3] += B[3]; del truth[y]; merged = True; break
            if merged: break
    model = [(w['id'], o) for w in walls for o in w.get('openings', [])]
    used, matches = set(), []
    for t in truth:
        if t[0] is None: continue
        cand = [(iou(t[2], o['rect_uv']), k) for k, (wid, o) in enumerate(model) if wid == t[0] and k not in used]
        if cand and max(cand)[0] >= 0.5:
            s, k = max(cand); used.add(k); matches.append((t, model[k][1], s))
    for t in truth:
        mt = [x for x in matches if x[0] is t]
        r = '[' + ', '.join('%.2f' % v for v in t[2]) + ']' if t[2] else '-'
        print(f'truth {t[1]:6s} instances {t[3]} wall {t[0]} rect {r} ->',
              f'{mt[0][1]["id"]} {mt[0][1]["kind"]} IoU {mt[0][2]:.2f}' if mt else 'missed')
    for k, (wid, o) in enumerate(model):
        if k not in used: print(f'model {o["id"]} {o["kind"]} on {wid} rect {o["rect_uv"]}: no true opening')
    T, M, K = len(truth), len(model), len(matches)
    kind = sum(1 for t, o, _ in matches if t[1] == o['kind'])
    we = sum(abs((t[2][2] - t[2][0]) - o['width']) for t, o, _ in matches) / max(K, 1)
    he = sum(abs((t[2][3] - t[2][1]) - o['height']) for t, o, _ in matches) / max(K, 1)
    print(json.dumps({'truth': T, 'model': M, 'matched': K, 'precision': K / M if M else None, 'recall': K / T if T else None,
                      'kind_accuracy': kind / K if K else None, 'width_error_m': we, 'height_error_m': he}))


if __name__ == '__main__':
    main()
