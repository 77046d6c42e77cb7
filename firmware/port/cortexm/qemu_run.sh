#!/usr/bin/env bash
# qemu_run.sh ELF [UNIMP_LOG]: boot the Cortex-M image on QEMU's netduinoplus2 (STM32F405).
#
# The UART (USART1) goes to stdout; the image ends the run itself by semihosting (exit status
# 0 = its selftest passed). -icount shift=3,sleep=off: one instruction is 8 ns of virtual time
# (125 M instructions/s, slower than the 168 MHz part, so the timing margins seen here are
# conservative) and an idle CPU (WFI) jumps to the next timer, so SysTick time is
# deterministic and independent of the host's load (a 30 s table plays in about a second). UNIMP_LOG receives
# QEMU's log of every access to a peripheral it does not model (RCC, GPIO, TIM1, IWDG, bxCAN:
# "-d unimp"), which is how a test sees what the firmware wrote to them.
# QEMU_TIMEOUT (seconds, default 120) bounds the run.
set -euo pipefail
elf=$1
log=${2:-/dev/null}
exec timeout --kill-after=5 "${QEMU_TIMEOUT:-120}" qemu-system-arm -M netduinoplus2 \
    -display none -monitor none -serial stdio -kernel "$elf" \
    -icount shift=3,sleep=off -semihosting-config enable=on,target=native \
    -d unimp -D "$log"
