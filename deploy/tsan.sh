#!/usr/bin/env bash
# deploy/tsan.sh: the clang pass. Builds with Debian's clang into build-tsan/, with the
# ABSL_GUARDED_BY annotations checked (-Wthread-safety, as errors) and ThreadSanitizer, only the
# targets of the tests whose threads meet (the daemon, the CLI, the store's commit thread, the
# session manager's background work, the learning queue, the service and its storm, the crash
# loop, the client library against the daemon), and runs those tests. A data race, a lock-order
# inversion or a misused lock fails the run, whether it happens in a test or in a dynamemd it
# started: every process writes its reports into build-tsan/tsan-reports/, which must stay empty.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang++ >/dev/null || bash deploy/install-deps.sh
targets=(dynamemd dynamem store_test session_manager_test work_queue_test service_test
  bad_request_test service_storm_test service_in_process_test auth_test api_contract_test
  client_library_test crash_loop_test)
# -O1 with line tables: symbolized reports at a fraction of -O2 -g's compile time.
# ccache, when there is one, makes a rerun rebuild only what changed.
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only" -DDYNAMEM_TSAN=ON \
  -DDYNAMEM_BUILD_BENCHMARKS=OFF "${launcher[@]}" >/dev/null
cmake --build build-tsan -j"$(nproc)" --target "${targets[@]}"
reports="${PWD}/build-tsan/tsan-reports"
rm -rf "${reports}"
mkdir -p "${reports}"
TSAN_OPTIONS="log_path=${reports}/report second_deadlock_stack=1"
# A suppression (a verified false positive in a library, with its reason) goes there.
if [ -f deploy/tsan.supp ]; then TSAN_OPTIONS+=" suppressions=${PWD}/deploy/tsan.supp"; fi
export TSAN_OPTIONS
# The crash loop kills and restarts the daemon DYNAMEM_CRASH_CYCLES times (50 in the Release
# pass); each cycle checks the same, and under TSan's slowdown 50 would not fit the test's bound.
export DYNAMEM_CRASH_CYCLES="${DYNAMEM_CRASH_CYCLES:-6}"
# The targets above only: not the core tests (not built here), not the Python tests (Debian's
# python3 is not instrumented), not buf's checks, the install test, the sharding test (HAProxy
# in front of several daemons, not built here), the checks of the deploy files nor the label
# check (the tests not built here have no labels).
excluded='_NOT_BUILT$|^python_|^proto_|^install_test$|^ops$|^sharding_e2e$'
excluded+='|^systemd_unit_test$|^docker_entrypoint_test$|^k8s_manifests$|^ctest_labels$'
status=0
ctest --test-dir build-tsan --output-on-failure -j"$(nproc)" --timeout 900 -E "${excluded}" ||
  status=$?
if compgen -G "${reports}/report.*" >/dev/null; then
  cat "${reports}"/report.*
  echo "deploy/tsan.sh: ThreadSanitizer reports above (${reports})" >&2
  status=1
fi
exit "${status}"
