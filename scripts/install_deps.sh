#!/usr/bin/env bash
# Installs the Debian 12 packages listed in scripts/packages/<set>.txt.
# Idempotent: packages already installed are skipped, and apt is not touched
# when nothing is missing. Runs apt as root, or through sudo.
#
#   scripts/install_deps.sh build test   # what setup and CI use
#   scripts/install_deps.sh cuda-build   # the CUDA image's build stage
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
sets=("$@")
[ ${#sets[@]} -eq 0 ] && sets=(build test)

wanted=()
for set in "${sets[@]}"; do
  list="$here/packages/$set.txt"
  [ -f "$list" ] || { echo "install_deps: no package list $list" >&2; exit 2; }
  while read -r pkg; do
    pkg="${pkg%%#*}"; pkg="${pkg//[[:space:]]/}"
    [ -n "$pkg" ] && wanted+=("$pkg")
  done < "$list"
done

missing=()
for pkg in "${wanted[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#wanted[@]} packages present (${sets[*]})"
  exit 0
fi

as_root=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install_deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  as_root=(sudo)
fi
echo "install_deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" apt-get update -qq
"${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
