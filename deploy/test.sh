#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine and runs every test: the Release build, the same suite
# under AddressSanitizer + UBSan (Debug), and each libFuzzer target for a bounded time.
#   bash deploy/test.sh            (as root, or with sudo available)
# FUZZ_SECONDS=0 skips the fuzzers; JOBS sets the build parallelism (default: cores).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" -eq 0 ]; then bash deploy/install-deps.sh; else sudo bash deploy/install-deps.sh; fi
jobs=${JOBS:-$(nproc)}

cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$jobs"
# ROOMTRACE_PG_FULL: the 30-job multi-daemon kill test (about 40 s), in the Release suite only
(cd build && ROOMTRACE_PG_FULL=1 ctest --output-on-failure -j "$jobs")

cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=Debug -DROOMTRACE_BENCH=OFF
cmake --build build-asan -j "$jobs"
(cd build-asan && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest --output-on-failure -j "$jobs")

secs=${FUZZ_SECONDS:-10}
if [ "$secs" -gt 0 ]; then bash tests/fuzz/run.sh "$secs"; fi
