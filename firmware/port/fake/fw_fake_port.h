/* fw_fake_port.h: the fake port of the drive-core fixtures (tests/firmware: test_fw_drive, test_fw_loop,
 * test_fw_cortexm) and of the tick benchmark (firmware/bench/tick_bench.c): a clock the test
 * sets, and frames handed to one drive as its CAN controller would hand them. What a fixture
 * records of the drive's frames and outputs (its send and output callbacks) stays its own.
 *
 * No state of its own: the clock is the caller's (the port's user pointer), the drive is
 * passed to every call. Not for use across threads on one drive (the core is not).
 */
#ifndef FW_FAKE_PORT_H
#define FW_FAKE_PORT_H

#include <stdint.h>

#include "scara_drive.h"
#include "scara_proto.h"

/* A port's now_us for .user = &clock: the uint32_t microseconds the test keeps. */
uint32_t fake_now_us(void *clock);

/* One received frame of len (0..8) data bytes to drv (scara_drive_rx), the rest zero. */
void fake_rx(scara_drive_t *drv, uint32_t id, const uint8_t *data, uint8_t len);

/* A CTRL frame (8 bytes) with identifier id: SCARA_PROTO_ID_CTRL_ALL or SCARA_PROTO_FN_CTRL | node. */
void fake_ctrl(scara_drive_t *drv, uint32_t id, const scara_proto_ctrl_t *c);

/* The host's heartbeat with its sequence number and run token. */
void fake_host_hb(scara_drive_t *drv, uint8_t seq, uint16_t token);

/* DATA segment seg of an upload to node: bytes 6 seg .. 6 seg + 5 of blob (those below len;
 * SCARA_PROTO_SEG_BYTES a segment), with the session tag. */
void fake_data(scara_drive_t *drv, uint8_t node, uint16_t seg, uint8_t tag, const uint8_t *blob,
               uint32_t len);

#endif /* FW_FAKE_PORT_H */
