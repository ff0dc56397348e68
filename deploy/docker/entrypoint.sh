#!/bin/sh
# The container's entrypoint: dynamemd with its flags from DYNAMEM_* variables (docs/operations.md),
# then any arguments given to `docker run IMAGE ...` as further flags. The daemon replaces this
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
case "${DYNAMEM_INSECURE:-0}" in
  1) set -- --insecure "$@" ;;
  0) ;;
  *) refuse "DYNAMEM_INSECURE must be 0 or 1, got '${DYNAMEM_INSECURE}'" ;;
esac

exec "$dynamemd" "$@"
