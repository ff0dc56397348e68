#!/usr/bin/env bash
# deploy/systemd/dynamemd.service checked as systemd would read it, with ExecStart pointed at
# the built daemon: `systemd-analyze verify` must accept it without a word (an unknown key is only
# a warning there), and the daemon must start with the unit's own command line (a temporary
# database, a free loopback port) and stop cleanly on SIGTERM, as `systemctl stop` sends it.
# Usage: systemd_unit_test.sh SOURCE_DIR DYNAMEMD
set -euo pipefail
source_dir="$1"
dynamemd="$2"
unit="${source_dir}/deploy/systemd/dynamemd.service"
work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT

if ! command -v systemd-analyze >/dev/null; then
  echo "systemd-analyze is not installed (Debian's systemd package): nothing checked" >&2
  exit 77
fi
sed "s|/usr/local/bin/dynamemd|${dynamemd}|" "${unit}" > "${work}/dynamemd.service"
out="$(systemd-analyze verify "${work}/dynamemd.service" 2>&1)" || {
  echo "systemd-analyze verify failed: ${out}" >&2
  exit 1
}
if [ -n "${out}" ]; then
  echo "systemd-analyze verify warns: ${out}" >&2
  exit 1
fi

# The unit's own flags, on a temporary database and a free port.
exec_start="$(sed -n 's/^ExecStart=//p' "${work}/dynamemd.service")"
read -r -a argv <<< "${exec_start}"
args=()
for ((i = 1; i < ${#argv[@]}; ++i)); do
  case "${argv[i]}" in
    --address) args+=(--address 127.0.0.1:0); ((++i)) ;;
    --db) args+=(--db "${work}/dynamem.db"); ((++i)) ;;
    *) args+=("${argv[i]}") ;;
  esac
done
"${argv[0]}" "${args[@]}" > "${work}/log" 2>&1 &
pid=$!
for _ in $(seq 100); do
  grep -q "serving on" "${work}/log" && break
  kill -0 "${pid}" 2>/dev/null || break
  sleep 0.1
done
if ! grep -q "serving on" "${work}/log"; then
  echo "dynamemd did not start with the unit's flags:" >&2
  cat "${work}/log" >&2
  kill "${pid}" 2>/dev/null || true
  exit 1
fi
kill -TERM "${pid}"
wait "${pid}" || { echo "dynamemd exited with $? on SIGTERM:" >&2; cat "${work}/log" >&2; exit 1; }
echo "unit verified; dynamemd started with its flags and stopped on SIGTERM"
