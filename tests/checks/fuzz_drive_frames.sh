#!/usr/bin/env bash
# A short libFuzzer run (FUZZ_SECONDS, default 20) of the drive's frame handling.
set -euo pipefail
cd "$(dirname "$0")/../.."
make --no-print-directory fuzz FUZZ_SECONDS="${FUZZ_SECONDS:-20}"
