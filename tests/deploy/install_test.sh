#!/usr/bin/env bash
# The installed package as another project uses it: `cmake --install` into a temporary prefix,
# a project of its own (outside_project/) configured with find_package(dynamem) against that
# prefix, built, and run against a dynamemd from the same prefix on a free loopback port; then
# the same program built with pkg-config's flags.
# Usage: install_test.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
source_dir="$1"
build_dir="$2"
work="$(mktemp -d)"
pid=""
# The daemon is waited for: it writes beside its database until it exits.
trap '[ -n "${pid}" ] && kill "${pid}" 2>/dev/null && wait "${pid}"; rm -rf "${work}"' EXIT

cmake --install "${build_dir}" --prefix "${work}/prefix" >/dev/null
cmake -S "${source_dir}/tests/deploy/outside_project" -B "${work}/build" \
  -DCMAKE_PREFIX_PATH="${work}/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "${work}/build" -j2 >/dev/null

"${work}/prefix/bin/dynamemd" --address 127.0.0.1:0 --db "${work}/dynamem.db" >"${work}/log" 2>&1 &
pid=$!
for _ in $(seq 100); do
  grep -q "serving on" "${work}/log" && break
  sleep 0.1
done
address="$(grep -o 'serving on [0-9.]*:[0-9]*' "${work}/log" | awk '{print $3}')"
[ -n "${address}" ] || { echo "dynamemd did not start:"; cat "${work}/log"; exit 1; } >&2
"${work}/build/uses_dynamem" "${address}" with-cmake

export PKG_CONFIG_PATH="${work}/prefix/lib/pkgconfig"
# shellcheck disable=SC2046
g++ -std=c++17 -O1 -o "${work}/uses_dynamem_pc" "${source_dir}/tests/deploy/outside_project/main.cc" \
  $(pkg-config --cflags --libs dynamem)
"${work}/uses_dynamem_pc" "${address}" with-pkg-config && echo "find_package and pkg-config builds both ran"
