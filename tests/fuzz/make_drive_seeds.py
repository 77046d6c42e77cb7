#!/usr/bin/env python3
"""Writes tests/fuzz/seeds-drive/: the seed programs of fuzz_drive_frames.c, one per path the
fuzzer must reach from the start (the op codes are that harness's: byte & 15 selects the op).

    python3 tests/fuzz/make_drive_seeds.py   (rewrites the folder; the files are committed)
"""
import struct
from pathlib import Path

from scara_ref import vtab

TICK, JUMP, BUS, VALID, HB, PLAY, CORRUPT = 6, 9, 10, 11, 12, 13, 14
NMT, CTRL_ALL, HOST_HB, CTRL1, DATA1 = 0, 1, 2, 3, 4  # frame op: (index << 4) | 0..5
BUS_ACTIVE, BUS_PASSIVE, BUS_OFF, BUS_RX_OVERFLOW = 0, 1, 2, 3


def frame(index, data):
    return bytes([index << 4, len(data)]) + bytes(data).ljust(8, b"\0")


def bus(ev):
    return bytes([BUS | (ev << 4)])


PLAYED = bytes([TICK, VALID, 0xFF]) + bytes([PLAY]) * 4  # 48 samples: played to DONE
# the harness's table (setup_once): its joint CRC, for an ARM built here
N = 48
COL = [(k * 97 % 2001) - 1000 for k in range(N)]
JOINT_CRC = vtab.crc32c(struct.pack(f"<{N}h", *COL))
ARM_AGAIN = frame(CTRL1, [18, 2, *struct.pack("<I", JOINT_CRC), 0x42, 0x42])
SEEDS = {
    "valid_run_to_done": PLAYED,
    "valid_run_replayed": PLAYED + bytes([VALID, 0xFF]) + bytes([PLAY]) * 4,
    "partial_upload_incomplete_commit": bytes([TICK, VALID, 0x40]) + bytes([TICK]) * 3,
    "partial_upload_times_out": bytes([TICK, VALID, 0x40]) + bytes([JUMP, 0xFF]) * 5,
    # the first upload has session id 2 (tag 2): segment 0 again, with other bytes
    "conflicting_duplicate": bytes([TICK, VALID, 0x40])
    + frame(DATA1, [0x00, 0x80, 1, 2, 3, 4, 5, 6]),
    # found by the fuzzer: an upload in progress (session 34, tag 2) takes the DATA of a BEGIN
    # refused for its joint (session 2, tag 2 too), and fails its header check (length 162)
    "refused_begin_shares_the_tag": bytes([TICK]) + frame(CTRL1, [16, 34, 162, 0, 0, 0, 16, 0])
    + bytes([CORRUPT, 6, 0]),
    # found by the fuzzer: the same, the upload in progress opened with the session id (2) and
    # length of the refused BEGIN's: it takes the good table and loads it
    "refused_begin_same_session_loads": bytes([TICK]) + frame(CTRL1, [16, 2, 160, 0, 0, 0, 16, 0])
    + bytes([CORRUPT, 6, 0]),
    # found by the fuzzer (a drive defect, fixed): that refused BEGIN, having the session's id
    # and length, was taken for a repeat and never answered WRONG_JOINT (the jump makes the
    # harness's p_send accept, so the answer is checked)
    "begin_for_another_joint_is_no_repeat": bytes([TICK, JUMP, 1])
    + frame(CTRL1, [16, 2, 160, 0, 0, 0, 16, 0]) + bytes([CORRUPT, 6, 0]),
    "host_heartbeat_lost_while_armed": PLAYED + ARM_AGAIN + bytes([TICK]) * 80,
    "halt_while_running": bytes([TICK, VALID, 0xFF, PLAY, BUS | (4 << 4), PLAY]),
    "abort_while_running": bytes([TICK, VALID, 0xFF, PLAY]) + frame(NMT, [2, 0]) + bytes([PLAY]),
    "abort_then_clear": bytes([TICK, VALID, 0xFF, PLAY]) + frame(NMT, [2, 0]) + bytes([HB])
    + frame(CTRL1, [21, 0, 0, 0, 0, 0, 0, 0]) + bytes([PLAY]),
    "start_repeated": bytes([TICK, VALID, 0xFF, TICK])
    + frame(CTRL_ALL, [19, 0, 0x42, 0x42, 0xE8, 0x03, 0, 0]) + bytes([PLAY]),
    "start_wrong_token": bytes([TICK, VALID, 0x00])
    + frame(CTRL_ALL, [19, 0, 0x41, 0x42, 0xE8, 0x03, 0, 0]) + bytes([PLAY]),
    "log_records_on": bytes([TICK]) + frame(CTRL1, [25, 0, 1, 1, 0, 0, 0, 0]) + PLAYED[1:],
    "query_counters": bytes([TICK]) + frame(CTRL1, [22, 0, 1, 0, 0, 0, 0, 0]) + bytes([TICK] * 3),
    "bus_off_running_then_recovery": bytes([TICK, VALID, 0xFF, PLAY]) + bus(BUS_OFF)
    + bytes([PLAY]) + bus(BUS_ACTIVE) + bytes([HB]) + frame(CTRL1, [21, 0, 0, 0, 0, 0, 0, 0]),
    "error_passive_running": bytes([TICK, VALID, 0xFF, PLAY]) + bus(BUS_PASSIVE) + bytes([PLAY] * 3),
    "rx_overflow_running": bytes([TICK, VALID, 0xFF, PLAY]) + bus(BUS_RX_OVERFLOW) + bytes([PLAY]),
    "missed_tick_running": bytes([TICK, VALID, 0xFF, PLAY, JUMP, 3, PLAY]),
    "wrong_length_frames": bytes([TICK]) + frame(HOST_HB, [1, 2, 3])[:2] + bytes([1, 2, 3])
    + bytes([0x80 | (DATA1 << 4), 9]) + bytes(8),
}
for kind, name in enumerate(["period", "lsb_over_limit", "sample_over_max_abs",
                             "sample_under_stale_crc", "commit_crc", "length_mismatch",
                             "wrong_joint", "reserved_byte"]):
    SEEDS[f"corrupt_{name}"] = bytes([TICK, CORRUPT, kind, 0x11, VALID, 0xFF, PLAY])

out = Path(__file__).resolve().parent / "seeds-drive"
out.mkdir(exist_ok=True)
for old in out.iterdir():
    old.unlink()
for name, data in SEEDS.items():
    (out / name).write_bytes(data)
print(f"{len(SEEDS)} seeds in {out}")
