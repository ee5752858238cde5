#!/usr/bin/env bash
# Several daemons on one PostgreSQL queue (a private cluster in a temp folder, run as
# nobody when root): the drain time of N small jobs with 1 and with 2 daemons x 1 worker,
# per core (job_threads 1: one daemon uses one core, two use two) and with each job using
# every core (job_threads 0, the default); status reads (wrk) from a daemon while jobs
# run; the failover time of a job whose daemon is killed (-9). Every figure is the median
# of REPS runs (1- and 2-daemon drains interleaved, so a change of the machine's load
# hits both alike); the load average is printed with each. Each drain's CPU-seconds (user +
# sys, tests/bench/cpu_account.py): the whole machine (/proc/stat, other users included) and
# the benchmark's own processes split into the daemons, the job processes they spawn,
# PostgreSQL and this script (curl, psql, python); per job and as busy cores.
#   bash tests/bench/bench_scaleout.sh [build/bin/roomtrace] [jobs=40] [reps=3]
#   THREADS="1 0"  the job_threads values the drain is measured with
#   SECTIONS="drain reads failover"  which measurements run
#   BIN_B=other/roomtrace  drains of a second binary interleaved with the first's (before/after)
set -euo pipefail
shopt -s inherit_errexit  # a failing command inside $(...) stops the run too
BIN=$(realpath "${1:-build/bin/roomtrace}")
BIN_A=$BIN
BIN_B=${BIN_B:+$(realpath "$BIN_B")}
ACCT="$(dirname "$(realpath "$0")")/cpu_account.py"
N=${2:-40}
REPS=${3:-3}
THREADS=${THREADS:-1 0}
SECTIONS=${SECTIONS:-drain reads failover}
want() { case " $SECTIONS " in *" $1 "*) return 0;; esac; return 1; }
PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
T=$(mktemp -d)
AS=""
if [ "$(id -u)" -eq 0 ]; then AS="runuser -u nobody --"; chown nobody "$T"; fi
# Kills the daemons started under a folder; a daemon already dead (killed by a trial) is
# no error.
killall_in() {
  local f
  for f in "$1"/*.daemon-pid; do
    [ -f "$f" ] || continue
    kill -9 "$(cat "$f")" 2> /dev/null || true
    rm -f "$f"
  done
  return 0
}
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
load() { cut -d' ' -f1 /proc/loadavg; }
median() { python3 -c "import statistics,sys; print(round(statistics.median(float(x) for x in sys.argv[1:]), 2))" "$@"; }

"$BIN" synth --preset office --seed 31 --step 0.4 --cell 0.1 -o "$T/scene" > /dev/null 2>&1
ORIGIN=$(python3 -c "import json; print(json.load(open('$T/scene/scans.json'))['scans'][0]['origin'])")

# start DB ROOT TAG LEASE [JOB_THREADS] -> URL of the new daemon
start() {
  mkdir -p "$2"
  echo "{\"workers\": 1, \"job_threads\": ${5:-0}, \"store\": \"postgresql://roomtrace@127.0.0.1:$PORT/$1\", \"lease_s\": $4}" > "$2/$3.json"
  "$BIN" serve --config "$2/$3.json" --listen 127.0.0.1:0 --data "$2/d" > /dev/null 2> "$2/$3.log" &
  echo $! > "$2/$3.daemon-pid"
  for _ in $(seq 600); do grep -q "listening on" "$2/$3.log" && break; sleep 0.05; done
  grep -o "http://127.0.0.1:[0-9]*" "$2/$3.log" | head -1
}
upload() { curl -sf -X POST -H 'Content-Type: application/octet-stream' --data-binary @"$T/scene/scan_000.ply" "$1/v1/uploads" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])"; }
job() { curl -sf -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$2\",\"origin\":$ORIGIN}]}" "$1/v1/jobs" | python3 -c "import json,sys; print(json.load(sys.stdin)['id'])"; }
now() { date +%s.%N; }
# A sleep without a process (read times out on a pipe that never speaks): the drain's poll
# would otherwise fork a sleep 10 times a second, CPU booked to the benchmark.
exec {NAP}<> <(:)
nap() { read -r -t "$1" -u "$NAP" _ || true; }

# drain DAEMONS JOB_THREADS SEQ: N jobs queued while the daemons are up (database qSEQ);
# prints the seconds until all are successful, and writes to $T/cpu.SEQ what the drain cost
# in CPU-seconds (cpu_account.py: the daemons, their job processes, PostgreSQL, this script).
drain() {
  local db="q$3" root="$T/drain$3" urls=()
  psql postgres "CREATE DATABASE $db"
  for k in $(seq "$1"); do urls+=("$(start "$db" "$root" "d$k" 30 "$2")"); done
  local up; up=$(upload "${urls[0]}")
  local dpids; dpids=$(cat "$root"/*.daemon-pid | paste -sd,)
  local groups=("daemons=$dpids" "postgres=$(head -1 "$T/pg/postmaster.pid")" "bench=$$")
  # One psql session polls the queue: a psql per look would fork a backend each time, CPU
  # that would be booked to PostgreSQL against the jobs.
  coproc POLL { "$PGBIN/psql" -X -q -t -A "postgresql://roomtrace@127.0.0.1:$PORT/$db"; }
  python3 "$ACCT" snap "${groups[@]}" > "$root/cpu0.json"
  local t0; t0=$(now)
  for i in $(seq "$N"); do
    curl -sf -o /dev/null -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$up\",\"origin\":$ORIGIN}]}" "${urls[$((i % $1))]}/v1/jobs"
  done
  local line
  while :; do
    echo "SELECT COUNT(*) FILTER (WHERE status = 'successful'), COUNT(*) FILTER (WHERE status IN ('failed', 'dismissed')) FROM jobs;" >&"${POLL[1]}"
    read -r line <&"${POLL[0]}"
    [ "${line%|*}" = "$N" ] && break
    [ "${line#*|}" = "0" ] || { echo "drain: a job failed" >&2; exit 1; }
    nap 0.1
  done
  local t1; t1=$(now)
  python3 "$ACCT" snap "${groups[@]}" > "$root/cpu1.json"
  exec {POLL[1]}>&-
  wait "$POLL_PID" 2> /dev/null || true
  python3 "$ACCT" diff "$root/cpu0.json" "$root/cpu1.json" "$N" > "$T/cpu.$3"
  python3 -c "print(round($t1 - $t0, 2))"
  killall_in "$root"
}
# cpu_line SEQ: the drain's account in one line
cpu_line() {
  python3 - "$T/cpu.$1" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
print(f"cpu-s: daemons {c['daemons']:.2f}, jobs {c['jobs']:.2f}, postgres {c['postgres']:.2f}, bench {c['bench']:.2f} = {c['ours']:.2f} "
      f"({c['per_job']:.3f}/job, job processes {c['job_per_job']:.3f}/job, daemons+postgres {c['side_per_job']:.3f}/job); "
      f"{c['cores']:.2f} busy cores of ours, machine {c['machine_cores']:.2f}")
PY
}
# cpu_median FILE...: medians of the drains' accounts
cpu_median() {
  python3 - "$@" <<'PY'
import json, statistics, sys
cs = [json.load(open(p)) for p in sys.argv[1:]]
m = {k: statistics.median(c[k] for c in cs) for k in cs[0]}
print(f"    cpu-s (medians): daemons {m['daemons']:.2f}, jobs {m['jobs']:.2f}, postgres {m['postgres']:.2f}, bench {m['bench']:.2f}, ours {m['ours']:.2f}, "
      f"machine {m['machine']:.2f}; per job {m['per_job']:.3f} (job processes {m['job_per_job']:.3f}, daemons+postgres {m['side_per_job']:.3f}); "
      f"busy cores {m['cores']:.2f} (machine {m['machine_cores']:.2f})")
PY
}

if want drain; then
echo "== drain of $N small jobs (office seed 31, step 0.4), daemons x 1 worker, $(nproc) cores, median of $REPS"
dbn=0
for th in $THREADS; do
  declare -A t1s=() t2s=() c1s=() c2s=()
  for r in $(seq "$REPS"); do
    for which in A ${BIN_B:+B}; do
      [ "$which" = A ] && BIN=$BIN_A || BIN=$BIN_B
      dbn=$((dbn + 2))
      l0=$(load); a=$(drain 1 "$th" "$dbn"); l1=$(load); b=$(drain 2 "$th" "$((dbn + 1))"); l2=$(load)
      t1s[$which]+="$a " t2s[$which]+="$b " c1s[$which]+="$T/cpu.$dbn " c2s[$which]+="$T/cpu.$((dbn + 1)) "
      echo "  ${BIN_B:+$which: }job_threads $th run $r: 1 daemon $a s, 2 daemons $b s ($(python3 -c "print(f'{$a/$b:.2f}')")x); load $l0 / $l1 / $l2"
      echo "    1 daemon:  $(cpu_line "$dbn")"
      echo "    2 daemons: $(cpu_line "$((dbn + 1))")"
    done
  done
  for which in A ${BIN_B:+B}; do
    [ "$which" = A ] && BIN=$BIN_A || BIN=$BIN_B
    [ -n "$BIN_B" ] && echo "$which = $BIN"
    # shellcheck disable=SC2086  # the lists are space-separated on purpose
    T1=$(median ${t1s[$which]}) T2=$(median ${t2s[$which]})
    python3 -c "print(f'job_threads $th: 1 daemon: $T1 s ({$N/$T1:.2f} jobs/s); 2 daemons: $T2 s ({$N/$T2:.2f} jobs/s); speed-up {$T1/$T2:.2f}x (medians)')"
    # shellcheck disable=SC2086
    { echo "  1 daemon:"; cpu_median ${c1s[$which]}; echo "  2 daemons:"; cpu_median ${c2s[$which]}; }
  done
  unset t1s t2s c1s c2s
done

fi

if want reads; then
echo "== GET /v1/jobs/{id} from a daemon on PostgreSQL while both daemons run jobs (wrk -t2 -c32 -d10s), median of $REPS"
psql postgres "CREATE DATABASE reads"
A=$(start reads "$T/reads" a 30)
B=$(start reads "$T/reads" b 30)
UP=$(upload "$A")
J=$(job "$A" "$UP")
until curl -s "$A/v1/jobs/$J" | grep -q '"successful"'; do sleep 0.2; done
rps=() p99=()
for r in $(seq "$REPS"); do
  # Jobs queued faster than the two workers take them (curl alone, ~10 ms each), more
  # than the 10 s of wrk need (~1-2 s a job per worker).
  for _ in $(seq 40); do
    curl -sf -o /dev/null -X POST -H 'Content-Type: application/json' -d "{\"scans\":[{\"upload\":\"$UP\",\"origin\":$ORIGIN}]}" "$B/v1/jobs"
  done
  out=$(wrk -t2 -c32 -d10s --latency "$A/v1/jobs/$J")
  q=$(echo "$out" | awk '/Requests\/sec/ {print $2}')
  p=$(echo "$out" | awk '$1 == "99%" {v=$2; if (v ~ /us$/) {sub(/us/, "", v); v/=1000} else if (v ~ /ms$/) {sub(/ms/, "", v)} else if (v ~ /s$/) {sub(/s/, "", v); v*=1000}; print v}')
  left=$(psql reads "SELECT COUNT(*) FROM jobs WHERE status IN ('accepted', 'running')")
  echo "  run $r: $q req/s, p99 $p ms; jobs still queued or running at the end: $left; load $(load)"
  rps+=("$q") p99+=("$p")
done
echo "status reads: $(median "${rps[@]}") req/s, p99 $(median "${p99[@]}") ms (medians)"
killall_in "$T/reads"
fi

if want failover; then
echo "== failover: a daemon killed (-9) mid-job, lease_s 5; seconds until another daemon runs it, $REPS trials"
psql postgres "CREATE DATABASE fo"
fos=()
trial=0
while [ "${#fos[@]}" -lt "$REPS" ] && [ "$trial" -lt $((REPS * 3)) ]; do
  trial=$((trial + 1))
  root="$T/fo$trial"
  A=$(start fo "$root" a 5); PA=$(cat "$root/a.daemon-pid")
  B=$(start fo "$root" b 5)
  UP=$(upload "$A")
  NODE_A=$(grep -o "node [^,]*" "$root/a.log" | cut -d' ' -f2)
  J=$(job "$A" "$UP")
  until [ "$(psql fo "SELECT COALESCE(lease_owner, '') FROM jobs WHERE id = '$J'")" != "" ]; do sleep 0.02; done
  OWNER=$(psql fo "SELECT lease_owner FROM jobs WHERE id = '$J'")
  if [ "$OWNER" != "$NODE_A" ]; then echo "  trial $trial: the other daemon took it first; skipped"; killall_in "$root"; continue; fi
  kill -9 "$PA"; t0=$(now)
  until [ "$(psql fo "SELECT COALESCE(lease_owner, '') FROM jobs WHERE id = '$J'")" != "$NODE_A" ] && \
        [ "$(psql fo "SELECT status FROM jobs WHERE id = '$J'")" != "accepted" ]; do sleep 0.02; done
  s=$(python3 -c "print(round($(now) - $t0, 2))")
  echo "  trial $trial: running elsewhere after $s s; load $(load)"
  fos+=("$s")
  killall_in "$root"
done
echo "failover: $(median "${fos[@]}") s (median of ${#fos[@]}; lease 5 s, target <= 10 s)"
fi
