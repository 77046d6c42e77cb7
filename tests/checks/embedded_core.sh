#!/usr/bin/env bash
# The model core and the table format build for a Cortex-M4 (float, hard FPU) with the strict
# warnings, and neither their source nor their objects use the heap, stdio or exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
make --no-print-directory lib-cortexm
make --no-print-directory check-embedded
