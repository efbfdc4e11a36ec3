#!/usr/bin/env bash
# Reproduces models/default/: the `small` preset trained on every speaker in
# the fixtures (the first 80 % of each clip: BEAT2 scott's two clips with
# their TextGrids, the four TalkSHOW speakers, the ZEGGS actress), evaluated
# on their held-out last 20 % against the mean-pose and training-replay
# baselines (with the generated-style and disentanglement probes), and on
# 2_scott_0_1_1's tail alone (the figure earlier models reported)
# (docs/training.md).
#
#   scripts/train_default_model.sh                  # build, train, evaluate, install
#   scripts/train_default_model.sh --resume         # continue an interrupted run
#   scripts/train_default_model.sh --skip_training  # re-evaluate the finished run
#
# Seeded and deterministic for one build on a given machine and thread
# count (docs/training.md: not across builds). Builds go
# through the shared build lock; training runs at nice 10 so other builds
# keep their share of the CPU. Needs the fixtures (../shared/fixtures/beat2
# or $PERSONA_FIXTURES) only here: the exported model carries its
# normalisation statistics.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/default_model_common.sh
source "$root/scripts/default_model_common.sh"
run_dir="${PERSONA_DEFAULT_RUN_DIR:-$build_dir/default_model_run}"
out_dir="$root/models/default"

resume=()
train=1
case "${1:-}" in
  "") ;;
  --resume) resume=(--resume) ;;
  --skip_training) train=0 ;;
  *) echo "usage: $0 [--resume | --skip_training]" >&2; exit 2 ;;
esac

start=$(date +%s)
default_model_prepare

if (( train )); then
  if [[ ${#resume[@]} -eq 0 ]]; then
    rm -rf "$run_dir"
  fi
  nice -n 10 "$build_dir/bin/persona-train" \
    --data="$data_dir" --train_fraction=0.8 --stats="$fixtures" \
    --name=persona-small-six "${recipe_train_flags[@]}" --decoding="$recipe_decoding" \
    --threads="$threads" --out="$run_dir" "${resume[@]}"
fi

nice -n 10 "$build_dir/bin/persona-eval" \
  --model="$run_dir/model" --data="$data_dir" --train_fraction=0.8 \
  --mean_vel="$fixtures/mean_vel_smplxflame_30.npy" --runs=5 --seed=$recipe_seed --threads="$threads" \
  --train_log="$run_dir/train_log.csv" --out="$run_dir/eval" --update_model_card
# The 2_scott_0_1_1 tail alone, with that clip's training head as the
# baselines' data: the figures models before this recipe reported.
clip="$fixtures/2_scott_0_1_1"
nice -n 10 "$build_dir/bin/persona-eval" \
  --model="$run_dir/model" --motion="$clip.npz" --audio="$clip.wav" --textgrid="$clip.TextGrid" \
  --train_fraction=0.8 --mean_vel="$fixtures/mean_vel_smplxflame_30.npy" --runs=5 --seed=$recipe_seed \
  --threads="$threads" --out="$run_dir/eval_2_scott_0_1_1"

size=$(stat -c %s "$run_dir/model/model.safetensors")
if (( size > 16000000 )); then
  echo "model.safetensors is $size bytes, over the 16 MB budget" >&2
  exit 1
fi

mkdir -p "$out_dir/eval"
cp "$run_dir/model/config.json" "$run_dir/model/model.safetensors" "$run_dir/model/MODEL_CARD.md" "$out_dir/"
cp "$run_dir/run_config.json" "$run_dir/train_log.csv" "$out_dir/"
cp "$run_dir/eval/eval.md" "$run_dir/eval/eval.csv" "$run_dir/eval/eval.json" \
   "$run_dir/eval/part_errors.png" "$run_dir/eval/training_curves.png" "$run_dir"/eval/skeletons_*.png \
   "$out_dir/eval/"
mkdir -p "$out_dir/eval/2_scott_0_1_1"
cp "$run_dir/eval_2_scott_0_1_1/eval.md" "$run_dir/eval_2_scott_0_1_1/eval.json" "$out_dir/eval/2_scott_0_1_1/"
echo "models/default written in $(( $(date +%s) - start )) s (build, train, evaluate)" >&2
