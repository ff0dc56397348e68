#!/bin/bash
# The container's entrypoint and health check (deploy/docker/), run here without a container:
# settings from DYNAMEM_* variables reach dynamemd, the daemon replaces the shell (SIGTERM from the
# entrypoint's pid stops it cleanly), the health check says SERVING while it runs and fails once
# it is gone, the memory budget follows the container's memory limit (from the variable or the
# cgroup's memory.max, read back from the daemon's metrics), and wrong settings are refused with
# exit status 2 before anything starts.
# Usage: docker_entrypoint_test.sh REPO_ROOT DYNAMEMD
set -euo pipefail
root="$1"
export DYNAMEMD="$2"
entrypoint="${root}/deploy/docker/entrypoint.sh"
healthcheck="${root}/deploy/docker/healthcheck.py"
work="$(mktemp -d)"
pid=""
cleanup() {
  [ -z "${pid}" ] || kill -9 "${pid}" 2>/dev/null || true
  rm -rf "${work}"
}
trap cleanup EXIT
fail() {
  echo "docker_entrypoint_test: $*" >&2
  [ ! -f "${work}/log" ] || cat "${work}/log" >&2
  exit 1
}

# Refused settings: exit 2, one line naming the setting.
expect_refusal() {
  local what="$1"
  shift
  set +e
  env "$@" "${entrypoint}" >"${work}/refused" 2>&1
  local status=$?
  set -e
  [ "${status}" -eq 2 ] || fail "${what}: exit ${status}, not 2: $(cat "${work}/refused")"
  grep -qF -- "$what" "${work}/refused" || fail "no '${what}' in: $(cat "${work}/refused")"
}
expect_refusal "the folder ${work}/none does not exist" DYNAMEM_DB="${work}/none/dynamem.db"
expect_refusal "DYNAMEM_INSECURE must be 0 or 1, got 'yes'" DYNAMEM_DB="${work}/dynamem.db" \
  DYNAMEM_INSECURE=yes
expect_refusal "--log_format must be text or json" DYNAMEM_DB="${work}/dynamem.db" \
  DYNAMEM_ADDRESS=127.0.0.1:0 DYNAMEM_LOG_FORMAT=xml
# Beyond loopback without tokens and TLS the daemon refuses unless DYNAMEM_INSECURE=1.
expect_refusal "beyond loopback" DYNAMEM_DB="${work}/dynamem.db" DYNAMEM_ADDRESS=0.0.0.0:0
expect_refusal "DYNAMEM_MEMORY_PERCENT must be an integer in [1, 100], got '0'" \
  DYNAMEM_DB="${work}/dynamem.db" DYNAMEM_MEMORY_PERCENT=0
expect_refusal "the memory limit must be a positive number of bytes, got '4Gi'" \
  DYNAMEM_DB="${work}/dynamem.db" DYNAMEM_MEMORY_LIMIT_BYTES=4Gi

# Waits for the daemon started as ${pid} to serve; its address in ${address}.
await_serving() {
  for _ in $(seq 300); do
    grep -q "serving on" "${work}/log" && break
    kill -0 "${pid}" 2>/dev/null || fail "the daemon exited at start"
    sleep 0.1
  done
  address="$(grep -o 'serving on [0-9.]*:[0-9]*' "${work}/log" | awk '{print $3}')"
  [ -n "${address}" ] || fail "no 'serving on' line within 30 s"
}
# The daemon's dynamem_memory_budget_bytes, from its metrics endpoint.
budget() {
  local at
  at="$(grep -o '"event":"metrics_serving".*"address":"[^"]*"' "${work}/log" |
    sed 's/.*"address":"\([^"]*\)"/\1/')"
  /usr/bin/python3 -c 'import sys, urllib.request
text = urllib.request.urlopen("http://%s/metrics" % sys.argv[1], timeout=5).read().decode()
for line in text.splitlines():
    if line.startswith("dynamem_memory_budget_bytes "): print(int(float(line.split()[1])))' "${at}"
}

# The budget from the cgroup's memory.max (75 % of 2 GB), the daemon stopped again. (The metrics
# print 6 significant digits: the limits are round in decimal.)
mkdir "${work}/cgroup"
echo 2000000000 >"${work}/cgroup/memory.max"
DYNAMEM_DB="${work}/cgroup.db" DYNAMEM_ADDRESS=127.0.0.1:0 DYNAMEM_METRICS_ADDRESS=127.0.0.1:0 \
  DYNAMEM_CGROUP="${work}/cgroup" "${entrypoint}" >"${work}/log" 2>&1 &
pid=$!
await_serving
[ "$(budget)" = 1500000000 ] || fail "budget $(budget), not 75 % of memory.max (1500000000)"
kill -TERM "${pid}"
wait "${pid}" || fail "exit $? after SIGTERM"
pid=""

# A daemon from the variables, with a flag given as an argument too; the limit the variable
# gives (as Kubernetes' Downward API does) wins over the cgroup's.
DYNAMEM_DB="${work}/dynamem.db" DYNAMEM_ADDRESS=127.0.0.1:0 DYNAMEM_METRICS_ADDRESS=127.0.0.1:0 \
  DYNAMEM_MEMORY_LIMIT_BYTES=1000000000 DYNAMEM_MEMORY_PERCENT=50 \
  DYNAMEM_CGROUP="${work}/cgroup" "${entrypoint}" --checkpoint_interval_s 5 >"${work}/log" 2>&1 &
pid=$!
await_serving
[ "$(budget)" = 500000000 ] || fail "budget $(budget), not 50 % of the limit (500000000)"
# The exec: the entrypoint's pid is dynamemd's.
[ "$(readlink "/proc/${pid}/exe")" = "$(readlink -f "${DYNAMEMD}")" ] ||
  fail "pid ${pid} is $(readlink "/proc/${pid}/exe"), not dynamemd: the shell did not exec"
# JSON log lines by default, the metrics endpoint from its variable.
grep -q '^{"time":"[^"]*","level":"info","event":"started"' "${work}/log" ||
  fail "no JSON 'started' event"
grep -q '"event":"metrics_serving"' "${work}/log" || fail "DYNAMEM_METRICS_ADDRESS not passed"
[ -f "${work}/dynamem.db" ] || fail "no database at DYNAMEM_DB"

out="$(/usr/bin/python3 "${healthcheck}" "${address}")" || fail "health check failed: ${out}"
[ "${out}" = "dynamemd-healthcheck: ${address} 'dynamem.v1.Dynamem': SERVING" ] ||
  fail "health check said: ${out}"
out="$(/usr/bin/python3 "${healthcheck}" "${address}" "")" || fail "liveness failed: ${out}"
[ "${out}" = "dynamemd-healthcheck: ${address} '': SERVING" ] || fail "liveness said: ${out}"

kill -TERM "${pid}"
set +e
wait "${pid}"
status=$?
set -e
pid=""
[ "${status}" -eq 0 ] || fail "exit ${status} after SIGTERM, not 0"
grep -q '"event":"stopped"' "${work}/log" || fail "no 'stopped' event after SIGTERM"

set +e
out="$(DYNAMEM_HEALTH_TIMEOUT_S=1 /usr/bin/python3 "${healthcheck}" "${address}")"
status=$?
set -e
[ "${status}" -eq 1 ] || fail "health check of a stopped daemon: exit ${status}: ${out}"
echo "docker_entrypoint_test: ok (${address})"
