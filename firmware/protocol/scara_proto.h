/* scara_proto.h: the SCARA drive CAN protocol, version 1, as seen from C.
 *
 * Everything on the wire comes from firmware/protocol/scara_can.dbc: the frame layouts (via
 * the cantools-generated generated/scara_can.[ch]), the identifiers and the named values
 * (opcodes, status kinds, states, error codes are the DBC's VAL_ tables, which cantools emits
 * as *_CHOICE macros). This header only gives them protocol-level names and adds what a DBC
 * cannot say: the function/node split of the identifier and the emergency codes.
 *
 * The DBC holds one copy of each per-node message for nodes 1..SCARA_PROTO_DBC_NODES (as the
 * ODrive DBC does per axis); all copies share one layout, so C uses the node-1 pack/unpack
 * functions for every node and computes the identifier as function | node.
 * tests/py/test_can_dbc.py checks that the copies are identical.
 *
 * Byte order is little endian everywhere. Pure header: no heap, no stdio.
 */
#ifndef SCARA_PROTO_H
#define SCARA_PROTO_H

#include <stdint.h>

#include "generated/scara_can.h"

#define SCARA_PROTO_VERSION   1u
#define SCARA_PROTO_DBC_NODES 4u /* per-node copies in the DBC: nodes 1..4 */
#define SCARA_PROTO_MAX_NODE  126u
#define SCARA_PROTO_HOST_NODE 127u

/* ---- identifiers: ID = function << 7 | node (11-bit, CANopen-shaped) -------------------- */
#define SCARA_PROTO_ID_NMT      SCARA_CAN_NMT_FRAME_ID              /* 0x000 ABORT / reset */
#define SCARA_PROTO_ID_CTRL_ALL SCARA_CAN_CTRL_ALL_FRAME_ID         /* 0x200 broadcast CTRL */
#define SCARA_PROTO_ID_HOST_HB  SCARA_CAN_HOST_HB_FRAME_ID          /* 0x77F host heartbeat */
#define SCARA_PROTO_FN_EMCY     (SCARA_CAN_EMCY_N1_FRAME_ID - 1u)   /* 0x080 + n */
#define SCARA_PROTO_FN_STATUS   (SCARA_CAN_STATUS_N1_FRAME_ID - 1u) /* 0x180 + n */
#define SCARA_PROTO_FN_CTRL     (SCARA_CAN_CTRL_N1_FRAME_ID - 1u)   /* 0x200 + n */
#define SCARA_PROTO_FN_DATA     (SCARA_CAN_DATA_N1_FRAME_ID - 1u)   /* 0x280 + n */
#define SCARA_PROTO_FN_LOG      (SCARA_CAN_LOG_N1_FRAME_ID - 1u)    /* 0x380 + n */
#define SCARA_PROTO_FN_HB       (SCARA_CAN_HB_N1_FRAME_ID - 1u)     /* 0x700 + n */
#define SCARA_PROTO_NODE_MASK   0x7Fu
#define SCARA_PROTO_FN_MASK     0x780u

/* Exact payload lengths (cantools' unpack only checks "at least"; we check "exactly"). */
#define SCARA_PROTO_LEN_NMT     SCARA_CAN_NMT_LENGTH
#define SCARA_PROTO_LEN_HOST_HB SCARA_CAN_HOST_HB_LENGTH
#define SCARA_PROTO_LEN_CTRL    SCARA_CAN_CTRL_N1_LENGTH
#define SCARA_PROTO_LEN_DATA    SCARA_CAN_DATA_N1_LENGTH
#define SCARA_PROTO_LEN_STATUS  SCARA_CAN_STATUS_N1_LENGTH
#define SCARA_PROTO_LEN_EMCY    SCARA_CAN_EMCY_N1_LENGTH
#define SCARA_PROTO_LEN_HB      SCARA_CAN_HB_N1_LENGTH
#define SCARA_PROTO_LEN_LOG     SCARA_CAN_LOG_N1_LENGTH

/* Periods of the cyclic frames (the DBC's GenMsgCycleTime, in microseconds). */
#define SCARA_PROTO_HOST_HB_PERIOD_US (1000u * SCARA_CAN_HOST_HB_CYCLE_TIME_MS)
#define SCARA_PROTO_HB_IDLE_PERIOD_US (1000u * SCARA_CAN_HB_N1_CYCLE_TIME_MS)

/* Bytes of upload blob per DATA frame (Data:48 in the DBC). */
#define SCARA_PROTO_SEG_BYTES 6u
/* Seg is 14 bits: at most 16384 segments, 98304 bytes per upload. */
#define SCARA_PROTO_MAX_SEGS  16384u

/* ---- layouts: the node-1 generated types and functions serve every node ----------------- */
typedef struct scara_can_nmt_t scara_proto_nmt_t;
typedef struct scara_can_host_hb_t scara_proto_host_hb_t;
typedef struct scara_can_ctrl_n1_t scara_proto_ctrl_t;
typedef struct scara_can_data_n1_t scara_proto_data_t;
typedef struct scara_can_status_n1_t scara_proto_status_t;
typedef struct scara_can_emcy_n1_t scara_proto_emcy_t;
typedef struct scara_can_hb_n1_t scara_proto_hb_t;
typedef struct scara_can_log_n1_t scara_proto_log_t;
#define scara_proto_nmt_pack       scara_can_nmt_pack
#define scara_proto_nmt_unpack     scara_can_nmt_unpack
#define scara_proto_host_hb_pack   scara_can_host_hb_pack
#define scara_proto_host_hb_unpack scara_can_host_hb_unpack
#define scara_proto_ctrl_pack      scara_can_ctrl_n1_pack
#define scara_proto_ctrl_unpack    scara_can_ctrl_n1_unpack
#define scara_proto_data_pack      scara_can_data_n1_pack
#define scara_proto_data_unpack    scara_can_data_n1_unpack
#define scara_proto_status_pack    scara_can_status_n1_pack
#define scara_proto_status_unpack  scara_can_status_n1_unpack
#define scara_proto_emcy_pack      scara_can_emcy_n1_pack
#define scara_proto_emcy_unpack    scara_can_emcy_n1_unpack
#define scara_proto_hb_pack        scara_can_hb_n1_pack
#define scara_proto_hb_unpack      scara_can_hb_n1_unpack
#define scara_proto_log_pack       scara_can_log_n1_pack
#define scara_proto_log_unpack     scara_can_log_n1_unpack

/* ---- named values (DBC VAL_ tables) ------------------------------------------------------ */
#define SCARA_NMT_ABORT SCARA_CAN_NMT_NMT_CMD_ABORT_CHOICE
#define SCARA_NMT_RESET SCARA_CAN_NMT_NMT_CMD_RESET_NODE_CHOICE

#define SCARA_OP_BEGIN       SCARA_CAN_CTRL_N1_OPCODE_BEGIN_CHOICE
#define SCARA_OP_COMMIT      SCARA_CAN_CTRL_N1_OPCODE_COMMIT_CHOICE
#define SCARA_OP_ARM         SCARA_CAN_CTRL_N1_OPCODE_ARM_CHOICE
#define SCARA_OP_START       SCARA_CAN_CTRL_N1_OPCODE_START_CHOICE
#define SCARA_OP_STOP        SCARA_CAN_CTRL_N1_OPCODE_STOP_CHOICE
#define SCARA_OP_CLEAR_FAULT SCARA_CAN_CTRL_N1_OPCODE_CLEAR_FAULT_CHOICE
#define SCARA_OP_QUERY       SCARA_CAN_CTRL_N1_OPCODE_QUERY_CHOICE
#define SCARA_OP_ACK_REQ     SCARA_CAN_CTRL_N1_OPCODE_ACK_REQ_CHOICE
#define SCARA_OP_CANCEL      SCARA_CAN_CTRL_N1_OPCODE_CANCEL_CHOICE
#define SCARA_OP_LOG         SCARA_CAN_CTRL_N1_OPCODE_LOG_CHOICE

#define SCARA_KIND_UPLOAD_ACK SCARA_CAN_STATUS_N1_KIND_UPLOAD_ACK_CHOICE
#define SCARA_KIND_LOADED     SCARA_CAN_STATUS_N1_KIND_LOADED_CHOICE
#define SCARA_KIND_RUN        SCARA_CAN_STATUS_N1_KIND_RUN_CHOICE
#define SCARA_KIND_DONE       SCARA_CAN_STATUS_N1_KIND_DONE_CHOICE
#define SCARA_KIND_INFO       SCARA_CAN_STATUS_N1_KIND_INFO_CHOICE
#define SCARA_KIND_COUNTER    SCARA_CAN_STATUS_N1_KIND_COUNTER_CHOICE
#define SCARA_KIND_ERR        SCARA_CAN_STATUS_N1_KIND_ERR_CHOICE

/* Drive states (HB State, *State signals). */
#define SCARA_ST_BOOT    SCARA_CAN_HB_N1_STATE_BOOT_CHOICE
#define SCARA_ST_IDLE    SCARA_CAN_HB_N1_STATE_IDLE_CHOICE
#define SCARA_ST_LOADING SCARA_CAN_HB_N1_STATE_LOADING_CHOICE
#define SCARA_ST_LOADED  SCARA_CAN_HB_N1_STATE_LOADED_CHOICE
#define SCARA_ST_ARMED   SCARA_CAN_HB_N1_STATE_ARMED_CHOICE
#define SCARA_ST_RUNNING SCARA_CAN_HB_N1_STATE_RUNNING_CHOICE
#define SCARA_ST_DONE    SCARA_CAN_HB_N1_STATE_DONE_CHOICE
#define SCARA_ST_FAULT   SCARA_CAN_HB_N1_STATE_FAULT_CHOICE

/* ERR codes (STATUS kind ERR, ErrCode). */
#define SCARA_ERR_BAD_STATE       SCARA_CAN_STATUS_N1_ERR_CODE_BAD_STATE_CHOICE
#define SCARA_ERR_BAD_SID         SCARA_CAN_STATUS_N1_ERR_CODE_BAD_SID_CHOICE
#define SCARA_ERR_TOO_BIG         SCARA_CAN_STATUS_N1_ERR_CODE_TOO_BIG_CHOICE
#define SCARA_ERR_CRC_MISMATCH    SCARA_CAN_STATUS_N1_ERR_CODE_CRC_MISMATCH_CHOICE
#define SCARA_ERR_INCOMPLETE      SCARA_CAN_STATUS_N1_ERR_CODE_INCOMPLETE_CHOICE
#define SCARA_ERR_BAD_HEADER      SCARA_CAN_STATUS_N1_ERR_CODE_BAD_HEADER_CHOICE
#define SCARA_ERR_WRONG_JOINT     SCARA_CAN_STATUS_N1_ERR_CODE_WRONG_JOINT_CHOICE
#define SCARA_ERR_LIMIT           SCARA_CAN_STATUS_N1_ERR_CODE_LIMIT_CHOICE
#define SCARA_ERR_CONFLICTING_DUP SCARA_CAN_STATUS_N1_ERR_CODE_CONFLICTING_DUP_CHOICE
#define SCARA_ERR_TIMEOUT         SCARA_CAN_STATUS_N1_ERR_CODE_TIMEOUT_CHOICE
#define SCARA_ERR_NOT_ALIVE       SCARA_CAN_STATUS_N1_ERR_CODE_NOT_ALIVE_CHOICE
#define SCARA_ERR_FAULTED         SCARA_CAN_STATUS_N1_ERR_CODE_FAULTED_CHOICE
#define SCARA_ERR_BAD_CRC         SCARA_CAN_STATUS_N1_ERR_CODE_BAD_CRC_CHOICE
#define SCARA_ERR_BAD_TOKEN       SCARA_CAN_STATUS_N1_ERR_CODE_BAD_TOKEN_CHOICE

/* Host states (HOST_HB HostState). */
#define SCARA_HOST_ST_UPLOAD SCARA_CAN_HOST_HB_HOST_STATE_UPLOAD_CHOICE
#define SCARA_HOST_ST_ARM    SCARA_CAN_HOST_HB_HOST_STATE_ARM_CHOICE
#define SCARA_HOST_ST_RUN    SCARA_CAN_HOST_HB_HOST_STATE_RUN_CHOICE
#define SCARA_HOST_ST_END    SCARA_CAN_HOST_HB_HOST_STATE_END_CHOICE

/* QUERY QueryWhat values. */
#define SCARA_QUERY_INFO     0u
#define SCARA_QUERY_COUNTERS 1u
#define SCARA_QUERY_RESULT   2u /* repeat the last LOADED or DONE */

/* Emergency codes (EMCY Code, HB Fault; CiA 301 classes where one fits). */
#define SCARA_EMCY_NONE          SCARA_CAN_EMCY_N1_CODE_NONE_CHOICE
#define SCARA_EMCY_RX_OVERFLOW   SCARA_CAN_EMCY_N1_CODE_RX_OVERFLOW_CHOICE   /* 0x8110 */
#define SCARA_EMCY_ERROR_PASSIVE SCARA_CAN_EMCY_N1_CODE_ERROR_PASSIVE_CHOICE /* 0x8120, reported only */
#define SCARA_EMCY_HB_LOST       SCARA_CAN_EMCY_N1_CODE_HB_LOST_CHOICE       /* 0x8130 */
#define SCARA_EMCY_BUS_OFF       SCARA_CAN_EMCY_N1_CODE_BUS_OFF_CHOICE       /* 0x8140, again on recovery */
#define SCARA_EMCY_BAD_LENGTH    SCARA_CAN_EMCY_N1_CODE_BAD_LENGTH_CHOICE    /* 0x8210, once per period */
#define SCARA_EMCY_MISSED_TICK   SCARA_CAN_EMCY_N1_CODE_MISSED_TICK_CHOICE   /* 0xFF05 */
#define SCARA_EMCY_ABORT         SCARA_CAN_EMCY_N1_CODE_ABORT_CHOICE         /* 0xFF07 */
#define SCARA_EMCY_HALT          SCARA_CAN_EMCY_N1_CODE_HALT_CHOICE      /* 0xFF09, stopped by its own port */
#define SCARA_EMCY_ENCODER       SCARA_CAN_EMCY_N1_CODE_ENCODER_CHOICE   /* 0x7305, v2 loop: no reading */
#define SCARA_EMCY_FOLLOWING     SCARA_CAN_EMCY_N1_CODE_FOLLOWING_CHOICE /* 0x8611, v2: |e| > e_max */

#endif /* SCARA_PROTO_H */
