#!/usr/bin/env bash
# Chooses the default model's decoding settings without touching its test
# data: trains the default recipe on the first 60 % of each clip of the
# default data (six speakers; a validation model), then evaluates a grid of
# decoding settings on frames [60 %, 80 %) of each clip. The shipped model
# trains on the first 80 % and is tested on the last 20 %, which no step
# here reads.
#
#   scripts/tune_decoding.sh                 # train the validation model (~27 min), sweep (~4 min)
#   scripts/tune_decoding.sh --skip_training # sweep again over the trained validation model
#
# Writes $run_dir/decoding_sweep.md (a table sorted by FGD) and prints it.
# The rule for recipe_decoding in default_model_common.sh: the lowest FGD;
# settings within one standard error of it are ties, broken by BC; the
# paper's settings win a tie (docs/training.md, "Decoding").
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/default_model_common.sh
source "$root/scripts/default_model_common.sh"
run_dir="${PERSONA_VALIDATION_RUN_DIR:-$build_dir/validation_model_run}"
runs="${PERSONA_TUNE_RUNS:-10}"
train_fraction=0.6
held_out_end=0.8

train=1
case "${1:-}" in
  "") ;;
  --skip_training) train=0 ;;
  *) echo "usage: $0 [--skip_training]" >&2; exit 2 ;;
esac

default_model_prepare

if (( train )); then
  rm -rf "$run_dir"
  nice -n 10 "$build_dir/bin/persona-train" \
    --data="$data_dir" --train_fraction=$train_fraction --stats="$fixtures" \
    --name=persona-small-six-validation "${recipe_train_flags[@]}" \
    --threads="$threads" --out="$run_dir"
fi

# The grid: re-masking order (the paper's confidence order with r = 0.2, half
# random, fully random), guidance, temperature, steps.
remask_orders=("remask_random=0.2" "remask_random=0.5" "remask_random=1")
guidances=(4 6)
temperatures=(1 1.2)
step_counts=(18 10)

table="$run_dir/decoding_sweep.md"
{
  echo "Decoding sweep: validation model (first ${train_fraction} of the clip), held out [${train_fraction}, ${held_out_end}), ${runs} runs each."
  echo
  echo "| decoding | fgd | bc | l1div |"
  echo "|---|---|---|---|"
} > "$table"
rows=()
for order in "${remask_orders[@]}"; do
  for guidance in "${guidances[@]}"; do
    for temperature in "${temperatures[@]}"; do
      for steps in "${step_counts[@]}"; do
        decoding="$order,cmt_cfg_scale=$guidance,temperature=$temperature,steps=$steps"
        out="$run_dir/sweep/${decoding//[,=]/_}"
        nice -n 10 "$build_dir/bin/persona-eval" \
          --model="$run_dir/model" --data="$data_dir" \
          --train_fraction=$train_fraction --held_out_end=$held_out_end \
          --mean_vel="$fixtures/mean_vel_smplxflame_30.npy" --runs="$runs" --seed="$recipe_seed" \
          --threads="$threads" --decoding="$decoding" --out="$out" > /dev/null
        rows+=("$(awk -F, -v d="$decoding" '
          $1 == "generation" { v[$2] = sprintf("%.4g ± %.2g", $4, $5); m[$2] = $4 }
          END { printf "%012.4f| %s | %s | %s | %s |\n", m["fgd"], d, v["fgd"], v["bc"], v["l1div"] }' "$out/eval.csv")")
      done
    done
  done
done
printf '%s\n' "${rows[@]}" | sort | cut -d'|' -f2- | sed 's/^/|/' >> "$table"
cat "$table"
