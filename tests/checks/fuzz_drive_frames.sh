#!/usr/bin/env bash
# A short libFuzzer run (FUZZ_SECONDS, default 20) of the drive's frame handling, from its
# seed corpus (tests/fuzz/seeds-drive: every seed is replayed first, so the header, CRC and
# limit rejections, the faults and a played run are checked on every make test).
set -euo pipefail
cd "$(dirname "$0")/../.."
make --no-print-directory fuzz-drive FUZZ_SECONDS="${FUZZ_SECONDS:-20}" FUZZ_RUNS= FUZZ_JOBS=1
