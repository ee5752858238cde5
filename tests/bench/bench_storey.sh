#!/usr/bin/env bash
# The storey benchmark (issue 15): a generated L-shaped storey of 15 rooms (16 scans, ~20 M
# points), reconstructed end to end RUNS times; prints the median wall time, the median peak
# RSS against the budget (2 x the float xyz size + 100 MB), the stage times of the last run
# and the rooms report of `eval`.
#   bash tests/bench/bench_storey.sh [build/bin/roomtrace] [seed] [runs]
# PRESET=large (or any preset) runs another generated scene the same way (issue 20's `large`).
set -euo pipefail
PRESET=${PRESET:-storey}
BIN=${1:-build/bin/roomtrace}
SEED=${2:-4242}
RUNS=${3:-3}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
"$BIN" synth --preset "$PRESET" --seed "$SEED" -o "$T/scene" 2>&1 | tail -1
POINTS=$(python3 -c "import json; print(sum(s.get('points', 0) for s in json.load(open('$T/scene/truth.json'))['scans']))")
for k in $(seq "$RUNS"); do
  rm -rf "$T/out"
  /usr/bin/time -f "%e %M" -o "$T/time.$k" "$BIN" reconstruct --manifest "$T/scene/scans.json" -o "$T/out" 2> "$T/log.$k" || { cat "$T/log.$k"; exit 1; }
done
python3 - "$T" "$RUNS" "$POINTS" "$PRESET" <<'PY'
import json, statistics, sys
t, runs, points = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rows = [open(f"{t}/time.{k}").read().split() for k in range(1, runs + 1)]
secs = statistics.median(float(r[0]) for r in rows)
rss = statistics.median(int(r[1]) for r in rows) / 1024
budget = 2 * points * 12 / 2**20 + 100
m = json.load(open(f"{t}/out/model.json"))
print(f"{sys.argv[4]}: {points / 1e6:.1f} M points, {len(m['rooms'])} rooms, {len(m['connections'])} connections")
print(f"end to end: median {secs:.1f} s over {runs} runs ({points / secs / 1e6:.2f} M points/s)")
print(f"peak RSS: median {rss:.0f} MiB; budget 2 x xyz + 100 MB = {budget:.0f} MiB")
timings = m["stats"]["timings_s"]
print("stages (last run): " + ", ".join(f"{k} {v:.1f}s" for k, v in timings.items() if v >= 0.05))
mem = m["stats"].get("peak_rss_mb_by_stage", {})
print("peak RSS by stage (last run, MiB): " + ", ".join(f"{k} {v:.0f}" for k, v in sorted(mem.items(), key=lambda kv: -kv[1])))
PY
"$BIN" eval --model "$T/out/model.json" --truth "$T/scene/truth.json" 2>&1 >/dev/null | grep "^eval:"
