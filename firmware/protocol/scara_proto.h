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

#define SCARA_PROTO_VERSION 1u
#define SCARA_PROTO_DBC_NODES 4u /* per-node copies in the DBC: nodes 1..4 */
#define SCARA_PROTO_MAX_NODE 126u
#define SCARA_PROTO_HOST_NODE 127u

/* ---- identifiers: ID = function << 7 | node (11-bit, CANopen-shaped) -------------------- */
#define SCARA_PROTO_ID_NMT SCARA_CAN_NMT_FRAME_ID             /* 0x000 ABORT / reset */
#define SCARA_PROTO_ID_CTRL_ALL SCARA_CAN_CTRL_ALL_FRAME_ID   /* 0x200 broadcast CTRL */
#define SCARA_PROTO_ID_HOST_HB SCARA_CAN_HOST_HB_FRAME_ID     /* 0x77F host heartbeat */
#define SCARA_PROTO_FN_EMCY (SCARA_CAN_EMCY_N1_FRAME_ID - 1u)     /* 0x080 + n */
#define SCARA_PROTO_FN_STATUS (SCARA_CAN_STATUS_N1_FRAME_ID - 1u) /* 0x180 + n */
#define SCARA_PROTO_FN_CTRL (SCARA_CAN_CTRL_N1_FRAME_ID - 1u)     /* 0x200 + n */
#define SCARA_PROTO_FN_DATA (SCARA_CAN_DATA_N1_FRAME_ID - 1u)     /* 0x280 + n */
#define SCARA_PROTO_FN_HB (SCARA_CAN_HB_N1_FRAME_ID - 1u)         /* 0x700 + n */
#define SCARA_PROTO_NODE_MASK 0x7Fu
#define SCARA_PROTO_FN_MASK 0x780u

/* Exact payload lengths (cantools' unpack only checks "at least"; we check "exactly"). */
#define SCARA_PROTO_LEN_NMT SCARA_CAN_NMT_LENGTH
#define SCARA_PROTO_LEN_HOST_HB SCARA_CAN_HOST_HB_LENGTH
#define SCARA_PROTO_LEN_CTRL SCARA_CAN_CTRL_N1_LENGTH
#define SCARA_PROTO_LEN_DATA SCARA_CAN_DATA_N1_LENGTH
#define SCARA_PROTO_LEN_STATUS SCARA_CAN_STATUS_N1_LENGTH
#define SCARA_PROTO_LEN_EMCY SCARA_CAN_EMCY_N1_LENGTH
#define SCARA_PROTO_LEN_HB SCARA_CAN_HB_N1_LENGTH

/* Bytes of upload blob per DATA frame (Data:48 in the DBC). */
#define SCARA_PROTO_SEG_BYTES 6u
/* Seg is 14 bits: at most 16384 segments, 98304 bytes per upload. */
#define SCARA_PROTO_MAX_SEGS 16384u

/* ---- layouts: the node-1 generated types and functions serve every node ----------------- */
typedef struct scara_can_nmt_t scara_proto_nmt_t;
typedef struct scara_can_host_hb_t scara_proto_host_hb_t;
typedef struct scara_can_ctrl_n1_t scara_proto_ctrl_t;
typedef struct scara_can_data_n1_t scara_proto_data_t;
typedef struct scara_can_status_n1_t scara_proto_status_t;
typedef struct scara_can_emcy_n1_t scara_proto_emcy_t;
typedef struct scara_can_hb_n1_t scara_proto_hb_t;
#define scara_proto_nmt_pack scara_can_nmt_pack
#define scara_proto_nmt_unpack scara_can_nmt_unpack
#define scara_proto_host_hb_pack scara_can_host_hb_pack
#define scara_proto_host_hb_unpack scara_can_host_hb_unpack
#define scara_proto_ctrl_pack scara_can_ctrl_n1_pack
#define scara_proto_ctrl_unpack scara_can_ctrl_n1_unpack
#define scara_proto_data_pack scara_can_data_n1_pack
#define scara_proto_data_unpack scara_can_data_n1_unpack
#define scara_proto_status_pack scara_can_status_n1_pack
#define scara_proto_status_unpack scara_can_status_n1_unpack
#define scara_proto_emcy_pack scara_can_emcy_n1_pack
#define scara_proto_emcy_unpack scara_can_emcy_n1_unpack
#define scara_proto_hb_pack scara_can_hb_n1_pack
#define scara_proto_hb_unpack scara_can_hb_n1_unpack

/* ---- named values (DBC VAL_ tables) ------------------------------------------------------ */
#define SCARA_NMT_ABORT SCARA_CAN_NMT_NMT_CMD_ABORT_CHOICE
#define SCARA_NMT_RESET SCARA_CAN_NMT_NMT_CMD_RESET_NODE_CHOICE

#define SCARA_OP_BEGIN SCARA_CAN_CTRL_N1_OPCODE_BEGIN_CHOICE
#define SCARA_OP_COMMIT SCARA_CAN_CTRL_N1_OPCODE_COMMIT_CHOICE
#define SCARA_OP_ARM SCARA_CAN_CTRL_N1_OPCODE_ARM_CHOICE
#define SCARA_OP_START SCARA_CAN_CTRL_N1_OPCODE_START_CHOICE
#define SCARA_OP_STOP SCARA_CAN_CTRL_N1_OPCODE_STOP_CHOICE
#define SCARA_OP_CLEAR_FAULT SCARA_CAN_CTRL_N1_OPCODE_CLEAR_FAULT_CHOICE
#define SCARA_OP_QUERY SCARA_CAN_CTRL_N1_OPCODE_QUERY_CHOICE
#define SCARA_OP_ACK_REQ SCARA_CAN_CTRL_N1_OPCODE_ACK_REQ_CHOICE
#define SCARA_OP_CANCEL SCARA_CAN_CTRL_N1_OPCODE_CANCEL_CHOICE

#define SCARA_KIND_UPLOAD_ACK SCARA_CAN_STATUS_N1_KIND_UPLOAD_ACK_CHOICE
#define SCARA_KIND_LOADED SCARA_CAN_STATUS_N1_KIND_LOADED_CHOICE
#define SCARA_KIND_RUN SCARA_CAN_STATUS_N1_KIND_RUN_CHOICE
#define SCARA_KIND_DONE SCARA_CAN_STATUS_N1_KIND_DONE_CHOICE
#define SCARA_KIND_INFO SCARA_CAN_STATUS_N1_KIND_INFO_CHOICE
#define SCARA_KIND_COUNTER SCARA_CAN_STATUS_N1_KIND_COUNTER_CHOICE
#define SCARA_KIND_ERR SCARA_CAN_STATUS_N1_KIND_ERR_CHOICE

/* Drive states (HB State, *State signals). */
#define SCARA_ST_BOOT SCARA_CAN_HB_N1_STATE_BOOT_CHOICE
#define SCARA_ST_IDLE SCARA_CAN_HB_N1_STATE_IDLE_CHOICE
#define SCARA_ST_LOADING SCARA_CAN_HB_N1_STATE_LOADING_CHOICE
#define SCARA_ST_LOADED SCARA_CAN_HB_N1_STATE_LOADED_CHOICE
#define SCARA_ST_ARMED SCARA_CAN_HB_N1_STATE_ARMED_CHOICE
#define SCARA_ST_RUNNING SCARA_CAN_HB_N1_STATE_RUNNING_CHOICE
#define SCARA_ST_DONE SCARA_CAN_HB_N1_STATE_DONE_CHOICE
#define SCARA_ST_FAULT SCARA_CAN_HB_N1_STATE_FAULT_CHOICE

/* ERR codes (STATUS kind ERR, ErrCode). */
#define SCARA_ERR_BAD_STATE SCARA_CAN_STATUS_N1_ERR_CODE_BAD_STATE_CHOICE
#define SCARA_ERR_BAD_SID SCARA_CAN_STATUS_N1_ERR_CODE_BAD_SID_CHOICE
#define SCARA_ERR_TOO_BIG SCARA_CAN_STATUS_N1_ERR_CODE_TOO_BIG_CHOICE
#define SCARA_ERR_CRC_MISMATCH SCARA_CAN_STATUS_N1_ERR_CODE_CRC_MISMATCH_CHOICE
#define SCARA_ERR_INCOMPLETE SCARA_CAN_STATUS_N1_ERR_CODE_INCOMPLETE_CHOICE
#define SCARA_ERR_BAD_HEADER SCARA_CAN_STATUS_N1_ERR_CODE_BAD_HEADER_CHOICE
#define SCARA_ERR_WRONG_JOINT SCARA_CAN_STATUS_N1_ERR_CODE_WRONG_JOINT_CHOICE
#define SCARA_ERR_LIMIT SCARA_CAN_STATUS_N1_ERR_CODE_LIMIT_CHOICE
#define SCARA_ERR_CONFLICTING_DUP SCARA_CAN_STATUS_N1_ERR_CODE_CONFLICTING_DUP_CHOICE
#define SCARA_ERR_TIMEOUT SCARA_CAN_STATUS_N1_ERR_CODE_TIMEOUT_CHOICE
#define SCARA_ERR_NOT_ALIVE SCARA_CAN_STATUS_N1_ERR_CODE_NOT_ALIVE_CHOICE
#define SCARA_ERR_FAULTED SCARA_CAN_STATUS_N1_ERR_CODE_FAULTED_CHOICE
#define SCARA_ERR_BAD_CRC SCARA_CAN_STATUS_N1_ERR_CODE_BAD_CRC_CHOICE

/* UPLOAD_ACK AckFlags bits. */
#define SCARA_ACK_F_NACK 0x01u     /* a gap was seen: resend from AckNextSeg (go-back-N) */
#define SCARA_ACK_F_COMPLETE 0x02u /* every segment is in */
#define SCARA_ACK_F_REPLY 0x04u    /* answer to ACK_REQ or to a repeated BEGIN */

/* HB Flags bits. */
#define SCARA_HB_F_FAULT 0x01u      /* a fault is latched (Fault = its code) */
#define SCARA_HB_F_HOST_ALIVE 0x02u /* the host heartbeat is being received */
#define SCARA_HB_F_LOADED 0x04u     /* a verified table is in RAM */
#define SCARA_HB_F_BUS_ERR 0x08u    /* the controller reported error passive since boot */

/* QUERY QueryWhat values. */
#define SCARA_QUERY_INFO 0u
#define SCARA_QUERY_COUNTERS 1u
#define SCARA_QUERY_RESULT 2u /* repeat the last LOADED or DONE */

/* Emergency codes (EMCY Code, HB Fault): CiA 301 classes where one fits. */
#define SCARA_EMCY_NONE 0x0000u
#define SCARA_EMCY_RX_OVERFLOW 0x8110u
#define SCARA_EMCY_ERROR_PASSIVE 0x8120u /* reported, not latched */
#define SCARA_EMCY_HB_LOST 0x8130u
#define SCARA_EMCY_BUS_OFF 0x8140u       /* sent again when the bus has recovered */
#define SCARA_EMCY_BAD_LENGTH 0x8210u    /* reported once per fault-free period */
#define SCARA_EMCY_MISSED_TICK 0xFF05u
#define SCARA_EMCY_ABORT 0xFF07u
#define SCARA_EMCY_HB_SEQUENCE 0xFF08u   /* host heartbeats lost (sequence gap) while active */
#define SCARA_EMCY_ENCODER 0x7305u       /* version-2 loop: the encoder cannot be read (CiA 402) */
#define SCARA_EMCY_FOLLOWING 0x8611u     /* version-2 loop: |reference - position| > e_max (CiA 402) */

#endif /* SCARA_PROTO_H */
