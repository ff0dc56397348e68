#!/usr/bin/env bash
# Installs what is missing, builds into build/, and runs the whole test suite with CTest; then
# builds and runs it once more with AddressSanitizer and UndefinedBehaviorSanitizer (build-asan/),
# so that a memory error or undefined behaviour fails the run even where the tests' assertions
# pass. DYNAMEM_SKIP_SANITIZE=1 skips the second pass. Before them, the layout of every C++ file
# (deploy/format.sh --check); after them, the clang pass and the fuzz targets.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/install-deps.sh
# Every C++ file as .clang-format lays it out (deploy/format.sh --check), before anything builds.
bash deploy/format.sh --check
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 600
if [ "${DYNAMEM_SKIP_SANITIZE:-0}" != 1 ]; then
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDYNAMEM_SANITIZE=ON \
    -DDYNAMEM_BUILD_BENCHMARKS=OFF
  cmake --build build-asan -j"$(nproc)"
  ctest --test-dir build-asan --output-on-failure -j"$(nproc)" --timeout 900
fi
# Then Debian's clang, -Wthread-safety as errors (the ABSL_GUARDED_BY annotations) and
# ThreadSanitizer over the tests that run the server's and the clients' threads (deploy/tsan.sh);
# DYNAMEM_SKIP_TSAN=1 skips it.
if [ "${DYNAMEM_SKIP_TSAN:-0}" != 1 ]; then
  bash deploy/tsan.sh
fi
# Then the libFuzzer targets, each for a bounded time (deploy/fuzz.sh); DYNAMEM_SKIP_FUZZ=1 skips it.
if [ "${DYNAMEM_SKIP_FUZZ:-0}" != 1 ]; then
  bash deploy/fuzz.sh "${DYNAMEM_FUZZ_SECONDS:-30}"
fi
