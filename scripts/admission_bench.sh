#!/usr/bin/env bash
# Admission end to end: N `persona-client stream` processes against one
# persona-server on the default model, opened GAP seconds apart, each
# admitted or refused as it opens. Prints the prices the server measured at
# start, how many streams it admitted, and each admitted stream's lag p95
# (docs/performance.md, "Admission by measured capacity").
#
#   scripts/admission_bench.sh [--bin-dir DIR] [--streams N] [--gap S]
#       [--share X] [--profile P] [--audio FILE]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="$root/build/bin" streams=16 gap=0.05 share=0.65 profile=live
audio="$root/models/samples/sample_utterance.flac"
while [[ $# -gt 0 ]]; do
  case "$1" in
    --bin-dir) bin="$2" ;;
    --streams) streams="$2" ;;
    --gap) gap="$2" ;;
    --share) share="$2" ;;
    --profile) profile="$2" ;;
    --audio) audio="$2" ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift 2
done
source "$root/scripts/local_server.sh"
out="$(mktemp -d)"
export OMP_WAIT_POLICY=PASSIVE
start_local_server "$bin" "$out/server.log" --max_live_busy_share="$share" --max_sessions=128
sed -n 's/.*msg="live admission" //p' "$out/server.log"
pids=()
for s in $(seq 1 "$streams"); do
  "$bin/persona-client" stream --server="127.0.0.1:$port" --audio="$audio" --out="$out/s$s.npz" \
    --profile="$profile" --chunk_ms=20 --seed="$s" --json >"$out/s$s.json" 2>"$out/s$s.err" &
  pids+=($!)
  sleep "$gap"
done
for pid in "${pids[@]}"; do wait "$pid" || true; done
stop_local_server
/usr/bin/python3 - "$out" "$streams" <<'PY'
import json, pathlib, sys
out, n = pathlib.Path(sys.argv[1]), int(sys.argv[2])
p95 = sorted(json.loads((out / f"s{s}.json").read_text())["lag_p95_seconds"]
             for s in range(1, n + 1) if (out / f"s{s}.json").stat().st_size)
refusals = [e for s in range(1, n + 1) if "no capacity" in (e := (out / f"s{s}.err").read_text())]
print(f"started {n} admitted {len(p95)} refused {n - len(p95)} ({len(refusals)} for capacity)")
print("lag p95 s:", " ".join(f"{v:.3f}" for v in p95))
if refusals: print("refusal:", refusals[0].strip().splitlines()[-1])
PY
rm -rf "$out"
