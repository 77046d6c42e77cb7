/* scara_frame.h: one classic CAN frame as the drive core, the host engine and their ports
 * exchange it (the wire layout of the payload is the DBC's: scara_proto.h).
 *
 * Pure header: no heap, no stdio. Shared by firmware/core (the drive), firmware/host (the host
 * engine) and every port (Linux SocketCAN, Cortex-M bxCAN, the in-process test bus).
 */
#ifndef SCARA_FRAME_H
#define SCARA_FRAME_H

#include <stdint.h>

#define SCARA_FRAME_EFF 0x01u /* 29-bit identifier */
#define SCARA_FRAME_RTR 0x02u /* remote request */
#define SCARA_FRAME_ERR 0x04u /* controller error frame (Linux); the cores ignore it */

typedef struct
{
    uint32_t id;   /* 11-bit (or 29-bit with SCARA_FRAME_EFF) identifier */
    uint8_t len;   /* payload bytes, 0..8 */
    uint8_t flags; /* SCARA_FRAME_* */
    uint8_t data[8];
    uint32_t ts_us; /* receive time on the receiver's clock; 0 = unknown (the core uses now) */
} scara_frame_t;

#endif /* SCARA_FRAME_H */
