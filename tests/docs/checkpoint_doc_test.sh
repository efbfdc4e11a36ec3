#!/usr/bin/env bash
# Fails when docs/checkpoint.md's tensor table no longer matches the code.
set -euo pipefail
describe="$1"
doc="$2"
expected="$(sed -n '/<!-- tensor-table-begin -->/,/<!-- tensor-table-end -->/p' "$doc" | sed '1d;$d')"
actual="$("$describe")"
if [ "$expected" != "$actual" ]; then
  echo "docs/checkpoint.md is out of date; regenerate the table with $describe" >&2
  diff <(echo "$expected") <(echo "$actual") | head -20 >&2
  exit 1
fi
