#!/usr/bin/env bash
# Issue 20's scale test: the storey (seed 4242, 16 scans) generated at finer angular steps
# for about 25, 50, 100 and 200 M points, each reconstructed once; peak RSS (time -v's
# maximum resident set) and points/s per size go to a JSON file, and docs/rss_curve.png is
# drawn from it. synth writes one scan at a time, so generating 200 M points holds one
# scan (12.5 M points), not the scene. Needs about 12 GB of free disk for the largest size.
#   bash tests/bench/bench_rss_curve.sh [build/bin/roomtrace] [rss_curve.json] [docs/rss_curve.png]
# STEPS="0.15 0.106 0.075 0.053" picks the sizes (storey default 0.15 deg: 25.6 M points);
# BASELINE=path/to/older/roomtrace also runs an older binary on the smallest size.
# SCENES=DIR keeps each generated scene in DIR/storey_SEED_STEP and uses one found there
# (reruns skip synth: the 200 M point scene takes 5 minutes to generate).
set -euo pipefail
BIN=${1:-build/bin/roomtrace}
OUT=${2:-rss_curve.json}
PNG=${3:-docs/rss_curve.png}
STEPS=${STEPS:-"0.15 0.106 0.075 0.053"}
SEED=${SEED:-4242}
T=$(mktemp -d "${TMPDIR:-/tmp}/rss_curve.XXXXXX")
trap 'rm -rf "$T"' EXIT
runs=()
run() {  # binary, scene, label -> one JSON object
  rm -rf "$T/out"
  /usr/bin/time -f "%e %M" -o "$T/time" "$1" reconstruct --manifest "$2/scans.json" -o "$T/out" 2> "$T/log" || { tail -5 "$T/log"; exit 1; }
  "$BIN" eval --model "$T/out/model.json" --truth "$2/truth.json" 2>&1 >/dev/null | grep "^eval:" > "$T/eval" || true
  python3 - "$T" "$2" "$3" <<'PY'
import json, sys
t, scene, step = sys.argv[1:4]
secs, kb = open(f"{t}/time").read().split()
m = json.load(open(f"{t}/out/model.json"))
s = m["stats"]
print(json.dumps({"step_deg": float(step), "points": s["points_in"], "seconds": float(secs), "peak_rss_mib": round(int(kb) / 1024),
                  "rooms": len(m["rooms"]), "openings": sum(len(f.get("openings", [])) for r in m["rooms"] for f in r["surfaces"]),
                  "points_used": s["points_used"], "timings_s": {k: round(v, 2) for k, v in s["timings_s"].items()},
                  "peak_rss_mb_by_stage": s.get("peak_rss_mb_by_stage", {}), "eval": open(f"{t}/eval").read().strip()}))
PY
}
baseline=""
for step in $STEPS; do
  scene="$T/scene"
  [ -n "${SCENES:-}" ] && scene="$SCENES/storey_${SEED}_$step"
  if [ -z "${SCENES:-}" ] || [ ! -f "$scene/scans.json" ]; then
    rm -rf "$scene"
    /usr/bin/time -f "%e %M" -o "$T/synth_time" "$BIN" synth --preset storey --seed "$SEED" --step "$step" -o "$scene" 2>&1 | tail -1 >&2
    echo "synth step $step: $(cat "$T/synth_time") (s, KB)" >&2
  fi
  r=$(run "$BIN" "$scene" "$step")
  echo "$r" >&2
  runs+=("$r")
  if [ -n "${BASELINE:-}" ] && [ -z "$baseline" ]; then
    baseline=$(run "$BASELINE" "$scene" "$step")
    echo "baseline: $baseline" >&2
  fi
  rm -rf "$T/scene" "$T/out"
done
python3 - "$OUT" "$baseline" "${runs[@]}" <<'PY'
import json, sys
out, base, runs = sys.argv[1], sys.argv[2], [json.loads(r) for r in sys.argv[3:]]
d = {"title": "STOREY SEED 4242, 16 SCANS: PEAK RSS AGAINST INPUT SIZE", "budget_mib": 4096, "runs": runs}
if base:
    d["baseline"] = [json.loads(base)]
json.dump(d, open(out, "w"), indent=1)
for r in runs:
    print(f"{r['points'] / 1e6:6.1f} M points: {r['seconds']:6.1f} s, {r['points'] / r['seconds'] / 1e6:.2f} M points/s, peak RSS {r['peak_rss_mib']} MiB; {r['eval']}")
PY
python3 "$(dirname "$0")/plot_rss_curve.py" "$OUT" "$PNG"
