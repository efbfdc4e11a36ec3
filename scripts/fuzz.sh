#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/) with clang, ASan and UBSan in
# $PERSONA_FUZZ_BUILD_DIR (default build-fuzz/) and runs each for a bounded
# time from a generated seed corpus. Exits non-zero if any target finds a
# crash, leak, timeout or broken invariant; the input is kept under
# build-fuzz/fuzz-artifacts/. Only the fuzz targets and the data-layer
# libraries are built: no libtorch, no gRPC code.
#
#   scripts/fuzz.sh                          # 20 s per target
#   PERSONA_FUZZ_SECONDS=300 scripts/fuzz.sh # longer runs
#   PERSONA_BUILD_LOCK=/tmp/persona-build.lock scripts/fuzz.sh  # serialise the build step
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PERSONA_FUZZ_BUILD_DIR:-$root/build-fuzz}"
seconds="${PERSONA_FUZZ_SECONDS:-20}"
jobs="${PERSONA_JOBS:-$(nproc)}"
targets=(npz_fuzzer beat2_npz_fuzzer talkshow_npz_fuzzer bvh_fuzzer textgrid_fuzzer sem_file_fuzzer pcm_decoder_fuzzer)

export CCACHE_DIR="${CCACHE_DIR:-$root/.cache/ccache}"
lock=()
if [[ -n "${PERSONA_BUILD_LOCK:-}" ]]; then lock=(flock "$PERSONA_BUILD_LOCK"); fi

if [[ ! -f "$build_dir/build.ninja" ]]; then
  CC=clang CXX=clang++ "${lock[@]}" cmake -S "$root" -B "$build_dir" -G Ninja \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPERSONA_BUILD_FUZZERS=ON -DPERSONA_SANITIZE=address \
    -DPERSONA_WERROR=ON
fi
"${lock[@]}" cmake --build "$build_dir" --parallel "$jobs" --target persona_fuzzers

seeds="$build_dir/fuzz-seeds"
rm -rf "$seeds"
"$build_dir/bin/persona_fuzz_seeds" "$seeds"
mkdir -p "$build_dir/fuzz-artifacts"

failed=()
for target in "${targets[@]}"; do
  corpus="$build_dir/fuzz-corpus/$target"
  log="$build_dir/fuzz-artifacts/$target.log"
  mkdir -p "$corpus"
  echo "fuzz: $target for ${seconds}s"
  # The corpus directory grows across runs; the seeds are read-only input.
  if ! "$build_dir/bin/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 -artifact_prefix="$build_dir/fuzz-artifacts/$target-" \
      "$corpus" "$seeds/$target" >"$log" 2>&1; then
    failed+=("$target")
    tail -n 40 "$log" >&2
  else
    grep -E '^stat::number_of_executed_units|^#[0-9]+.*DONE' "$log" | tail -n 2 || true
  fi
done

if ((${#failed[@]})); then
  echo "fuzz: FAILED: ${failed[*]} (inputs and logs in $build_dir/fuzz-artifacts/)" >&2
  exit 1
fi
echo "fuzz: all ${#targets[@]} targets ran ${seconds}s without a finding"
