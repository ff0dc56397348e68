#!/usr/bin/env bash
# The thesis' experiments in-process (no daemon): the modeling experiments of Chapter 3 and the
# pendulum swing-up learning grid of Chapter 4 (SARSA, Q-learning, Dyna, Prioritized Sweeping,
# Look-Ahead Dyna), writing CSVs, Markdown tables and PNG plots under out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
out=${DYNAMEM_OUT:-out}
build/bin/dynamem lab llr-1d --out "$out/llr-1d"
build/bin/dynamem lab two-link --out "$out/two-link"
build/bin/dynamem lab model-study --data "$out/two-link/transitions.csv" \
  --inputs theta1,theta2,omega1,omega2,u1,u2 --outputs next_theta1,next_theta2,next_omega1,next_omega2 \
  --k 10 --periodic theta1:2pi,theta2:2pi,next_theta1:2pi:theta1,next_theta2:2pi:theta2 --out "$out/model-study"
build/bin/dynamem lab pendulum --out "$out/pendulum"
echo "lab: plots, tables and CSVs are in $(cd "$out" && pwd)/{llr-1d,two-link,model-study,pendulum}"
