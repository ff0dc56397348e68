#!/bin/sh
# The container's entrypoint: dynamemd with its flags from DYNAMEM_* variables (docs/operations.md)
# and its memory budget from the container's memory limit, then any arguments given to
# `docker run IMAGE ...` as further flags. The daemon replaces this
# shell (exec), so SIGTERM and SIGHUP reach it. A setting that is wrong is one line on stderr and
# exit status 2, before anything starts.
set -eu

dynamemd="${DYNAMEMD:-/usr/local/bin/dynamemd}"
address="${DYNAMEM_ADDRESS:-0.0.0.0:50051}"
db="${DYNAMEM_DB:-/var/lib/dynamem/dynamem.db}"

refuse() {
  echo "dynamemd-entrypoint: $*" >&2
  exit 2
}

dir="$(dirname "$db")"
[ -d "$dir" ] || refuse "DYNAMEM_DB: the folder $dir does not exist (mount the volume there)"
[ -w "$dir" ] || refuse "DYNAMEM_DB: the folder $dir is not writable by uid $(id -u)"

set -- --address "$address" --db "$db" --log_format "${DYNAMEM_LOG_FORMAT:-json}" \
  --log_level "${DYNAMEM_LOG_LEVEL:-info}" "$@"
[ -z "${DYNAMEM_DURABILITY:-}" ] || set -- --durability "$DYNAMEM_DURABILITY" "$@"
[ -z "${DYNAMEM_METRICS_ADDRESS:-}" ] || set -- --metrics_address "$DYNAMEM_METRICS_ADDRESS" "$@"
[ -z "${DYNAMEM_AUTH_TOKENS:-}" ] || set -- --auth_tokens "$DYNAMEM_AUTH_TOKENS" "$@"
[ -z "${DYNAMEM_TLS_CERT:-}" ] || set -- --tls_cert "$DYNAMEM_TLS_CERT" "$@"
[ -z "${DYNAMEM_TLS_KEY:-}" ] || set -- --tls_key "$DYNAMEM_TLS_KEY" "$@"
[ -z "${DYNAMEM_TLS_CLIENT_CA:-}" ] || set -- --tls_client_ca "$DYNAMEM_TLS_CLIENT_CA" "$@"
# The memory budget follows the container's memory limit, so that the daemon refuses to grow
# (RESOURCE_EXHAUSTED) before the kernel kills it: DYNAMEM_MEMORY_PERCENT (default 75) percent of
# DYNAMEM_MEMORY_LIMIT_BYTES (Kubernetes passes limits.memory there, deploy/k8s), else of the
# cgroup v2 memory.max under DYNAMEM_CGROUP (default /sys/fs/cgroup). The rest of the limit is
# for what the budget does not count: SQLite's cache, gRPC's buffers, the heap's slack. No limit
# ("max", no cgroup v2) leaves the daemon's default; --memory_budget_bytes given as an argument
# wins.
budget_given=0
for arg in "$@"; do
  case "$arg" in --memory_budget_bytes | --memory_budget_bytes=*) budget_given=1 ;; esac
done
percent="${DYNAMEM_MEMORY_PERCENT:-75}"
case "$percent" in
  [1-9] | [1-9][0-9] | 100) ;;
  *) refuse "DYNAMEM_MEMORY_PERCENT must be an integer in [1, 100], got '${percent}'" ;;
esac
limit="${DYNAMEM_MEMORY_LIMIT_BYTES:-}"
memory_max="${DYNAMEM_CGROUP:-/sys/fs/cgroup}/memory.max"
if [ -z "$limit" ] && [ -r "$memory_max" ]; then
  limit="$(cat "$memory_max")"
  [ "$limit" != max ] || limit=""
fi
if [ -n "$limit" ] && [ "$budget_given" = 0 ]; then
  case "$limit" in
    *[!0-9]* | 0*) refuse "the memory limit must be a positive number of bytes, got '${limit}'" ;;
  esac
  set -- --memory_budget_bytes "$((limit * percent / 100))" "$@"
fi
case "${DYNAMEM_INSECURE:-0}" in
  1) set -- --insecure "$@" ;;
  0) ;;
  *) refuse "DYNAMEM_INSECURE must be 0 or 1, got '${DYNAMEM_INSECURE}'" ;;
esac

exec "$dynamemd" "$@"
