#!/bin/sh
# Shrinks the dynamemd StatefulSet to TARGET replicas (docs/scaling.md, "Removing replicas"):
#   1. a `kubectl port-forward` to every pod (the NetworkPolicy lets only the proxy reach them);
#   2. `dynamem rebalance` to the first TARGET pods, the others --leaving: every session of a
#      leaving pod is copied to its new owner and verified; its switch command regenerates the
#      proxy's ConfigMap for TARGET (proxy-config.sh), applies it and restarts the proxy;
#   3. verified: `dynamem sessions` finds no session on the leaving pods;
#   4. `kubectl scale` to TARGET (the leaving pods stop), then dynamemd.yaml with replicas and
#      --replicas set to TARGET is applied (the pods that stay restart one by one, in the place
#      the rebalance gave them already).
# The leaving pods' PersistentVolumeClaims are kept: delete them once the fleet is known good.
# Any step that fails stops the script (exit 1) before the next; running it again resumes (the
# rebalance goes on from where it stood).
#
# Usage: scale-down.sh [--dry-run] [--from N] TARGET [-- DYNAMEM_FLAGS...]
#   --dry-run  print the plan, every command in order, and run none of them
#   --from N   the current replica count (default: the StatefulSet's, asked from kubectl)
#   DYNAMEM_FLAGS go to every `dynamem` command (e.g. --token_file admin.token).
# Environment: KUBECTL (default kubectl), DYNAMEM (dynamem), NAMESPACE (dynamem), BASE_PORT
# (15051: pod I is forwarded to 127.0.0.1:BASE_PORT+I), SETTLE_SECONDS (35).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
kubectl=${KUBECTL:-kubectl}
dynamem=${DYNAMEM:-dynamem}
namespace=${NAMESPACE:-dynamem}
base_port=${BASE_PORT:-15051}
settle=${SETTLE_SECONDS:-35}
dry_run=0
from=""

usage() {
  echo "usage: scale-down.sh [--dry-run] [--from N] TARGET [-- DYNAMEM_FLAGS...]" >&2
  exit 2
}
refuse() {
  echo "scale-down.sh: $*" >&2
  exit 2
}
is_count() {
  case "$1" in '' | *[!0-9]* | 0*) return 1 ;; esac
}
while [ $# -gt 0 ]; do
  case "$1" in
    --dry-run) dry_run=1 ;;
    --from) [ $# -ge 2 ] || usage; from=$2; shift ;;
    --) break ;;
    -*) usage ;;
    *) break ;;
  esac
  shift
done
[ $# -ge 1 ] || usage
target=$1
shift
[ $# -eq 0 ] || { [ "$1" = -- ] && shift; } || usage
is_count "$target" || refuse "TARGET must be a positive integer, got '$target'"
if [ -z "$from" ]; then
  from=$("$kubectl" -n "$namespace" get statefulset dynamemd -o 'jsonpath={.spec.replicas}')
fi
is_count "$from" || refuse "the current replica count must be a positive integer, got '$from'"
[ "$target" -lt "$from" ] ||
  refuse "TARGET ($target) must be below the current replica count ($from)"

# A command of the plan: printed, then run unless --dry-run.
step() {
  echo "+ $*"
  [ "$dry_run" = 1 ] || "$@"
}

staying=""
leaving=""
i=0
while [ "$i" -lt "$from" ]; do
  address="127.0.0.1:$((base_port + i))"
  if [ "$i" -lt "$target" ]; then
    staying="${staying:+$staying,}$address"
  else
    leaving="${leaving:+$leaving,}$address"
  fi
  i=$((i + 1))
done

echo "scale-down: $from -> $target replicas; leaving: pods $target..$((from - 1))"
forwards=""
cleanup() {
  # shellcheck disable=SC2086
  [ -z "$forwards" ] || kill $forwards 2>/dev/null || true
}
trap cleanup EXIT
i=0
while [ "$i" -lt "$from" ]; do
  echo "+ $kubectl -n $namespace port-forward pod/dynamemd-$i $((base_port + i)):50051 &"
  if [ "$dry_run" = 0 ]; then
    "$kubectl" -n "$namespace" port-forward "pod/dynamemd-$i" "$((base_port + i)):50051" \
      >/dev/null &
    forwards="$forwards $!"
  fi
  i=$((i + 1))
done
[ "$dry_run" = 1 ] || sleep 3

switch="$here/proxy-config.sh $target && $kubectl apply -f $here/proxy-config.yaml &&"
switch="$switch $kubectl -n $namespace rollout restart deployment/dynamem-proxy &&"
switch="$switch $kubectl -n $namespace rollout status deployment/dynamem-proxy"
echo "+ $dynamem rebalance --replicas $staying --leaving $leaving --settle-seconds $settle" \
  "--switch-command '$switch' $*"
[ "$dry_run" = 1 ] || "$dynamem" rebalance --replicas "$staying" --leaving "$leaving" \
  --settle-seconds "$settle" --switch-command "$switch" "$@"
echo "+ $dynamem sessions --replicas $leaving --json $* (verify: no session)"
if [ "$dry_run" = 0 ]; then
  listing=$("$dynamem" sessions --replicas "$leaving" --json "$@")
  case "$listing" in
    *'"sessions":[]'*) ;;
    *) echo "scale-down.sh: the leaving pods still hold sessions: $listing" >&2; exit 1 ;;
  esac
fi
step "$kubectl" -n "$namespace" scale statefulset dynamemd --replicas="$target"
step sed -i -e "s/^  replicas: $from\$/  replicas: $target/" \
  -e "s/- --replicas=$from\$/- --replicas=$target/" "$here/dynamemd.yaml"
step "$kubectl" apply -f "$here/dynamemd.yaml"
step "$kubectl" -n "$namespace" rollout status statefulset/dynamemd
echo "scale-down: done; the PersistentVolumeClaims data-dynamemd-$target..$((from - 1)) are kept"
