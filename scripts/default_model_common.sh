# The default model's training recipe and setup, sourced by train_default_model.sh
# (the shipped model, trained on the first 80 % of each clip) and
# tune_decoding.sh (a validation model on the first 60 %, which chooses the
# decoding settings). docs/training.md, "The default model", explains each
# choice: the paper's losses, optimizer and learning rates except the
# CMT's, which at 2e-4 stays near the token unigram (9 % accuracy) in a
# CPU-sized run; the small preset's CMTs read their own speech encoder
# (model_config.h, cmt_speech).
# The sourcing script sets $root first.
# shellcheck shell=bash
fixtures="${PERSONA_FIXTURES:-$root/../shared/fixtures/beat2}"
build_dir="${PERSONA_BUILD_DIR:-$root/build}"
# One intra-op thread: on this shared 2-core machine it is as fast as two
# when the machine is idle and about 5x faster while others build (two
# threads' barriers stall whenever either core is taken). The thread count
# is part of what makes a run reproducible bit for bit.
threads="${PERSONA_TRAIN_THREADS:-1}"
lock="${PERSONA_BUILD_LOCK:-/tmp/persona-build.lock}"

recipe_seed=1
recipe_train_flags=(
  --preset=small --stage1_steps=1500 --stage2_steps=2000 --batch=32 --cmt_lr=1e-3 --seed=$recipe_seed
  --acceleration_weight=2 --contrastive_weight=0.1 --checkpoint_every=250
)

# Decoding settings of the shipped model over the preset's, chosen on the
# validation split (docs/training.md, "Decoding", "Smooth motion"):
# guidance 6 ties or beats the paper's 4; smoothing sigma 2 frames brings the
# generated motion's jitter and 3-8 Hz wrist power to the real capture's.
recipe_decoding="cmt_cfg_scale=6,smoothing_frames=2"

# The training data: every speaker in the fixtures (prepare_multispeaker_data.sh):
# BEAT2 scott's two clips with motion, audio and MFA TextGrids (the default
# speaker; 2_scott_0_2_2's motion is aligned with its audio at lag 0: its jaw
# follows the TextGrid's vowels at lag 0 in every 10 s stretch, as
# 2_scott_0_1_1's does; docs/training.md, "Data", Beat2AlignmentTest), the
# four TalkSHOW speakers (no hands) and the ZEGGS actress (no face).
recipe_default_clips=(2_scott_0_1_1 2_scott_0_2_2)

# Both scripts' setup: the fixture files ($fixtures) they need, persona-train,
# persona-eval and persona-import built in $build_dir through the build lock,
# and a BEAT2 directory of all six speakers ($data_dir; every clip listed for
# training, the tail of each held out). Works from the repository root with
# paths relative to it, so the model card's recorded command holds no
# machine's absolute paths.
default_model_prepare() {
  cd "$root"
  fixtures="$(realpath -m --relative-to=. "$fixtures")"
  build_dir="$(realpath -m --relative-to=. "$build_dir")"
  run_dir="$(realpath -m --relative-to=. "$run_dir")"
  data_dir="$build_dir/default_model_data"
  local file clip
  for file in "$fixtures/beatx_2_330_mean.npy" "$fixtures/mean_vel_smplxflame_30.npy"; do
    [[ -f "$file" ]] || { echo "missing fixture $file (set PERSONA_FIXTURES)" >&2; exit 1; }
  done
  for clip in "${recipe_default_clips[@]}"; do
    for file in "$fixtures/$clip.npz" "$fixtures/$clip.wav" "$fixtures/$clip.TextGrid"; do
      [[ -f "$file" ]] || { echo "missing fixture $file (set PERSONA_FIXTURES)" >&2; exit 1; }
    done
  done
  if [[ ! -f "$build_dir/build.ninja" ]]; then
    flock "$lock" cmake -S "$root" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release
  fi
  flock "$lock" cmake --build "$build_dir" --target persona-train persona-eval persona-import -j2
  PERSONA_FIXTURES="$fixtures" PERSONA_BUILD_DIR="$build_dir" \
    "$root/scripts/prepare_multispeaker_data.sh" "$data_dir" >&2
}
