#!/usr/bin/env bash
# Stages the runtime image's files: the shipped executables (stripped) in
# STAGE/bin and every shared library they load in STAGE/lib, except glibc's,
# which the slim base image has. The Dockerfile's build stage runs this and
# its runtime stage copies STAGE to /opt/persona; tests/deploy's
# runtime_closure_test.py runs it and then the result alone with glibc.
#
#   scripts/stage_runtime.sh BIN_DIR STAGE_DIR
#
# Debian's libtorch_cpu is linked against its whole build environment
# (OpenCV, FFmpeg, ZeroMQ, LevelDB, LMDB, ...: optional caffe2 modules that
# are not part of it) but takes no symbol from most of those libraries; the
# staged copy has those DT_NEEDED entries removed (patchelf), which keeps
# OpenCV's Qt, GDAL and codec libraries out of the image: 1.45 GB with the
# packages, 265 MB staged (docs/operations.md, "Container image"). Only
# entries that provide none of libtorch_cpu's undefined symbols go, and
# runtime_closure_test.py loads every executable with LD_BIND_NOW=1.
#
# A libtorch outside the system's library directories (the official CUDA
# build in /opt/libtorch/lib) is staged whole: it loads cuDNN's sub-libraries,
# NVRTC and others with dlopen, which ldd cannot see.
set -euo pipefail

[[ $# -eq 2 ]] || { echo "usage: $0 BIN_DIR STAGE_DIR" >&2; exit 2; }
bin_dir="$1"
stage="$2"
executables=(persona-server persona-client persona-bench persona-train)
for tool in readelf nm ldd patchelf strip; do
  command -v "$tool" >/dev/null ||
    { echo "stage_runtime: $tool not found (scripts/install_deps.sh build)" >&2; exit 1; }
done

rm -rf "$stage"
mkdir -p "$stage/bin" "$stage/lib"
for name in "${executables[@]}"; do
  [[ -x "$bin_dir/$name" ]] || { echo "stage_runtime: $bin_dir/$name missing (scripts/build.sh)" >&2; exit 1; }
  strip --strip-unneeded -o "$stage/bin/$name" "$bin_dir/$name"
done

# glibc's libraries come from the base image (same Debian release).
is_glibc() {
  case "$1" in
    ld-linux-*.so.* | libc.so.* | libm.so.* | libmvec.so.* | libpthread.so.* | libdl.so.* | librt.so.* | \
      libresolv.so.* | libutil.so.* | libanl.so.*) return 0 ;;
  esac
  return 1
}
# Libraries the NVIDIA container toolkit mounts from the host driver.
is_host_driver() { [[ "$1" == libcuda.so.* || "$1" == libnvidia-*.so.* ]]; }

# "soname path" for every library the staged executables load, staged
# copies first.
closure() {
  LD_LIBRARY_PATH="$stage/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ldd "$stage"/bin/* |
    awk '$2 == "=>" { print $1, $3 }' | sort -u
}

defined_symbols() { nm -D --defined-only "$1" | awk 'NF >= 3 { sub(/@.*/, "", $3); print $3 }' | sort -u; }
undefined_symbols() { nm -D --undefined-only "$1" | awk '{ sub(/@.*/, "", $2); print $2 }' | sort -u; }

# libtorch_cpu first, without the entries it takes nothing from.
unpatched="$(closure)"
while read -r soname path; do
  [[ "$soname" == libtorch_cpu.so* ]] || continue
  cp -L "$path" "$stage/lib/$soname"
  undefined="$(mktemp)"
  undefined_symbols "$path" >"$undefined"
  unused=()
  while read -r needed; do
    is_glibc "$needed" && continue
    provider="$(awk -v n="$needed" '$1 == n { print $2; exit }' <<<"$unpatched")"
    [[ -n "$provider" && "$provider" != "not" ]] || continue
    # Fail closed: an entry goes only when its symbols could be read.
    defined="$(defined_symbols "$provider")" || { echo "stage_runtime: cannot read $provider" >&2; exit 1; }
    [[ -n "$defined" ]] || continue
    if [[ -z "$(comm -12 <(printf '%s\n' "$defined") "$undefined" | head -n 1)" ]]; then
      unused+=(--remove-needed "$needed")
    fi
  done < <(readelf -d "$path" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
  rm -f "$undefined"
  if [[ ${#unused[@]} -gt 0 ]]; then
    patchelf "${unused[@]}" "$stage/lib/$soname"
    echo "stage_runtime: $soname: removed $((${#unused[@]} / 2)) unused DT_NEEDED entries" >&2
  fi
done <<<"$unpatched"

torch_dir="$(awk '$1 ~ /^libtorch_cpu\.so/ { print $2; exit }' <<<"$unpatched")"
torch_dir="$(dirname "$(realpath "${torch_dir:-/}")")"
case "$torch_dir" in
  /lib | /lib/* | /usr/lib | /usr/lib/*) ;;
  *)
    for file in "$torch_dir"/*.so*; do
      [[ -f "$file" && ! -e "$stage/lib/$(basename "$file")" ]] && cp -L "$file" "$stage/lib/"
    done
    ;;
esac

missing=()
while read -r soname path; do
  is_glibc "$soname" && continue
  if [[ "$path" == "not" ]]; then
    is_host_driver "$soname" || missing+=("$soname")
    continue
  fi
  [[ -e "$stage/lib/$soname" ]] || cp -L "$path" "$stage/lib/$soname"
done < <(closure)
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "stage_runtime: libraries not found: ${missing[*]}" >&2
  exit 1
fi
# Every library now resolves inside the stage (a second pass would add any
# that only the staged copies revealed).
while read -r soname path; do
  is_glibc "$soname" || is_host_driver "$soname" || [[ "$path" == "$stage/lib/"* ]] ||
    { echo "stage_runtime: $soname resolves outside the stage ($path)" >&2; exit 1; }
done < <(closure)

echo "stage_runtime: $(ls "$stage/lib" | wc -l) libraries, $(du -sm "$stage" | cut -f1) MB in $stage" >&2
