#!/usr/bin/env bash
# deploy/fuzz.sh [SECONDS_PER_TARGET]: builds the libFuzzer targets of tests/fuzz with clang
# (ASan + UBSan, build-fuzz/; only the targets and the libraries they link) and runs each for
# SECONDS_PER_TARGET seconds (default 30), one after the other, from its seeds in
# tests/fuzz/corpus/<target>/ (copied into build-fuzz/corpus/, which keeps what the runs add).
# Prints the executions and crashes per target in one table; a crash, a sanitizer report or a
# broken invariant leaves its input in build-fuzz/crashes/ (replay: build-fuzz/bin/TARGET FILE)
# and makes the script exit 1. The seeds are written by build-fuzz/bin/fuzz_corpus DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
targets=(session_file_fuzz checkpoint_fuzz csv_fuzz memory_fuzz session_fuzz)
command -v clang++ >/dev/null || bash deploy/install-deps.sh
# -O1 with line tables only: symbolized reports, and a much shorter compile than -O2 -g.
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only" \
  -DDYNAMEM_FUZZ=ON -DDYNAMEM_BUILD_TESTS=OFF -DDYNAMEM_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]}"
mkdir -p build-fuzz/crashes build-fuzz/logs
failed=0
rows=()
for target in "${targets[@]}"; do
  corpus="build-fuzz/corpus/${target}"
  mkdir -p "${corpus}"
  cp -r "tests/fuzz/corpus/${target}/." "${corpus}/"
  log="build-fuzz/logs/${target}.log"
  rm -f build-fuzz/crashes/"${target}"-*
  status=0
  build-fuzz/bin/"${target}" -max_total_time="${seconds}" -timeout=30 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="build-fuzz/crashes/${target}-" "${corpus}" \
    >"${log}" 2>&1 || status=$?
  executions=$(sed -n 's/^stat::number_of_executed_units: *//p' "${log}" | tail -1)
  crashes=$(find build-fuzz/crashes -name "${target}-*" | wc -l)
  if [ "${status}" != 0 ] && [ "${crashes}" = 0 ]; then crashes="? (exit ${status}, ${log})"; fi
  if [ "${status}" != 0 ] || [ "${crashes}" != 0 ]; then failed=1; fi
  rows+=("$(printf '%-18s %8s %12s  %s' "${target}" "${seconds}" "${executions:-?}" "${crashes}")")
done
printf '%-18s %8s %12s  %s\n' target seconds executions crashes
printf '%s\n' "${rows[@]}"
if [ "${failed}" != 0 ]; then
  echo "fuzz.sh: a target crashed; inputs in build-fuzz/crashes/, logs in build-fuzz/logs/" >&2
  exit 1
fi
