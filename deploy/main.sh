#!/usr/bin/env bash
# The main job: installs what is missing, builds into build/, starts dynamemd on its embedded
# SQLite store, learns the pendulum swing-up with Prioritized Sweeping through it (`dynamem
# train`, progress printed, the learning curve written as CSV and PNG), takes a snapshot of the
# session, and stops the daemon cleanly (SIGTERM: drain, checkpoint, commit, exit 0).
# The thesis' experiments in-process are deploy/lab.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"

out=${DYNAMEM_OUT:-out}/pendulum-ps
mkdir -p "$out"
db="$out/dynamem.db"
# A fresh database: with its WAL, and the files dynamemd keeps beside it (the commits it
# acknowledged, its replica place), which would otherwise hold the deleted database's commits lost.
rm -f "$db" "$db-wal" "$db-shm" "$db.marks" "$db.replica"
log="$out/dynamemd.log"

# Port 0: the daemon picks a free port and prints it on its "serving on" line.
build/bin/dynamemd --address 127.0.0.1:0 --db "$db" >"$log" 2>&1 &
daemon=$!
trap 'kill "$daemon" 2>/dev/null || true' EXIT
address=""
for _ in $(seq 1 100); do
  address=$(sed -n 's/^dynamemd: serving on \([^ ]*\).*/\1/p' "$log")
  [ -n "$address" ] && break
  kill -0 "$daemon" 2>/dev/null || { cat "$log" >&2; exit 1; }
  sleep 0.1
done
[ -n "$address" ] || { echo "main: dynamemd did not start" >&2; cat "$log" >&2; exit 1; }
echo "main: dynamemd serving on $address, database $db"

build/bin/dynamem train --env pendulum --algo ps --trials "${DYNAMEM_TRIALS:-1000}" \
  --server "$address" --session pendulum-ps --out "$out"
build/bin/dynamem snapshot create --server "$address" --session pendulum-ps --name after-training
build/bin/dynamem stats --server "$address" --session pendulum-ps

kill -TERM "$daemon"
trap - EXIT
wait "$daemon"
cat "$log"
echo "main: learning curve, CSV and snapshot: $(cd "$out" && pwd)"
