#!/usr/bin/env bash
# Installs the browser preview's npm packages (three.js, esbuild, and
# playwright-core for its headless-Chromium test) into web/node_modules,
# exactly as web/package-lock.json pins them (npm ci). Idempotent: skipped
# when node_modules was installed from the current lock file.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
web="$root/web"
installed="$web/node_modules/.package-lock.json"
if [ -f "$installed" ] && [ "$installed" -nt "$web/package-lock.json" ]; then
  echo "install_web_deps: web/node_modules is up to date"
  exit 0
fi
command -v npm >/dev/null || { echo "install_web_deps: npm is not installed (Node.js 18 or newer)" >&2; exit 1; }
cd "$web"
# No install scripts: esbuild's binary comes in its platform package.
npm ci --no-audit --no-fund --ignore-scripts
