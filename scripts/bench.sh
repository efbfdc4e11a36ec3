#!/usr/bin/env bash
# Runs the benchmarks behind docs/performance.md on a built tree and writes
# each run's JSON summary as one line of $out/results.jsonl (default
# out/bench/), plus the kernel and feature benchmarks' Google Benchmark JSON. Run it on
# an otherwise idle machine; figures from a loaded one are not comparable.
#
#   scripts/bench.sh            # everything (about 9 minutes on 2 cores)
#   scripts/bench.sh model      # only the model benchmarks
#   scripts/bench.sh sessions   # only the engine and end-to-end runs
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/local_server.sh
source "$root/scripts/local_server.sh"
bin="${PERSONA_BUILD_DIR:-$root/build}/bin"
out="${PERSONA_BENCH_OUT:-$root/out/bench}"
what="${1:-all}"
# libgomp reads this once at load; without it idle OpenMP threads spin.
export OMP_WAIT_POLICY=PASSIVE

mkdir -p "$out"
results="$out/results.jsonl"
[[ "$what" == all ]] && : >"$results"

bench() {
  echo "bench: persona-bench $*" >&2
  "$bin/persona-bench" "$@" --json 2>>"$out/bench.log" | tail -n 1 >>"$results"
}

if [[ "$what" == all || "$what" == model ]]; then
  # Small config: one core (the issue's 30x target), batched, two cores.
  bench --config=small --threads=1 --blas_threads=1 --windows=9
  bench --config=small --threads=1 --blas_threads=1 --batch=8 --windows=5
  bench --config=small --threads=2 --blas_threads=1 --batch=16 --windows=5
  # A live-profile window (31 locked tokens, one step), alone and 8 at once.
  bench --config=small --threads=2 --blas_threads=1 --windows=20 --locked_tokens=31 --steps=1
  bench --config=small --threads=2 --blas_threads=1 --windows=10 --locked_tokens=31 --steps=1 --batch=8
  # Paper config on both cores, fp32 and bf16, first window and a
  # window with the 8-token locked prefix.
  bench --config=paper --threads=2 --blas_threads=1 --windows=5
  bench --config=paper --threads=2 --blas_threads=1 --windows=5 --locked_tokens=8
  bench --config=paper --threads=2 --blas_threads=1 --windows=5 --precision=bf16
  bench --config=paper --threads=2 --blas_threads=1 --windows=5 --precision=bf16 --locked_tokens=8
  echo "bench: persona_model_kernels_bench" >&2
  "$bin/persona_model_kernels_bench" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
    --benchmark_format=json >"$out/kernels.json" 2>>"$out/bench.log"
  echo "bench: persona_data_bench" >&2
  "$bin/persona_data_bench" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
    --benchmark_format=json >"$out/features.json" 2>>"$out/bench.log"
fi

if [[ "$what" == all || "$what" == sessions ]]; then
  # Concurrent real-time-paced sessions through the engine (small config).
  bench --sessions=48 --sweep --profile=quality --config=small --threads=2 --blas_threads=1 --seconds=20
  bench --sessions=16 --sweep --profile=low_latency --config=small --threads=2 --blas_threads=1 --seconds=20
  # The live profile as meeting clients send: 20 ms chunks.
  bench --sessions=16 --sweep --profile=live --config=small --threads=2 --blas_threads=1 --seconds=20 --chunk_ms=20
  bench --sessions=1 --profile=quality --config=small --threads=2 --blas_threads=1 --seconds=20

  # End to end: the server on its default model, the client streaming the
  # sample utterance at real-time pace, once per profile.
  log="$out/server.log"
  start_local_server "$bin" "$log"
  for profile in quality low_latency live; do
    chunk_ms=100
    [[ "$profile" == live ]] && chunk_ms=20
    echo "bench: persona-client stream --profile=$profile --chunk_ms=$chunk_ms" >&2
    "$bin/persona-client" stream --server="127.0.0.1:$port" --audio="$root/models/samples/sample_utterance.flac" \
      --out="$out/stream_$profile.npz" --profile="$profile" --chunk_ms="$chunk_ms" --json 2>>"$out/bench.log" |
      tail -n 1 | sed "s/^{/{\"bench\":\"client_stream\",\"profile\":\"$profile\",/" >>"$results"
  done
  stop_local_server
fi

echo "bench: results in $results" >&2
