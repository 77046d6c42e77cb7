/* selftest.h: the QEMU image's stand-in for the CAN bus and the host (main.c,
 * SCARA_FW_SELFTEST; run by tests/py/test_cortexm_qemu.py through qemu_run.sh).
 *
 * The table is embedded at build time: selftest_table.h, written by
 * `scara-vtab-tool export-c TABLE.vtab -o selftest_table.h --name selftest_table`. The
 * selftest plays the host's part of firmware/protocol/README.md with the protocol's own
 * frames, paced like a 1 Mbit/s bus (8 frames per millisecond): HOST_HB every 20 ms, BEGIN,
 * the DATA segments of the drive's joint, COMMIT, ARM with the header's joint CRC, START;
 * then it waits for DONE. Every voltage the core applies passes through selftest_output on
 * its way to the PWM: while RUNNING its sample is added to an independent CRC-32C.
 *
 * UART report (one "selftest: ..." line per event, key=value fields; the test parses them):
 *   boot=N data=ok|BAD bss=ok|BAD can=ok|absent node=N joint=J
 *   loaded crc=0x...
 *   done samples=N port_crc=0x... core_crc=0x... done_crc=0x... outside_running=N
 *        ticks=N fed=N state=NAME fault=0x... stack=BYTES
 *   reset                         (boot 1 then resets the MCU through SYSRESETREQ)
 *   end ok|FAIL reason            (boot 2; then QEMU exits by semihosting, 0 = ok)
 */
#ifndef SELFTEST_H
#define SELFTEST_H

#include <stdbool.h>
#include <stdint.h>

#include "scara_drive.h"

void selftest_begin(scara_drive_t *d, bool can_ok);
/* Once per main-loop pass: the next frames a host would send. */
void selftest_poll(scara_drive_t *d);
/* After each tick: whether the watchdog was fed. */
void selftest_tick(bool fed);
/* scara_drive_port_t.send / .output in the selftest image. */
bool selftest_send(void *user, const scara_frame_t *f);
void selftest_output(void *user, int16_t sample, int32_t microvolts);

#endif /* SELFTEST_H */
