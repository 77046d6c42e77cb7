#!/usr/bin/env bash
# The golden samples compiled into tests/unit/test_eval.c (tests/unit/golden_thesis_spiral.h)
# are exactly what tests/unit/gen_golden.py generates from tests/data/golden_thesis_spiral.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
python3 tests/unit/gen_golden.py -o "$tmp"
if ! diff -u tests/unit/golden_thesis_spiral.h "$tmp"; then
    echo "tests/unit/golden_thesis_spiral.h is stale: run python3 tests/unit/gen_golden.py" >&2
    exit 1
fi
echo "golden header matches tests/data/golden_thesis_spiral.json"
