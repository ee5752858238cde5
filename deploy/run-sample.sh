#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds roomtrace and runs it on the bundled sample.
#   bash deploy/run-sample.sh      (as root, or with sudo available)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" -eq 0 ]; then bash deploy/install-deps.sh; else sudo bash deploy/install-deps.sh; fi
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "${JOBS:-$(nproc)}" --target roomtrace
build/bin/roomtrace info --manifest data/sample/scans.json
build/bin/roomtrace reconstruct --manifest data/sample/scans.json -o out/sample
echo "run-sample.sh: model and label images in out/sample (model.json, surfaces/*.png)"
