#!/usr/bin/env bash
# size_report.sh ELF: flash and RAM of the Cortex-M4 image against its budgets:
# flash <= 16 KiB, RAM beyond the table buffer <= 2 KiB.
set -euo pipefail
elf=$1
read -r text data bss _ < <(arm-none-eabi-size "$elf" | awk 'NR==2{print $1, $2, $3}')
tbl=$(arm-none-eabi-nm -S "$elf" | awk '$4=="drive"{print $2}')
tbl=$(( 16#${tbl:-0} ))
blob=$(grep -oE 'SCARA_DRIVE_MAX_SAMPLES [0-9]+' firmware/core/scara_drive.h | awk '{print 64+2*$2}')
flash=$((text + data))
ram=$((data + bss))
extra=$((ram - blob))
printf 'cortex-m4: flash %d B (%.1f KiB, limit 16 KiB), RAM %d B = table buffer %d B + %d B (limit 2048 B); drive object %s B\n' \
    "$flash" "$(echo "$flash/1024" | bc -l)" "$ram" "$blob" "$extra" "${tbl:-?}"
[ "$flash" -le 16384 ] && [ "$extra" -le 2048 ]
