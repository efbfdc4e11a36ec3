#!/usr/bin/env bash
# Compiles (syntax only) every translation unit that includes libtorch
# against a newer libtorch's headers than the build uses: Debian trixie's
# libtorch-dev (2.6), fetched as a Debian package with a private apt list
# and unpacked into $build_dir/libtorch-next (nothing is installed; the
# package is kept for later runs). The CUDA image builds against the
# official libtorch 2.x, so code that compiles only against Debian 12's 1.13
# breaks there; this catches it on a CPU-only machine.
#
#   scripts/check_libtorch_headers.sh     # after scripts/build.sh
#
# The units are those whose recorded dependencies (ninja -t deps) name a
# libtorch header; their flags come from compile_commands.json.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PERSONA_BUILD_DIR:-$root/build}"
jobs="${PERSONA_JOBS:-$(nproc)}"
suite="${PERSONA_LIBTORCH_NEXT_SUITE:-trixie}"
next="$build_dir/libtorch-next"
python=/usr/bin/python3

[[ -f "$build_dir/compile_commands.json" ]] || { echo "check_libtorch_headers.sh: build first (no compile_commands.json)" >&2; exit 1; }

if [[ ! -f "$next/usr/include/torch/csrc/api/include/torch/torch.h" ]]; then
  apt_dir="$next.apt"
  mkdir -p "$apt_dir/lists/partial" "$apt_dir/cache/archives/partial"
  echo "deb http://deb.debian.org/debian $suite main" > "$apt_dir/sources.list"
  apt_options=(-o "Dir::Etc::SourceList=$apt_dir/sources.list" -o Dir::Etc::SourceParts=/dev/null
               -o "Dir::State::Lists=$apt_dir/lists" -o "Dir::Cache=$apt_dir/cache")
  apt-get "${apt_options[@]}" -qq update
  (cd "$apt_dir" && rm -f libtorch-dev_*.deb && apt-get "${apt_options[@]}" -qq download libtorch-dev 2>/dev/null)
  rm -rf "$next"
  mkdir -p "$next"
  dpkg-deb -x "$apt_dir"/libtorch-dev_*.deb "$next"
fi
version="$(dpkg-deb -f "$next.apt"/libtorch-dev_*.deb Version 2>/dev/null || echo unknown)"

# One shell command per unit: its own flags, the newer headers first on the
# system include path, syntax only, warnings not errors (new deprecations
# are worth seeing, not failing on).
ninja -C "$build_dir" -t deps > "$build_dir/libtorch-next.deps"
commands="$("$python" - "$build_dir" "$next" <<'PY'
import json, os, shlex, sys
build, next_root = sys.argv[1], sys.argv[2]
# Objects whose dependencies include a libtorch header.
torch_objects, current = set(), None
for line in open(os.path.join(build, "libtorch-next.deps")):
    if not line.startswith(" "):
        current = line.split(":", 1)[0]
    elif current and "/torch/csrc/api/include/" in line:
        torch_objects.add(current)
api = os.path.join(next_root, "usr/include/torch/csrc/api/include")
inc = os.path.join(next_root, "usr/include")
for entry in json.load(open(os.path.join(build, "compile_commands.json"))):
    if not entry["file"].endswith(".cc"):
        continue
    args = shlex.split(entry["command"])
    if args[args.index("-o") + 1] not in torch_objects:
        continue
    keep, skip = [], False
    for i, a in enumerate(args):
        if skip:
            skip = False
            continue
        if a in ("-o", "-MF", "-MT"):
            skip = True
            continue
        if a in ("-c", "-MD", "-Werror") or a == entry["file"]:
            continue
        if a == "/usr/include/torch/csrc/api/include":
            a = api
        keep.append(a)
    keep[1:1] = ["-isystem", inc]
    cmd = " ".join(shlex.quote(a) for a in keep + ["-fsyntax-only", entry["file"]])
    print(f"cd {shlex.quote(entry['directory'])} && {cmd} || {{ echo 'FAILED: {entry['file']}' >&2; exit 1; }}")
PY
)"
count="$(grep -c . <<< "$commands" || true)"
echo "libtorch $version headers: syntax check of $count units" >&2
if ! tr '\n' '\0' <<< "$commands" | xargs -0 -P "$jobs" -I{} bash -c '{}' 2> "$build_dir/libtorch-next.log"; then
  grep -E "error|FAILED" "$build_dir/libtorch-next.log" | head -40 >&2
  echo "check_libtorch_headers.sh: some units do not compile against libtorch $version" >&2
  exit 1
fi
echo "libtorch $version headers: clean" >&2
