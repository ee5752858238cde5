#!/usr/bin/env bash
# Builds the libFuzzer targets with clang and runs each for a bounded time (default 20 s).
#   bash tests/fuzz/run.sh [seconds]
set -euo pipefail
cd "$(dirname "$0")/../.."
secs=${1:-20}
if ! command -v clang++ >/dev/null; then echo "fuzz: clang++ not found, skipped"; exit 0; fi
CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROOMTRACE_FUZZ=ON \
  -DROOMTRACE_TESTS=OFF -DROOMTRACE_BENCH=OFF >/dev/null
cmake --build build-fuzz --target fuzz_ply fuzz_pcd fuzz_manifest fuzz_text fuzz_las fuzz_e57
corpus=build-fuzz/corpus
rm -f build-fuzz/crash-* build-fuzz/leak-* build-fuzz/timeout-* build-fuzz/oom-*
for t in ply pcd manifest text las e57; do
  mkdir -p "$corpus/$t"
  case $t in
    ply) cp tests/data/invalid/*.ply data/sample/tiny_room.ply "$corpus/$t/" ;;
    pcd) cp tests/data/invalid/*.pcd "$corpus/$t/" ;;
    manifest) cp tests/data/invalid/manifest_*.json data/sample/scans.json "$corpus/$t/" ;;
    text) cp tests/data/invalid/*.xyz tests/data/invalid/*.pts "$corpus/$t/" ;;
    las) cp tests/data/invalid/*.las "$corpus/$t/" ;;
    e57) cp tests/data/invalid/*.e57 tests/data/e57/*.e57 "$corpus/$t/" ;;
  esac
  echo "fuzz_$t: ${secs}s"
  build-fuzz/bin/fuzz_$t -max_total_time="$secs" -artifact_prefix=build-fuzz/ -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    "$corpus/$t" 2>&1 | grep -E "stat::number_of_executed_units|ERROR|SUMMARY" || true
  if ls build-fuzz/crash-* build-fuzz/leak-* build-fuzz/timeout-* build-fuzz/oom-* >/dev/null 2>&1; then
    echo "fuzz_$t found a failing input:"; ls build-fuzz/crash-* build-fuzz/leak-* build-fuzz/timeout-* build-fuzz/oom-* 2>/dev/null; exit 1
  fi
done
echo "fuzz: all targets ran ${secs}s without a finding"
