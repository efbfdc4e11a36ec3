#!/usr/bin/env bash
# The device check (issue 18): on a machine with an NVIDIA GPU, builds the
# model tests and persona-bench against a CUDA libtorch, runs the model
# tests on the GPU, the paper preset's window benchmark in fp32 and bf16
# (one window and a batch), and a sessions sweep of the paper preset in
# bf16, and writes everything to one JSON file. Each step has its own time
# limit and the whole check stops at 10 minutes (--budget_s); steps left out
# by the budget are recorded as such.
#
#   scripts/gpu_check.sh                        # cuda:0
#   scripts/gpu_check.sh --device=cuda:1 --out=out/gpu_check.json
#   scripts/gpu_check.sh --device=cpu --build_dir=build --sessions=2 \
#     --windows=1 --batch=2                     # the same steps on CPU, small
#                                               # (checks the script itself)
#
# libtorch: $LIBTORCH_DIR, an unpacked official CUDA libtorch of the cxx11
# ABI ("cxx11-abi-shared-with-deps", the CUDA image's; pip wheels before
# 2.7 use the old ABI and do not link with Debian's abseil and gRPC), else
# find_package's default (Debian's CPU-only one, which the model tests then
# reject for cuda devices with a clear error). The build packages of
# scripts/packages/build.txt must be installed.
set -uo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
device=cuda:0
build_dir="$root/build-gpu"
out="$root/out/gpu_check.json"
sessions=64
windows=5
batch=16
budget_s=600
for arg in "$@"; do
  case "$arg" in
    --device=*) device="${arg#*=}" ;;
    --build_dir=*) build_dir="${arg#*=}" ;;
    --out=*) out="${arg#*=}" ;;
    --sessions=*) sessions="${arg#*=}" ;;
    --windows=*) windows="${arg#*=}" ;;
    --batch=*) batch="${arg#*=}" ;;
    --budget_s=*) budget_s="${arg#*=}" ;;
    *) echo "gpu_check: unknown argument $arg" >&2; exit 2 ;;
  esac
done

start=$(date +%s)
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
steps="$work/steps.jsonl"
: >"$steps"
failed=0

left_s() { echo $(( budget_s - ($(date +%s) - start) )); }

# record NAME STATUS SECONDS [JSON_FILE]: one line of $steps.
record() {
  /usr/bin/python3 - "$1" "$2" "$3" "${4:-}" >>"$steps" <<'EOF'
import json, sys
name, status, seconds, result = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
line = {"step": name, "status": status, "seconds": seconds}
if result:
    try:
        with open(result) as f:
            text = f.read().strip()
        try:  # A JSON document, or JSON as the output's last line.
            line["result"] = json.loads(text)
        except ValueError:
            line["result"] = json.loads(text.splitlines()[-1]) if text else None
    except (OSError, ValueError) as e:
        line["result_error"] = str(e)
print(json.dumps(line))
EOF
}

# step NAME LIMIT_S COMMAND...: runs COMMAND within min(LIMIT_S, budget
# left), its stdout to $work/NAME.out, and records the outcome with the
# JSON of $STEP_RESULT (default: that stdout).
step() {
  local name="$1" limit="$2"
  shift 2
  local left
  left=$(left_s)
  if (( left < 10 )); then
    echo "gpu_check: $name skipped, the ${budget_s} s budget is spent" >&2
    record "$name" skipped_budget 0
    failed=1
    return 1
  fi
  (( limit > left )) && limit=$left
  echo "gpu_check: $name (at most ${limit} s)" >&2
  local t0 rc ms seconds result="${STEP_RESULT:-$work/$name.out}"
  t0=$(date +%s%N)
  timeout "$limit" "$@" >"$work/$name.out" 2>"$work/$name.err"
  rc=$?
  ms=$(( ($(date +%s%N) - t0) / 1000000 ))
  seconds="$(( ms / 1000 )).$(printf %03d $(( ms % 1000 )))"
  if (( rc == 0 )); then
    record "$name" ok "$seconds" "$result"
  else
    local status=failed
    (( rc == 124 )) && status=timed_out
    echo "gpu_check: $name $status (exit $rc); last lines:" >&2
    tail -n 5 "$work/$name.err" >&2
    record "$name" "$status" "$seconds" "$result"
    failed=1
  fi
  return $rc
}

# The machine.
gpu_json='null'
have_device=1
if [[ "$device" == cuda* ]]; then
  if command -v nvidia-smi >/dev/null; then
    gpu_json="$(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader |
      /usr/bin/python3 -c 'import json,sys; print(json.dumps([l.strip() for l in sys.stdin if l.strip()]))')"
  else
    echo "gpu_check: --device=$device but nvidia-smi is missing: no NVIDIA driver here" >&2
    record nvidia_smi missing 0
    have_device=0
    failed=1
  fi
fi

# The libtorch to build against.
cmake_args=()
torch_source="find_package default"
if [[ -n "${LIBTORCH_DIR:-}" ]]; then
  cmake_args+=("-DCMAKE_PREFIX_PATH=$LIBTORCH_DIR")
  torch_source="LIBTORCH_DIR=$LIBTORCH_DIR"
elif [[ "$device" == cuda* ]]; then
  echo "gpu_check: LIBTORCH_DIR is not set: building against find_package's libtorch (Debian's is CPU-only)" >&2
fi

# 1. Build what the check runs (ccache makes a rerun quick). The old
#    binaries go first, so a failed build never leaves them to be measured.
built=0
if (( have_device )); then
  bin="$build_dir/bin"
  rm -f "$bin/persona-bench" "$bin/model_tests"
  if PERSONA_BUILD_DIR="$build_dir" PERSONA_BUILD_TARGETS="model_tests persona-bench" \
       step build 420 "$root/scripts/build.sh" "${cmake_args[@]}"; then
    built=1
  else
    echo "gpu_check: the build failed; nothing else can run" >&2
  fi
fi

if (( built )); then
  export OMP_WAIT_POLICY=PASSIVE
  # 2. The model tests whose models follow PERSONA_TEST_DEVICE (the model
  #    API, batching, style encoding, bf16 against fp32 on the shipped model).
  PERSONA_TEST_DEVICE="$device" STEP_RESULT="$work/model_tests.json" step model_tests 120 \
    "$bin/model_tests" --gtest_filter='GestureModelTest.*:*BatchedGenerationTest.*:PrecisionTest.*' \
    --gtest_output="json:$work/model_tests.json"
  # 3. The paper preset's window, fp32 and bf16, alone and in a batch.
  for precision in fp32 bf16; do
    for windows_per_call in 1 "$batch"; do
      step "paper_${precision}_batch${windows_per_call}" 90 "$bin/persona-bench" --config=paper \
        --device="$device" --blas_threads=1 --precision="$precision" --batch="$windows_per_call" \
        --windows="$windows" --json
    done
  done
  # 4. Concurrent real-time quality streams of the paper preset in bf16:
  #    1, 2, 4, ... up to --sessions, 10 s of paced audio each (the sweep
  #    prints its JSON at the end: the limit leaves room for 7 counts).
  step sessions_sweep 300 "$bin/persona-bench" --sessions="$sessions" --sweep --config=paper \
    --device="$device" --blas_threads=1 --precision=bf16 --profile=quality --seconds=10 --json
fi

mkdir -p "$(dirname "$out")"
/usr/bin/python3 - "$steps" "$out" "$device" "$torch_source" "$gpu_json" "$(( $(date +%s) - start ))" \
  "$(git -C "$root" rev-parse HEAD 2>/dev/null || echo unknown)" <<'EOF'
import json, sys
steps_path, out, device, torch_source, gpu, seconds, commit = sys.argv[1:8]
steps = [json.loads(line) for line in open(steps_path) if line.strip()]
summary = {"check": "gpu_check", "device": device, "gpu": json.loads(gpu), "libtorch": torch_source,
           "commit": commit, "seconds": int(seconds), "all_ok": all(s["status"] == "ok" for s in steps),
           "steps": steps}
with open(out, "w") as f:
    json.dump(summary, f, indent=1)
print(json.dumps({k: summary[k] for k in ("device", "all_ok", "seconds")}))
EOF
echo "gpu_check: wrote $out" >&2
exit $failed
