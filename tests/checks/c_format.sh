#!/usr/bin/env bash
# One brace style: every tracked C source and header is as clang-format (.clang-format at the
# top) writes it, but for the generated ones (their generators own their layout and their own
# no-diff checks). `make format` rewrites them in place.
set -euo pipefail
cd "$(dirname "$0")/../.."
command -v clang-format >/dev/null || { echo "clang-format missing (make deps installs it)"; exit 1; }
mapfile -t files < <(git ls-files -co --exclude-standard '*.c' '*.h' '*.inc' | grep -v -e '/generated/' -e '^tests/unit/golden_' -e '^build/')
bad=()
for f in "${files[@]}"; do
    clang-format --dry-run --Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if ((${#bad[@]})); then
    echo "not in the house style (make format fixes; clang-format --dry-run FILE shows where):"
    printf '  %s\n' "${bad[@]}"
    exit 1
fi
echo "${#files[@]} C files in the house style"
