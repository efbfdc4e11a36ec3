#!/usr/bin/env bash
# The test command (README, .ci/run): installs the packages, builds with
# warnings as errors and runs the whole suite. Tests that need the real BEAT2
# fixtures read ../shared/fixtures/beat2 (or $PERSONA_FIXTURES) and skip with
# a message where they are absent.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install_deps.sh" build test
# The browser preview's npm packages: CI builds and tests the preview
# (PERSONA_WEB_PREVIEW=ON fails the build rather than leave it out).
"$root/scripts/install_web_deps.sh"
"$root/scripts/build.sh" -DPERSONA_WERROR=ON -DPERSONA_WEB_PREVIEW=ON "$@"

build_dir="${PERSONA_BUILD_DIR:-$root/build}"
cd "$build_dir"
ctest --output-on-failure --timeout 1800 -j "${PERSONA_TEST_JOBS:-2}"

# Clang's thread-safety analysis of every source that takes a mutex
# (build-clang/; GCC ignores ABSL_GUARDED_BY).
"$root/scripts/thread_safety.sh"

# The torch-including units against a newer libtorch's headers (Debian
# trixie's 2.6, fetched as a package): the CUDA image builds against 2.x.
"$root/scripts/check_libtorch_headers.sh"

# Bounded libFuzzer runs of the file and stream parsers (clang, build-fuzz/).
"$root/scripts/fuzz.sh"
