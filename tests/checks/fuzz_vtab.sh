#!/usr/bin/env bash
# A short libFuzzer run (FUZZ_SECONDS, default 10) of the voltage-table reader under
# AddressSanitizer and UndefinedBehaviorSanitizer.
set -euo pipefail
cd "$(dirname "$0")/../.."
make --no-print-directory fuzz-vtab FUZZ_SECONDS="${FUZZ_SECONDS:-10}"
