#!/usr/bin/env bash
# Installs everything roomtrace needs to build and test on Debian 12 (run as root).
# Idempotent: apt-get skips what is already there; the apt lists are refreshed at most daily.
set -euo pipefail

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps.sh: run as root (or via sudo)" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive

PKGS=(
  build-essential cmake ninja-build pkg-config ccache git ca-certificates curl
  clang libclang-rt-14-dev           # libFuzzer targets
  libeigen3-dev
  libcgal-dev libgmp-dev libmpfr-dev
  libboost-dev libboost-system-dev libboost-filesystem-dev   # 1.74: CGAL 5.5 on Debian 12 needs it
  libopencv-dev
  libpng-dev zlib1g-dev              # PNG images (pipeline/imageio: libpng, not OpenCV's codecs)
  nlohmann-json3-dev
  libassimp-dev
  libtinygltf-dev
  libsqlite3-dev
  libpq-dev                          # the PostgreSQL job store (libpq)
  postgresql-15                      # its integration tests start a private cluster (initdb, pg_ctl)
  libspdlog-dev libfmt-dev
  libcli11-dev
  libgtest-dev libgmock-dev
  libbenchmark-dev
  prometheus-cpp-dev
  libarchive-dev
  libpugixml-dev                     # E57 XML section
  liblzf-dev
  libssl-dev
  wrk                                # tests/bench/bench_server.sh
  python3-yaml                       # tests/deploy/test_deploy.py reads the compose and k8s files
  chromium                           # the dashboard's browser test (driven by playwright-core)
)

stamp=/var/lib/apt/periodic/roomtrace-update-stamp
if [ ! -f "$stamp" ] || [ -n "$(find "$stamp" -mmin +1440 2>/dev/null)" ]; then
  apt-get update -q
  mkdir -p "$(dirname "$stamp")" && touch "$stamp"
fi

missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
echo "install-deps.sh: all ${#PKGS[@]} packages present"

# npm packages, pinned by their package-lock.json: web/ holds three.js, which the build
# embeds into the daemon (the dashboard); tools/ the test tools (Khronos glTF validator,
# web-ifc, web-e57, playwright-core, @readme/openapi-parser). Node comes from the machine or Debian.
# The Dockerfile's runtime stage runs this script alone (/tmp/install-deps.sh): no source
# tree, no npm packages to install.
root="$(cd "$(dirname "$0")/.." && pwd)"
if [ ! -f "$root/web/package-lock.json" ] && [ ! -f "$root/tools/package-lock.json" ]; then
  echo "install-deps.sh: no web/ or tools/ beside $(dirname "$0"): no npm packages"
  exit 0
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  apt-get install -y -q --no-install-recommends nodejs npm
fi
for dir in "$root/web" "$root/tools"; do
  # npm ci again whenever the lock file is newer than what is installed.
  if [ ! -f "$dir/node_modules/.package-lock.json" ] || [ "$dir/package-lock.json" -nt "$dir/node_modules/.package-lock.json" ]; then
    npm ci --prefix "$dir" --no-audit --no-fund
  fi
done
echo "install-deps.sh: node $(node --version), npm packages in web/node_modules and tools/node_modules"
