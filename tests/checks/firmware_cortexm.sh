#!/usr/bin/env bash
# The drive firmware builds for a Cortex-M4 (hard FPU) with the strict warnings, fits
# 16 KiB flash and 2 KiB RAM beyond the table buffer, and uses no heap, stdio or exit.
set -euo pipefail
cd "$(dirname "$0")/../.."
make --no-print-directory firmware
bash tests/check_embedded.sh $(ls build/cortexm-fw/firmware/core/*.o build/cortexm-fw/firmware/protocol/generated/*.o \
    build/cortexm-fw/firmware/port/cortexm/*.o)
