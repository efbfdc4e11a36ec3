#!/usr/bin/env bash
# Clang's thread-safety analysis (-Wthread-safety, as errors) over every
# source that takes an absl::Mutex: the engine, the server, the client, the
# audio front end's caches and the benchmark's session driver. The CI build
# is GCC, which ignores ABSL_GUARDED_BY; this compiles those objects with
# clang in $PERSONA_CLANG_BUILD_DIR (default build-clang/) and links
# nothing, so libtorch's sources are never compiled.
#
#   scripts/thread_safety.sh
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PERSONA_CLANG_BUILD_DIR:-$root/build-clang}"
jobs="${PERSONA_JOBS:-$(nproc)}"
export CCACHE_DIR="${CCACHE_DIR:-$root/.cache/ccache}"
lock=()
if [[ -n "${PERSONA_BUILD_LOCK:-}" ]]; then lock=(flock "$PERSONA_BUILD_LOCK"); fi

if [[ ! -f "$build_dir/build.ninja" ]]; then
  CC=clang CXX=clang++ "${lock[@]}" cmake -S "$root" -B "$build_dir" -G Ninja \
    -DCMAKE_BUILD_TYPE=Debug -DPERSONA_WERROR=ON > /dev/null
fi

# Every object whose source mentions a mutex, found afresh each run so new
# files are covered without editing this list.
mapfile -t sources < <(cd "$root" && grep -rlE 'absl::Mutex|ABSL_GUARDED_BY' --include='*.cc' core server client tools)
targets="$(ninja -C "$build_dir" -t targets all)"
objects=()
for source in "${sources[@]}"; do
  # core/engine/session.cc -> core/CMakeFiles/<target>.dir/engine/session.cc.o
  top="${source%%/*}" rest="${source#*/}"
  object="$(grep -m1 -oE "^$top/CMakeFiles/[^/:]+\.dir/${rest//./\\.}\.o" <<< "$targets" || true)"
  [[ -n "$object" ]] || { echo "thread_safety.sh: no object builds $source" >&2; exit 1; }
  objects+=("$object")
done
echo "thread-safety analysis over ${#objects[@]} sources" >&2
"${lock[@]}" ninja -C "$build_dir" -j "$jobs" "${objects[@]}"
echo "thread-safety analysis: clean" >&2
