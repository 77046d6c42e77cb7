/* scara_socketcan.c: see scara_socketcan.h. */
#include "scara_socketcan.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define MAX_FILTERS 16u

uint64_t scara_socketcan_mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static int fail(scara_socketcan_t *s, const char *ifname, const char *what, int e, char *err, size_t errlen)
{
    if (err != NULL && errlen > 0u)
    {
        snprintf(err, errlen, "%s: %s: %s", ifname, what, strerror(e));
    }
    if (s->fd >= 0)
    {
        close(s->fd);
        s->fd = -1;
    }
    return -1;
}

int scara_socketcan_open(scara_socketcan_t *s, const char *ifname, const scara_socketcan_filter_t *filters,
                         unsigned n_filters, bool nonblock, char *err, size_t errlen)
{
    memset(s, 0, sizeof *s);
    s->fd = -1;
    if (strlen(ifname) >= IFNAMSIZ)
    {
        return fail(s, ifname, "interface name too long", ENAMETOOLONG, err, errlen);
    }
    if (n_filters > MAX_FILTERS)
    {
        return fail(s, ifname, "too many filters", EINVAL, err, errlen);
    }
    s->fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s->fd < 0)
    {
        return fail(s, ifname, "socket(PF_CAN) (is SocketCAN in this kernel?)", errno, err, errlen);
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    memcpy(ifr.ifr_name, ifname, strlen(ifname));
    if (ioctl(s->fd, SIOCGIFINDEX, &ifr) < 0)
    {
        return fail(s, ifname, "no such CAN interface", errno, err, errlen);
    }
    /* EFF and RTR in every mask: those look-alikes never reach the protocol, and exact
     * 11-bit masks hit the kernel's per-identifier fast path */
    struct can_filter flt[MAX_FILTERS];
    const canid_t flags = CAN_EFF_FLAG | CAN_RTR_FLAG;
    for (unsigned i = 0; i < n_filters; i++)
    {
        flt[i].can_id = filters[i].id & CAN_SFF_MASK;
        flt[i].can_mask = (filters[i].mask & CAN_SFF_MASK) | flags;
    }
    if (n_filters == 0u)
    {
        flt[0].can_id = 0u;
        flt[0].can_mask = flags;
        n_filters = 1u;
    }
    if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_FILTER, flt, (socklen_t)(n_filters * sizeof flt[0])) < 0)
    {
        return fail(s, ifname, "CAN_RAW_FILTER", errno, err, errlen);
    }
    /* not CAN_ERR_BUSERROR: it may flood */
    const can_err_mask_t em =
        CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_ACK | CAN_ERR_BUSOFF | CAN_ERR_RESTARTED;
    if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &em, sizeof em) < 0)
    {
        return fail(s, ifname, "CAN_RAW_ERR_FILTER", errno, err, errlen);
    }
    const int one = 1;
    if (setsockopt(s->fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0)
    {
        return fail(s, ifname, "SO_RXQ_OVFL", errno, err, errlen);
    }
    /* kernel receive timestamps: every receiver of one broadcast frame gets the same stamp,
     * whatever its own wake-up latency (this is what aligns the drives' START) */
    if (setsockopt(s->fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) < 0)
    {
        return fail(s, ifname, "SO_TIMESTAMPNS", errno, err, errlen);
    }
    const int rcv = 1 << 20;
    (void)setsockopt(s->fd, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv); /* best effort */
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s->fd, (struct sockaddr *)&addr, sizeof addr) < 0)
    {
        return fail(s, ifname, "bind", errno, err, errlen);
    }
    if (nonblock && fcntl(s->fd, F_SETFL, O_NONBLOCK) < 0)
    {
        return fail(s, ifname, "O_NONBLOCK", errno, err, errlen);
    }
    return 0;
}

static unsigned decode_error(const struct can_frame *cf)
{
    unsigned ev = 0u;
    const canid_t c = cf->can_id;
    if ((c & CAN_ERR_BUSOFF) != 0u)
    {
        ev |= SCARA_SOCKETCAN_EV_BUS_OFF;
    }
    if ((c & CAN_ERR_RESTARTED) != 0u)
    {
        ev |= SCARA_SOCKETCAN_EV_RESTARTED;
    }
    if ((c & CAN_ERR_ACK) != 0u)
    {
        ev |= SCARA_SOCKETCAN_EV_NO_ACK;
    }
    if ((c & CAN_ERR_TX_TIMEOUT) != 0u)
    {
        ev |= SCARA_SOCKETCAN_EV_TX_TIMEOUT;
    }
    if ((c & CAN_ERR_CRTL) != 0u)
    {
        const uint8_t d1 = cf->data[1];
        if ((d1 & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) != 0u)
        {
            ev |= SCARA_SOCKETCAN_EV_RX_OVERFLOW;
        }
        if ((d1 & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0u)
        {
            ev |= SCARA_SOCKETCAN_EV_PASSIVE;
        }
        if ((d1 & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0u)
        {
            ev |= SCARA_SOCKETCAN_EV_WARNING;
        }
#ifdef CAN_ERR_CRTL_ACTIVE
        if ((d1 & CAN_ERR_CRTL_ACTIVE) != 0u)
        {
            ev |= SCARA_SOCKETCAN_EV_ACTIVE;
        }
#endif
    }
    return ev;
}

int scara_socketcan_recv(scara_socketcan_t *s, scara_frame_t *f, uint64_t *t_us, unsigned *events)
{
    struct can_frame cf;
    char ctrl[CMSG_SPACE(sizeof(uint32_t)) + CMSG_SPACE(sizeof(struct timespec)) + 64];
    struct iovec iov = {&cf, sizeof cf};
    struct msghdr msg;
    memset(&msg, 0, sizeof msg);
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl;
    msg.msg_controllen = sizeof ctrl;
    *events = 0u;
    const ssize_t n = recvmsg(s->fd, &msg, MSG_DONTWAIT);
    if (n < 0)
    {
        return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : -1;
    }
    if (n != (ssize_t)sizeof cf)
    {
        return 0; /* not a classic frame (the interface is classic CAN, mtu 16) */
    }
    uint64_t t = scara_socketcan_mono_us();
    for (struct cmsghdr *cm = CMSG_FIRSTHDR(&msg); cm != NULL; cm = CMSG_NXTHDR(&msg, cm))
    {
        if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SO_RXQ_OVFL)
        {
            uint32_t drops;
            memcpy(&drops, CMSG_DATA(cm), sizeof drops);
            if (drops != s->rx_drops)
            {
                s->rx_drops = drops;
                *events |= SCARA_SOCKETCAN_EV_RX_OVERFLOW;
            }
        }
        else if (cm->cmsg_level == SOL_SOCKET && cm->cmsg_type == SCM_TIMESTAMPNS)
        {
            /* the stamp is CLOCK_REALTIME: carry its age over to the monotonic clock */
            struct timespec rt, now_rt;
            memcpy(&rt, CMSG_DATA(cm), sizeof rt);
            clock_gettime(CLOCK_REALTIME, &now_rt);
            const int64_t age = ((int64_t)now_rt.tv_sec - (int64_t)rt.tv_sec) * 1000000 +
                                ((int64_t)now_rt.tv_nsec - (int64_t)rt.tv_nsec) / 1000;
            if (age >= 0 && age < 1000000)
            {
                t -= (uint64_t)age;
            }
        }
    }
    memset(f, 0, sizeof *f);
    *t_us = t;
    if ((cf.can_id & CAN_ERR_FLAG) != 0u)
    {
        s->err_frames++;
        f->id = cf.can_id & CAN_ERR_MASK;
        f->flags = SCARA_FRAME_ERR;
        f->len = 8u;
        memcpy(f->data, cf.data, 8u);
        *events |= decode_error(&cf);
        return 1;
    }
    const bool eff = (cf.can_id & CAN_EFF_FLAG) != 0u;
    f->id = cf.can_id & (eff ? CAN_EFF_MASK : CAN_SFF_MASK);
    f->flags =
        (uint8_t)((eff ? SCARA_FRAME_EFF : 0u) | ((cf.can_id & CAN_RTR_FLAG) != 0u ? SCARA_FRAME_RTR : 0u));
    f->len = cf.len > 8u ? 8u : cf.len;
    memcpy(f->data, cf.data, f->len);
    return 1;
}

int scara_socketcan_send(scara_socketcan_t *s, const scara_frame_t *f)
{
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.len = f->len > 8u ? 8u : f->len;
    memcpy(cf.data, f->data, cf.len);
    const ssize_t n = write(s->fd, &cf, sizeof cf);
    if (n == (ssize_t)sizeof cf)
    {
        return 0;
    }
    return n < 0 ? errno : EIO;
}

void scara_socketcan_close(scara_socketcan_t *s)
{
    if (s->fd >= 0)
    {
        close(s->fd);
        s->fd = -1;
    }
}
