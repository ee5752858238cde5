#!/usr/bin/env bash
# Several daemons on one PostgreSQL queue (a private cluster in a temp folder, run as
# nobody when root): the drain time of N small jobs with 1 and with 2 daemons x 1 worker,
# status reads (wrk) from a daemon while jobs run, and the failover time of a job whose
# daemon is killed (-9).
#   bash tests/bench/bench_scaleout.sh [build/bin/roomtrace] [jobs=40]
set -euo pipefail
BIN=$(realpath "${1:-build/bin/roomtrace}")
N=${2:-40}
PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
T=$(mktemp -d)
AS=""
if [ "$(id -u)" -eq 0 ]; then AS="runuser -u nobody --"; chown nobody "$T"; fi
killall_in() { for f in "$1"/*.daemon-pid; do [ -f "$f" ] && kill -9 "$(cat "$f")" 2>/dev/null; rm -f "$f"; done; return 0; }
cleanup() {
  for d in "$T"/*/; do killall_in "$d"; done
  $AS "$PGBIN/pg_ctl" -D "$T/pg" -m immediate stop > /dev/null 2>&1 || true
  rm -rf "$T"
}
trap cleanup EXIT
PORT=$(python3 -c "import socket; s=socket.socket(); s.bind(('127.0.0.1',0)); print(s.getsockname()[1])")
$AS "$PGBIN/initdb" -D "$T/pg" -U roomtrace --auth=trust --no-sync > /dev/null
$AS "$PGBIN/pg_ctl" -D "$T/pg" -l "$T/pg.log" -w -o "-p $PORT -k $T -c listen_addresses=127.0.0.1" start > /dev/null
psql() { "$PGBIN/psql" -X -q -t -A "postgresql://roomtrace@127.0.0.1:$PORT/$1" -c "$2"; }

"$BIN" synth --preset office --seed 31 --step 0.4 --cell 0.1 -o "$T/scene" > /dev/null 2>&1
ORIGIN=$(python3 -c "import json; print(json.load(open('$T/scene/scans.json'))['scans'][0]['origin'])")

# start DB ROOT TAG LEASE -> URL of the new daemon
start() {
  mkdir -p "$2"
  echo "{\"workers\": 1, \"store\": \"postgresql://roomtrace@127.0.0.1:$PORT/$1\", \"lease_s\": $4}" > "$2/$3.json"
  "$BIN" serve --config "$2/$3.json" --listen 127.0.0.1:0 --data "$2/d" > /dev/null 2> "$2/$3.log" &
  echo $! > "$2/$3.daemon-pid"
  for _ in $(seq 600); do grep -q "listening on" "$2/$3.log" && break; sleep 0.05; done
  grep -o "http://127.0.0.1:[0-9]*" "$2/$3.log" | head -1
}
upload() { curl -s -X POST -H 'Content-Type: application/octet-stream' --data-binary @"$T/scene/scan_000.ply" "$1/v1/uploads" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])"; }
job() { curl -s -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$2\",\"origin\":$ORIGIN}]}" "$1/v1/jobs" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])"; }
now() { date +%s.%N; }

# drain DAEMONS: N jobs queued while the daemons are up, seconds until all are successful
drain() {
  local db="q$1" root="$T/root$1" urls=()
  psql postgres "CREATE DATABASE $db"
  for k in $(seq "$1"); do urls+=("$(start "$db" "$root" "d$k" 30)"); done
  local up; up=$(upload "${urls[0]}")
  local t0; t0=$(now)
  for i in $(seq "$N"); do
    curl -s -o /dev/null -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$up\",\"origin\":$ORIGIN}]}" "${urls[$((i % $1))]}/v1/jobs"
  done
  until [ "$(psql "$db" "SELECT COUNT(*) FROM jobs WHERE status = 'successful'")" = "$N" ]; do sleep 0.1; done
  python3 -c "print(round($(now) - $t0, 2))"
  killall_in "$root"
}
echo "== drain of $N small jobs (office seed 31, step 0.4), daemons x 1 worker, $(nproc) cores"
T1=$(drain 1)
T2=$(drain 2)
python3 -c "print(f'1 daemon: $T1 s ({$N/$T1:.2f} jobs/s); 2 daemons: $T2 s ({$N/$T2:.2f} jobs/s); speed-up {$T1/$T2:.2f}x')"

echo "== GET /v1/jobs/{id} from a daemon on PostgreSQL while the other runs jobs (wrk -t2 -c32 -d10s)"
psql postgres "CREATE DATABASE reads"
A=$(start reads "$T/reads" a 30)
B=$(start reads "$T/reads" b 30)
UP=$(upload "$A")
J=$(job "$A" "$UP")
until curl -s "$A/v1/jobs/$J" | grep -q '"successful"'; do sleep 0.2; done
for _ in $(seq 20); do job "$B" "$UP" > /dev/null; done
wrk -t2 -c32 -d10s --latency "$A/v1/jobs/$J" | grep -E "Requests/sec|Latency  |99%"
echo "(jobs running during the measurement: $(psql reads "SELECT COUNT(*) FROM jobs WHERE status IN ('running', 'successful') AND id <> '$J'"))"
killall_in "$T/reads"

echo "== failover: a daemon killed (-9) mid-job, lease_s 5; seconds until another daemon runs it"
psql postgres "CREATE DATABASE fo"
for trial in 1 2 3; do
  root="$T/fo$trial"
  A=$(start fo "$root" a 5); PA=$(cat "$root/a.daemon-pid")
  B=$(start fo "$root" b 5)
  UP=$(upload "$A")
  NODE_A=$(grep -o "node [^,]*" "$root/a.log" | cut -d' ' -f2)
  J=$(job "$A" "$UP")
  until [ "$(psql fo "SELECT lease_owner FROM jobs WHERE id = '$J'")" = "$NODE_A" ]; do
    [ "$(psql fo "SELECT COALESCE(lease_owner, '') FROM jobs WHERE id = '$J'")" != "" ] && break; sleep 0.02; done
  OWNER=$(psql fo "SELECT lease_owner FROM jobs WHERE id = '$J'")
  if [ "$OWNER" != "$NODE_A" ]; then echo "trial $trial: the other daemon took it first; skipped"; killall_in "$root"; continue; fi
  kill -9 "$PA"; t0=$(now)
  until [ "$(psql fo "SELECT COALESCE(lease_owner, '') FROM jobs WHERE id = '$J'")" != "$NODE_A" ] && \
        [ "$(psql fo "SELECT status FROM jobs WHERE id = '$J'")" != "accepted" ]; do sleep 0.02; done
  echo "trial $trial: running elsewhere after $(python3 -c "print(round($(now) - $t0, 2))") s"
  killall_in "$root"
done
