#!/usr/bin/env bash
# Lip sync on speech the default model never heard: the TalkSHOW clips of
# four other speakers (../shared/fixtures/talkshow, 22.05 kHz stereo wav).
# Starts persona-server on the embedded default model, generates every clip
# with `persona-client generate`, and prints per clip the r of the generated
# jaw opening with the audio RMS per 30 fps frame beside the r of the
# speaker's own jaw (SMPL-X fitted to the video) with the same RMS: the
# jaw_rms_r of docs/training.md, computed here in numpy. A check for
# docs/training.md, not a test; needs Debian's /usr/bin/python3 (numpy).
#
#   scripts/check_unseen_speech.sh [OUT_DIR]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/local_server.sh
source "$root/scripts/local_server.sh"
bin="${PERSONA_BUILD_DIR:-$root/build}/bin"
fixtures="${PERSONA_FIXTURES_TALKSHOW:-$root/../shared/fixtures/talkshow}"
out="${1:-$root/out/unseen_speech}"
[[ -d "$fixtures" ]] || { echo "no TalkSHOW fixtures at $fixtures" >&2; exit 1; }
mkdir -p "$out/audio" "$out/generated"
for wav in "$fixtures"/*.wav; do ln -sf "$wav" "$out/audio/"; done

log="$out/server.log"
start_local_server "$bin" "$log"
"$bin/persona-client" generate --server="127.0.0.1:$port" --audio="$out/audio" --out="$out/generated" \
  --seed=1 >"$out/generate.log" 2>&1
stop_local_server

/usr/bin/python3 - "$fixtures" "$out/generated" <<'PY'
import glob, os, sys, wave
import numpy as np

fixtures, generated = sys.argv[1], sys.argv[2]

def frame_rms(path, frames):
    with wave.open(path) as w:
        rate, channels, width = w.getframerate(), w.getnchannels(), w.getsampwidth()
        data = np.frombuffer(w.readframes(w.getnframes()), dtype={2: np.int16, 4: np.int32}[width])
    audio = data.reshape(-1, channels).astype(np.float64).mean(axis=1) / float(2 ** (8 * width - 1))
    rms = np.zeros(frames)
    for t in range(frames):
        begin, end = int(round(t * rate / 30)), int(round((t + 1) * rate / 30))
        chunk = audio[begin:min(end, len(audio))]
        if len(chunk):
            rms[t] = np.sqrt(np.sum(chunk ** 2) / (end - begin))
    return rms

def r(a, b):
    n = min(len(a), len(b))
    return float(np.corrcoef(a[:n], b[:n])[0, 1])

rows = []
print("| clip | seconds | generated jaw vs RMS, r | the speaker's own jaw vs RMS, r |")
print("|---|---|---|---|")
for npz in sorted(glob.glob(os.path.join(fixtures, "*.npz"))):
    name = os.path.splitext(os.path.basename(npz))[0]
    out = os.path.join(generated, name + ".npz")
    if not os.path.exists(out):
        print(f"| {name} | missing output | | |")
        continue
    real_jaw = np.linalg.norm(np.load(npz)["jaw_pose"], axis=1)
    gen_jaw = np.linalg.norm(np.load(out)["poses"][:, 66:69], axis=1)
    rms = frame_rms(os.path.join(fixtures, name + ".wav"), len(gen_jaw))
    rows.append((len(gen_jaw), r(gen_jaw, rms), r(real_jaw, rms)))
    print(f"| {name} | {len(gen_jaw) / 30:.1f} | {rows[-1][1]:.2f} | {rows[-1][2]:.2f} |")
frames = np.array([x[0] for x in rows], dtype=float)
gen = np.array([x[1] for x in rows]); real = np.array([x[2] for x in rows])
print(f"| all (frame-weighted mean) | {frames.sum() / 30:.1f} | {np.sum(gen * frames) / frames.sum():.2f} | "
      f"{np.sum(real * frames) / frames.sum():.2f} |")
PY
