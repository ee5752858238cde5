#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds roomtrace, runs it on the bundled sample and
# on a generated office, and says where the artifacts are.
#   bash deploy/run-sample.sh      (as root, or with sudo available)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" -eq 0 ]; then bash deploy/install-deps.sh; else sudo bash deploy/install-deps.sh; fi
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "${JOBS:-$(nproc)}" --target roomtrace
build/bin/roomtrace info --manifest data/sample/scans.json
build/bin/roomtrace reconstruct --manifest data/sample/scans.json -o out/sample
# The full demo: a generated office (two windows, one with a mullion, and a door), scanned
# by the simulated scanner and reconstructed end to end.
build/bin/roomtrace synth --preset office --seed 203 -o out/office-scan
build/bin/roomtrace reconstruct --manifest out/office-scan/scans.json -o out/office
build/bin/roomtrace eval --truth out/office-scan/truth.json --model out/office/model.json --reconstructed out/office/reconstructed.ply > out/office/eval.json
echo "run-sample.sh: every artifact of the office is in $(pwd)/out/office:"
ls out/office
echo "(model.json, model.glb, model.obj + .mtl, model.ifc, reconstructed.ply, surfaces/*_labels.png and *_depth.png; eval.json scores it)"
