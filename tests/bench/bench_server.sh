#!/usr/bin/env bash
# Daemon benchmark on loopback: status requests with wrk (idle and while a reconstruction
# runs) and a 1 GB upload (throughput, daemon peak RSS before/after).
#   bash tests/bench/bench_server.sh [build/bin/roomtrace]
set -euo pipefail
BIN=${1:-build/bin/roomtrace}
T=$(mktemp -d)
trap 'kill $PID 2>/dev/null || true; rm -rf "$T"' EXIT
"$BIN" serve --listen 127.0.0.1:0 --data "$T/data" 2> "$T/log" &
PID=$!
for _ in $(seq 100); do grep -q "listening on" "$T/log" && break; sleep 0.1; done
URL=$(grep -o "http://127.0.0.1:[0-9]*" "$T/log" | head -1)
rss() { awk '/VmHWM/ {print $2 / 1024 " MB"}' /proc/$PID/status; }

"$BIN" synth --preset office --seed 7 --step 0.1 -o "$T/scene" > /dev/null 2>&1
ORIGIN=$(python3 -c "import json,sys; print(json.load(open('$T/scene/scans.json'))['scans'][0]['origin'])")
UP=$(curl -s -X POST -H 'Content-Type: application/octet-stream' --data-binary @"$T/scene/scan_000.ply" "$URL/v1/uploads" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])")
job() { curl -s -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$UP\",\"origin\":$ORIGIN}]}" "$URL/v1/jobs" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])"; }
J=$(job)
until curl -s "$URL/v1/jobs/$J" | grep -q '"successful"'; do sleep 0.2; done

echo "== GET /v1/jobs/{id}, idle (wrk -t2 -c32 -d10s)"
wrk -t2 -c32 -d10s --latency "$URL/v1/jobs/$J" | grep -E "Requests/sec|Latency|99%"
echo "== the same while a reconstruction runs"
for _ in 1 2 3; do job > /dev/null; done
wrk -t2 -c32 -d10s --latency "$URL/v1/jobs/$J" | grep -E "Requests/sec|Latency|99%"
curl -s "$URL/v1/jobs?status=running" | grep -q running && echo "(a job was running during the measurement)"

echo "== 1 GB upload; daemon peak RSS before: $(rss)"
head -c 1073741824 /dev/zero > "$T/1g.bin"
curl -s -o /dev/null -w "upload: %{size_upload} bytes in %{time_total} s = %{speed_upload} B/s\n" \
  -X POST -H "Content-Type: application/octet-stream" -T "$T/1g.bin" "$URL/v1/uploads"
echo "daemon peak RSS after: $(rss)"
