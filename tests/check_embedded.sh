#!/usr/bin/env bash
# Fails if the embedded parts use the heap, stdio or process exit: in the source (lib/core,
# lib/vtab, firmware/ outside its Linux port and host tools) and in the undefined symbols of
# the given cross-compiled objects.
set -euo pipefail
cd "$(dirname "$0")/.."
poison='\b(malloc|calloc|realloc|free|printf|fprintf|sprintf|snprintf|puts|putchar|fopen|exit|abort)\s*\('
dirs=(lib/core lib/vtab)
[ -d firmware/core ] && dirs+=(firmware/core)
[ -d firmware/port/cortexm ] && dirs+=(firmware/port/cortexm)
if hits=$(grep -rnE "$poison" "${dirs[@]}" --include='*.c' --include='*.h'); then
    echo "forbidden call in embedded source:"
    echo "$hits"
    exit 1
fi
bad=0
for o in "$@"; do
    syms=$(arm-none-eabi-nm -u "$o" | awk '{print $2}' |
           grep -xE 'malloc|calloc|realloc|free|printf|fprintf|sprintf|snprintf|puts|putchar|fopen|exit|abort|_sbrk' || true)
    if [ -n "$syms" ]; then
        echo "$o links against: $syms"
        bad=1
    fi
done
[ "$bad" -eq 0 ] && echo "embedded check: $# objects clean (no heap, stdio or exit)"
exit "$bad"
