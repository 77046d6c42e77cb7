/* scara_socketcan.h: the Linux SocketCAN raw socket, written once for every Linux program that
 * talks to the drive protocol (scara-drive, the sim-drive port; scara-stream, the host).
 *
 * What it does for its caller: open and bind a CAN_RAW socket on one interface with exact
 * kernel filters (EFF and RTR look-alikes never pass), subscribe to the controller error
 * classes that matter (bus-off, restarted, controller state, no ACK, TX timeout; not the
 * flooding bus-error class), enable the per-socket drop counter (SO_RXQ_OVFL) and kernel
 * receive timestamps (SO_TIMESTAMPNS), and convert between struct can_frame and
 * scara_frame_t. Received error frames come back decoded into SCARA_SOCKETCAN_EV_* bits, so
 * no caller needs <linux/can/error.h>.
 *
 * Host code for Linux (POSIX, errno); no heap, no globals. A scara_socketcan_t belongs to one
 * thread at a time.
 */
#ifndef SCARA_SOCKETCAN_H
#define SCARA_SOCKETCAN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "scara_frame.h"

typedef struct
{
    int fd;              /* -1 when closed */
    uint32_t rx_drops;   /* SO_RXQ_OVFL: frames the kernel dropped for this socket, cumulative */
    uint64_t err_frames; /* error frames received */
} scara_socketcan_t;

/* One receive filter on 11-bit identifiers: a frame passes if (id & mask) == (f.id & mask).
 * Only standard data frames pass (EFF and RTR are always masked out). */
typedef struct
{
    uint32_t id;
    uint32_t mask;
} scara_socketcan_filter_t;

/* Controller events, decoded from an error frame (or, for RX_OVERFLOW, from a rise of the
 * socket's drop counter, which can come with any frame). */
#define SCARA_SOCKETCAN_EV_BUS_OFF     0x01u /* the controller went bus-off */
#define SCARA_SOCKETCAN_EV_RESTARTED   0x02u /* it restarted after bus-off */
#define SCARA_SOCKETCAN_EV_RX_OVERFLOW 0x04u /* frames were lost on the way in */
#define SCARA_SOCKETCAN_EV_PASSIVE     0x08u /* error passive (RX or TX) */
#define SCARA_SOCKETCAN_EV_ACTIVE      0x10u /* back to error active */
#define SCARA_SOCKETCAN_EV_WARNING     0x20u /* error warning level or other controller report */
#define SCARA_SOCKETCAN_EV_NO_ACK      0x40u /* nobody acknowledged a frame we sent */
#define SCARA_SOCKETCAN_EV_TX_TIMEOUT  0x80u /* the driver timed out a transmission */

/* Open and bind a raw CAN socket on ifname with n_filters filters (n_filters == 0: receive
 * every standard data frame). nonblock makes writes return EAGAIN instead of waiting for
 * socket buffer space. Returns 0, or -1 with "ifname: what failed: reason" in err. */
int scara_socketcan_open(scara_socketcan_t *s, const char *ifname, const scara_socketcan_filter_t *filters,
                         unsigned n_filters, bool nonblock, char *err, size_t errlen);

/* Receive one frame without waiting. Returns 1 with *f filled (an error frame has
 * SCARA_FRAME_ERR set, its class bits in f->id and the controller bytes in f->data), 0 if
 * nothing is waiting, -1 on a socket error (errno set). *t_us is the kernel's receive time on
 * the scara_socketcan_mono_us() clock (now, if the kernel gave none). *events gets the
 * decoded SCARA_SOCKETCAN_EV_* bits (0 for an ordinary frame without new drops). */
int scara_socketcan_recv(scara_socketcan_t *s, scara_frame_t *f, uint64_t *t_us, unsigned *events);

/* Send one standard data frame. Returns 0 when the kernel took it, EAGAIN or ENOBUFS when the
 * socket or the interface queue is full (retry later), or another errno value. */
int scara_socketcan_send(scara_socketcan_t *s, const scara_frame_t *f);

void scara_socketcan_close(scara_socketcan_t *s);

/* CLOCK_MONOTONIC in microseconds: the clock of the receive timestamps. */
uint64_t scara_socketcan_mono_us(void);

#endif /* SCARA_SOCKETCAN_H */
