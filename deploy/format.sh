#!/usr/bin/env bash
# deploy/format.sh [--check]: runs clang-format (the repository's .clang-format) over every C++
# file that git tracks. With --check it changes nothing, prints the places that differ and exits
# 1 if any file does (deploy/test.sh runs it so); without, it rewrites the files in place.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null || bash deploy/install-deps.sh
mapfile -t files < <(git ls-files -- '*.cc' '*.h' '*.cpp' '*.hpp' '*.c')
if [ "${1:-}" = --check ]; then
  if ! clang-format --dry-run -Werror "${files[@]}"; then
    echo "deploy/format.sh: the files above differ from .clang-format;" \
      "deploy/format.sh rewrites them" >&2
    exit 1
  fi
  echo "deploy/format.sh: ${#files[@]} files match .clang-format"
else
  clang-format -i "${files[@]}"
fi
