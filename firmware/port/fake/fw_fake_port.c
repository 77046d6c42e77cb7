/* fw_fake_port.c: the fake port of the drive-core fixtures (fw_fake_port.h). */
#include "fw_fake_port.h"

#include <string.h>

uint32_t fake_now_us(void *clock)
{
    return *(const uint32_t *)clock;
}

void fake_rx(scara_drive_t *drv, uint32_t id, const uint8_t *data, uint8_t len)
{
    scara_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = len;
    memcpy(f.data, data, len);
    scara_drive_rx(drv, &f);
}

void fake_ctrl(scara_drive_t *drv, uint32_t id, const scara_proto_ctrl_t *c)
{
    uint8_t b[8];
    scara_proto_ctrl_pack(b, c, 8);
    fake_rx(drv, id, b, 8);
}

void fake_host_hb(scara_drive_t *drv, uint8_t seq, uint16_t token)
{
    scara_proto_host_hb_t hb;
    uint8_t b[8];
    memset(&hb, 0, sizeof hb);
    hb.host_seq = seq;
    hb.host_token = token;
    scara_proto_host_hb_pack(b, &hb, 8);
    fake_rx(drv, SCARA_PROTO_ID_HOST_HB, b, SCARA_PROTO_LEN_HOST_HB);
}

void fake_data(scara_drive_t *drv, uint8_t node, uint16_t seg, uint8_t tag, const uint8_t *blob, uint32_t len)
{
    scara_proto_data_t m;
    uint8_t b[8];
    m.seg = seg;
    m.tag = tag;
    m.data = 0;
    for (uint32_t i = 0; i < SCARA_PROTO_SEG_BYTES && SCARA_PROTO_SEG_BYTES * seg + i < len; i++)
    {
        m.data |= (uint64_t)blob[SCARA_PROTO_SEG_BYTES * seg + i] << (8u * i);
    }
    scara_proto_data_pack(b, &m, 8);
    fake_rx(drv, SCARA_PROTO_FN_DATA | node, b, 8);
}
