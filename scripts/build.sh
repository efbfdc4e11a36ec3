#!/usr/bin/env bash
# Configures and builds PersonaGest Serve with CMake + Ninja (Release) into
# $PERSONA_BUILD_DIR (default build/). Extra arguments go to cmake, e.g.
#   scripts/build.sh -DPERSONA_SANITIZE=address
# PERSONA_BUILD_TARGETS (space-separated) builds only those targets.
# Uses ccache when installed; incremental and idempotent.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PERSONA_BUILD_DIR:-$root/build}"
jobs="${PERSONA_JOBS:-$(nproc)}"

export CCACHE_DIR="${CCACHE_DIR:-$root/.cache/ccache}"
export CCACHE_MAXSIZE="${CCACHE_MAXSIZE:-5G}"
# libtorch's many headers change nothing between builds; ccache's default
# checks would still be correct, these only skip needless work.
export CCACHE_SLOPPINESS="${CCACHE_SLOPPINESS:-include_file_mtime,include_file_ctime,time_macros}"

cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="${PERSONA_BUILD_TYPE:-Release}" "$@"
targets=()
for target in ${PERSONA_BUILD_TARGETS:-}; do targets+=(--target "$target"); done
cmake --build "$build_dir" --parallel "$jobs" "${targets[@]}"
