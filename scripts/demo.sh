#!/usr/bin/env bash
# The README's run command: installs the packages, builds, starts
# persona-server on the embedded default model, streams the bundled sample
# utterance through persona-client at real-time pace, writes the result as a
# BEAT2 npz, stops the server, and writes the browser preview of it (a page
# playing the skeleton with the audio, and a PNG contact sheet).
#
#   scripts/demo.sh [OUT.npz] [extra persona-client flags, e.g. --profile=low_latency]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install_deps.sh" build
"$root/scripts/install_web_deps.sh"
"$root/scripts/build.sh"

bin="${PERSONA_BUILD_DIR:-$root/build}/bin"
out="${1:-$root/out/sample_utterance.npz}"
[ $# -gt 0 ] && shift
mkdir -p "$(dirname "$out")"
log="$(mktemp)"

# libgomp's spinning workers fight OpenBLAS' pool on small machines.
OMP_WAIT_POLICY=PASSIVE "$bin/persona-server" --port=0 --metrics_port=0 --listen_address=127.0.0.1 2>"$log" &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -f "$log"' EXIT

port=""
for _ in $(seq 1 600); do
  port="$(sed -n 's/.*grpc_port=\([0-9]*\).*/\1/p' "$log" | head -n 1)"
  [ -n "$port" ] && break
  if ! kill -0 "$server" 2>/dev/null; then cat "$log" >&2; exit 1; fi
  sleep 0.1
done
[ -n "$port" ] || { echo "persona-server did not start" >&2; cat "$log" >&2; exit 1; }
head -n 1 "$log" >&2

audio="$root/models/samples/sample_utterance.flac"
"$bin/persona-client" stream --server="127.0.0.1:$port" --audio="$audio" --out="$out" "$@"

kill -TERM "$server"
wait "$server"
trap - EXIT
rm -f "$log"
echo "wrote $out (BEAT2 npz: poses, expressions, trans, betas)"

preview="${out%.*}_preview"
# Prints the page to open and the contact sheet.
"$bin/persona-client" preview --motion="$out" --audio="$audio" --out="$preview"
