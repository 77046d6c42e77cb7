"""Shared Python helpers for the CAN tools: the DBC, CRC-32C and the .vtab reader/writer.

Everything protocol-related comes from firmware/protocol/scara_can.dbc through cantools;
this module only adds the table format (lib/vtab/README.md) and the CRC.
"""
from __future__ import annotations

import struct
from pathlib import Path

import cantools

REPO = Path(__file__).resolve().parents[2]
DBC_PATH = REPO / "firmware" / "protocol" / "scara_can.dbc"
HEADER_SIZE = 64
SEG_BYTES = 6


def load_dbc(path: Path | str = DBC_PATH):
    return cantools.database.load_file(str(path), strict=True)


def _crc_table():
    t = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ (0x82F63B78 if c & 1 else 0)
        t.append(c)
    return t


_T = _crc_table()


def crc32c(data: bytes, crc: int = 0) -> int:
    """CRC-32C (Castagnoli), chainable like scara_crc32c()."""
    c = crc ^ 0xFFFFFFFF
    for b in data:
        c = _T[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def write_vtab(path, columns, period_ns=1_000_000, lsb_uv=1000):
    """Write a version-1 table: columns = list of per-joint int sample lists (same length)."""
    nj, n = len(columns), len(columns[0])
    lsb = [lsb_uv if j < nj else 0 for j in range(3)]
    blocks = [struct.pack(f"<{n}h", *col) for col in columns]
    crcs = [crc32c(b) for b in blocks] + [0] * (3 - nj)
    mx = [max(abs(v) for v in col) for col in columns] + [0] * (3 - nj)
    hdr = b"VTAB" + struct.pack("<HHBBHII", 1, 64, nj, 1, 0, n, period_ns)
    hdr += struct.pack("<3I", *lsb) + struct.pack("<3I", *crcs) + struct.pack("<3h", *mx)
    hdr += bytes(64 - len(hdr))
    body = hdr + b"".join(blocks)
    Path(path).write_bytes(body + struct.pack("<I", crc32c(body)))


def read_vtab(path):
    """Return (header dict, list of per-joint sample lists); raises ValueError if invalid."""
    raw = Path(path).read_bytes()
    if raw[:4] != b"VTAB" or len(raw) < HEADER_SIZE + 4:
        raise ValueError("not a VTAB file")
    version, hsize, nj, fmt, flags, n, period_ns = struct.unpack_from("<HHBBHII", raw, 4)
    lsb = struct.unpack_from("<3I", raw, 20)
    jcrc = struct.unpack_from("<3I", raw, 32)
    if version != 1 or hsize != 64 or fmt != 1 or len(raw) != 64 + 2 * nj * n + 4:
        raise ValueError("unsupported or truncated table")
    if crc32c(raw[:-4]) != struct.unpack_from("<I", raw, len(raw) - 4)[0]:
        raise ValueError("file CRC mismatch")
    cols = [list(struct.unpack_from(f"<{n}h", raw, 64 + 2 * j * n)) for j in range(nj)]
    hdr = dict(n_joints=nj, n_samples=n, period_ns=period_ns, lsb_uv=lsb, joint_crc=jcrc,
               raw_header=raw[:64])
    return hdr, cols


def joint_blob(path, joint):
    """The upload blob of one joint: the 64-byte header + that joint's sample bytes."""
    hdr, cols = read_vtab(path)
    samples = struct.pack(f"<{hdr['n_samples']}h", *cols[joint])
    return hdr["raw_header"] + samples, hdr["joint_crc"][joint], hdr


def test_columns(n_joints, n_samples):
    """The deterministic test pattern (same as tests/firmware/fw_sim.c sim_make_table)."""
    cols = []
    for j in range(n_joints):
        col = []
        for k in range(n_samples):
            v = (k * (37 + 11 * j) + 977 * j) % 40001 - 20000
            if k == 0 or k + 1 == n_samples:
                v = 0
            col.append(v)
        cols.append(col)
    return cols
