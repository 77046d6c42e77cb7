#!/usr/bin/env bash
# The committed C pack/unpack is exactly what cantools generates from the DBC.
set -euo pipefail
cd "$(dirname "$0")/../.."
bash firmware/protocol/regen.sh --check
