#!/usr/bin/env bash
# Builds a BEAT2-layout directory of every speaker in the fixtures, for
# training a model that knows several people's styles (issue: personalised
# gestures): BEAT2 scott (id 2, with TextGrids), the four TalkSHOW speakers
# (video fits: hands not captured) and the ZEGGS actress (BVH mocap: face not
# captured), imported with persona-import. Every clip is listed for training;
# persona-train's --train_fraction holds out each clip's tail.
#
#   scripts/prepare_multispeaker_data.sh OUT_DIR
#
# Speaker ids outside BEAT2's 1..30: chemistry 101, conan 102, oliver 103,
# seth 104, zeggs 105. Needs ../shared/fixtures (or $PERSONA_FIXTURES for
# its beat2/ folder) and build/bin/persona-import ($PERSONA_BUILD_DIR).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
beat2="${PERSONA_FIXTURES:-$root/../shared/fixtures/beat2}"
fixtures="$(dirname "$beat2")"
build_dir="${PERSONA_BUILD_DIR:-$root/build}"
out="${1:?usage: $0 OUT_DIR}"
import="$build_dir/bin/persona-import"
[[ -x "$import" ]] || { echo "no $import: build persona-import first" >&2; exit 1; }

rm -rf "$out"
mkdir -p "$out/smplxflame_30" "$out/wave16k" "$out/textgrid"
echo "id,type" > "$out/train_test_split.csv"
add() {  # add ID AUDIO: list a clip whose npz is in place
  cp "$2" "$out/wave16k/$1.wav"
  echo "$1,train" >> "$out/train_test_split.csv"
}

for clip in 2_scott_0_1_1 2_scott_0_2_2; do
  cp "$beat2/$clip.npz" "$out/smplxflame_30/$clip.npz"
  cp "$beat2/$clip.TextGrid" "$out/textgrid/$clip.TextGrid"
  add "$clip" "$beat2/$clip.wav"
done

declare -A speaker_ids=([chemistry]=101 [conan]=102 [oliver]=103 [seth]=104)
declare -A counts=()
for npz in "$fixtures"/talkshow/*.npz; do
  name="$(basename "$npz")"
  speaker="${name%%_*}"
  id="${speaker_ids[$speaker]:?unknown TalkSHOW speaker $speaker}"
  counts[$speaker]=$(( ${counts[$speaker]:-0} + 1 ))
  clip="${id}_${speaker}_0_${counts[$speaker]}_${counts[$speaker]}"
  "$import" --in="$npz" --out="$out/smplxflame_30/$clip.npz" > /dev/null
  add "$clip" "${npz%.npz}.wav"
done

for bvh in "$fixtures"/zeggs/*.bvh; do
  clip="105_zeggs_0_1_1"
  "$import" --in="$bvh" --out="$out/smplxflame_30/$clip.npz" > /dev/null
  add "$clip" "${bvh%.bvh}.wav"
done
echo "$out: $(($(wc -l < "$out/train_test_split.csv") - 1)) clips of 6 speakers"
