"""Voltage tables, format `VTAB` versions 1 and 2 (lib/vtab/README.md), written from that spec
only.

It must accept and reject exactly the files the C reader (scara_vtab_check) does, and write
byte for byte what the C writer writes for the same volts, so the checks below follow the
README's "What a reader must reject" (and "Version 2") in its order.

    header, samples = read_vtab("move.vtab")     # samples: int16, shape (n_joints, n_samples)
    write_vtab("move.vtab", volts, period_s=1e-3) # volts: (n_joints, N) in V; 1 mV per LSB

Version 2 (feed-forward voltage, position reference, loop parameters per joint): decode_vtab
returns the same (header, samples) with header["loop"] (one dict per joint), header["dq"]
(int16 steps) and header["q"] (int64 absolute references, q_ref[k] = q0 + sum of steps);
encode_vtab2 / write_vtab2 write one.
"""

import struct
from pathlib import Path

import numpy as np

from .fileio import write_file

MAGIC = b"VTAB"
VERSION = 1
VERSION_2 = 2
HEADER_SIZE = 64
HEADER_SIZE_2 = 192
SAMPLE_FORMAT_INT16_DQ = 2
POSITION_MAX = 2**31 - 1  # positions are symmetric: |q| <= 2^31 - 1 LSB
SAFE_COAST, SAFE_HOLD = 0, 1
CRC_SIZE = 4
MAX_JOINTS = 3
MAX_SAMPLES = 600_000  # the C default of SCARA_VTAB_MAX_SAMPLES
SAMPLE_FORMAT_INT16 = 1
SAMPLE_MAX = 32767  # samples are symmetric: -32768 is never written and always rejected

# magic, version, header_size, n_joints, sample_format, flags, n_samples, period_ns,
# lsb_uv[3], joint_crc[3], max_abs[3]; then 14 reserved zero bytes (offsets 50..63).
_HEADER = struct.Struct("<4sHHBBHII3I3I3h")
_RESERVED = slice(50, 64)
assert _HEADER.size == 50

# Version 2: the first 20 bytes as version 1 (magic .. period_ns), reserved 20..31, three
# 48-byte joint slots from 32, reserved 176..187, the header CRC at 188.
_HEADER2_COMMON = struct.Struct("<4sHHBBHII")
# lsb_uv, joint_crc, max_abs, u_hold, u_sat_uv, q_lsb_p, q0, kp, ki, kd, tau_d, e_max,
# safe_state, 3 reserved bytes
_SLOT2 = struct.Struct("<IIhhIIifffffB3s")
_SLOT2_OFFSET, _SLOT2_SIZE = 32, 48
assert _HEADER2_COMMON.size == 20 and _SLOT2.size == _SLOT2_SIZE
_LOOP_KEYS = ("q_lsb_p", "q0", "u_sat_uv", "u_hold", "safe_state", "kp", "ki", "kd", "tau_d",
              "e_max")


class VtabError(ValueError):
    """A rejected table: `kind` is the C status it corresponds to ("format", "version",
    "truncated", "crc", "capacity"), and the message reads "NAME: reason"."""

    def __init__(self, name, kind, reason):
        super().__init__(f"{name}: {reason}")
        self.name, self.kind, self.reason = name, kind, reason


# ---- CRC-32C -------------------------------------------------------------------------------


def _crc_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc32c(data, crc=0):
    """CRC-32C (Castagnoli, reflected 0x82F63B78) of `data`, continuing from `crc` (0 to
    start), so crc32c(b, crc32c(a)) == crc32c(a + b). crc32c(b"123456789") == 0xE3069283."""
    table = _CRC_TABLE
    c = crc ^ 0xFFFFFFFF
    for byte in bytes(data):
        c = table[(c ^ byte) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


# ---- quantisation --------------------------------------------------------------------------


def quantize(volts, lsb_uv):
    """Round volts (any shape) to int16 steps of `lsb_uv` microvolts, as scara_vtab_quantize
    does: x = (v * 1e6) / lsb_uv in float64, nearest integer, ties away from zero.

    Returns (int16 array of the same shape, largest |q - x| in volts, at most half an LSB).
    Raises ValueError for NaN/inf or a value beyond +-32767 LSB (the first offending element,
    in C order, is named)."""
    lsb_uv = _check_lsb(lsb_uv)
    v = np.asarray(volts, dtype=np.float64)
    finite = np.isfinite(v)
    with np.errstate(over="ignore", invalid="ignore"):
        x = v * 1e6 / float(lsb_uv)
        q = np.trunc(x)
        frac = x - q  # exact: the fractional part of a double is a double
        q = q + (frac >= 0.5) - (frac <= -0.5)
        fits = np.abs(q) <= SAMPLE_MAX
    bad = ~finite | ~fits
    if bad.any():
        flat = int(np.flatnonzero(bad.ravel())[0])
        index = np.unravel_index(flat, v.shape)
        where = f"volts[{', '.join(str(int(i)) for i in index)}]" if v.ndim else "volts"
        value = float(v.ravel()[flat])
        if not np.isfinite(value):
            raise ValueError(f"{where} is {value}, not a finite voltage")
        limit = SAMPLE_MAX * lsb_uv * 1e-6
        raise ValueError(
            f"{where} = {value!r} V does not fit the table: at {lsb_uv} uV per LSB the range is "
            f"+-{limit:g} V"
        )
    err = float(np.max(np.abs(q - x))) * float(lsb_uv) * 1e-6 if q.size else 0.0
    return q.astype(np.int16), err


def quantize_position(q, q_lsb_p):
    """Round positions q (rad or m, any shape) to int32 steps of q_lsb_p * 1e-12, as
    scara_vtab_quantize_position does: x = (q * 1e12) / q_lsb_p in float64, nearest integer,
    ties away from zero, |x| <= 2^31 - 1. Returns (int64 array, largest |q - x| in rad)."""
    lsb = _check_lsb(q_lsb_p, "q_lsb_p")
    v = np.asarray(q, dtype=np.float64)
    if not np.isfinite(v).all():
        raise ValueError("positions must be finite")
    with np.errstate(over="ignore", invalid="ignore"):
        x = v * 1e12 / float(lsb)
        r = np.trunc(x)
        frac = x - r
        r = r + (frac >= 0.5) - (frac <= -0.5)
    if (np.abs(r) > POSITION_MAX).any():
        raise ValueError(f"a position does not fit int32 at {lsb} pico-units per LSB")
    err = float(np.max(np.abs(r - x))) * lsb * 1e-12 if r.size else 0.0
    return r.astype(np.int64), err


def _check_lsb(lsb_uv, what="lsb_uv"):
    if isinstance(lsb_uv, (bool, np.bool_)) or not isinstance(lsb_uv, (int, np.integer)):
        raise ValueError(f"{what} must be an integer, not {lsb_uv!r}")
    if not 1 <= int(lsb_uv) <= 0xFFFFFFFF:
        raise ValueError(f"{what} must be in 1..4294967295, not {lsb_uv}")
    return int(lsb_uv)


# ---- encoding ------------------------------------------------------------------------------


def encode_vtab(samples, period_ns, lsb_uv):
    """The bytes of a table: `samples` int (n_joints, n_samples) in -32767..32767, period in
    integer nanoseconds, `lsb_uv` one integer per joint. What scara_vtab_write produces."""
    s = np.asarray(samples)
    if s.ndim != 2 or not np.issubdtype(s.dtype, np.integer):
        raise ValueError("samples must be a 2-D integer array (n_joints, n_samples)")
    n_joints, n_samples = s.shape
    if not 1 <= n_joints <= MAX_JOINTS:
        raise ValueError(f"n_joints must be 1..{MAX_JOINTS}, not {n_joints}")
    if not 1 <= n_samples <= MAX_SAMPLES:
        raise ValueError(f"n_samples must be 1..{MAX_SAMPLES}, not {n_samples}")
    if s.min() < -SAMPLE_MAX or s.max() > SAMPLE_MAX:
        raise ValueError(f"samples must be in -{SAMPLE_MAX}..{SAMPLE_MAX}")
    if isinstance(period_ns, bool) or not isinstance(period_ns, (int, np.integer)):
        raise ValueError(f"period_ns must be an integer, not {period_ns!r}")
    if not 1 <= int(period_ns) <= 0xFFFFFFFF:
        raise ValueError(f"period_ns must be in 1..4294967295, not {period_ns}")
    lsb = [_check_lsb(x) for x in lsb_uv]
    if len(lsb) != n_joints:
        raise ValueError(f"lsb_uv needs {n_joints} values, got {len(lsb)}")

    body = s.astype("<i2").tobytes()  # joint-major: row j is joint j
    blocks = [body[2 * n_samples * j : 2 * n_samples * (j + 1)] for j in range(n_joints)]
    pad = [0] * (MAX_JOINTS - n_joints)
    header = _HEADER.pack(
        MAGIC,
        VERSION,
        HEADER_SIZE,
        n_joints,
        SAMPLE_FORMAT_INT16,
        0,
        n_samples,
        int(period_ns),
        *(lsb + pad),
        *([crc32c(b) for b in blocks] + pad),
        *([int(m) for m in np.abs(s.astype(np.int32)).max(axis=1)] + pad),
    ) + bytes(HEADER_SIZE - _HEADER.size)
    data = header + body
    return data + struct.pack("<I", crc32c(data))


def _check_size_and_crcs(data, n, header_size, record_bytes, n_joints, n_samples, joint_crc, noun, fail):
    """Both versions after their headers: the length the header implies, the file CRC, then
    each joint's CRC over its block of records (record_bytes each). Returns the file's size and CRC."""
    size = header_size + record_bytes * n_joints * n_samples + CRC_SIZE
    if n < size:
        fail("truncated", f"truncated: {n} bytes, the header says {size}")
    if n > size:
        extra = n - size
        fail("format", f"{extra} extra byte{'s' * (extra != 1)} after the end of the table "
             f"({size} bytes)")
    stored = struct.unpack_from("<I", data, size - CRC_SIZE)[0]
    computed = crc32c(data[: size - CRC_SIZE])
    if computed != stored:
        fail("crc", f"checksum mismatch: file CRC-32C is 0x{computed:08X}, "
             f"the table says 0x{stored:08X}")
    block = record_bytes * n_samples
    for j in range(n_joints):
        c = crc32c(data[header_size + block * j : header_size + block * (j + 1)])
        if c != joint_crc[j]:
            fail("crc", f"checksum mismatch: joint {j} {noun} have CRC-32C 0x{c:08X}, "
                 f"the header says 0x{joint_crc[j]:08X}")
    return size, stored


def decode_vtab(data, name="<bytes>"):
    """Check a whole table in memory, as scara_vtab_check does, and return (header, samples).

    header: dict with version, header_size, n_joints, sample_format, flags, n_samples,
    period_ns, lsb_uv, joint_crc, max_abs (lists of n_joints values), file_crc and size.
    samples: int16 array (n_joints, n_samples). Raises VtabError naming the first fault."""
    data = bytes(data)
    n = len(data)

    def fail(kind, reason):
        raise VtabError(name, kind, reason)

    if data[:4] != MAGIC[: min(n, 4)]:
        fail("format", 'not a voltage table (it does not start with "VTAB")')
    if n < HEADER_SIZE:
        fail("truncated", f"truncated: {n} bytes, shorter than the {HEADER_SIZE}-byte header")
    fields = _HEADER.unpack_from(data)
    version, header_size, n_joints, sample_format, flags, n_samples, period_ns = fields[1:8]
    lsb_uv, joint_crc, max_abs = fields[8:11], fields[11:14], fields[14:17]
    if version == VERSION_2:
        return _decode_v2(data, name, fail)
    if version != VERSION:
        fail("version", f"unsupported version {version} (this reader knows versions 1 and 2)")
    if header_size != HEADER_SIZE:
        fail("format", f"malformed header: header_size is {header_size}, not {HEADER_SIZE}")
    if sample_format != SAMPLE_FORMAT_INT16:
        fail("format", f"malformed header: sample_format is {sample_format}, not 1 (int16)")
    if flags != 0:
        fail("format", f"malformed header: flags are 0x{flags:04X}, not zero")
    if not 1 <= n_joints <= MAX_JOINTS:
        fail("format", f"malformed header: n_joints is {n_joints}, not 1..{MAX_JOINTS}")
    if n_samples == 0:
        fail("format", "malformed header: n_samples is zero")
    if period_ns == 0:
        fail("format", "malformed header: period_ns is zero")
    for j in range(MAX_JOINTS):
        if j < n_joints:
            if lsb_uv[j] == 0:
                fail("format", f"malformed header: zero lsb_uv of joint {j}")
            if max_abs[j] < 0:
                fail("format", f"malformed header: negative max_abs of joint {j}")
        elif lsb_uv[j] or joint_crc[j] or max_abs[j]:
            fail("format", f"malformed header: the slot of unused joint {j} is not zero")
    if any(data[_RESERVED]):
        fail("format", "malformed header: reserved bytes 50..63 are not zero")
    if n_samples > MAX_SAMPLES:
        fail("capacity", f"{n_samples} samples per joint, more than the maximum {MAX_SAMPLES}")

    size, stored = _check_size_and_crcs(data, n, HEADER_SIZE, 2, n_joints, n_samples, joint_crc,
                                        "samples", fail)
    samples = (
        np.frombuffer(data, dtype="<i2", count=n_joints * n_samples, offset=HEADER_SIZE)
        .reshape(n_joints, n_samples)
        .astype(np.int16)
    )
    magnitude = np.abs(samples.astype(np.int32))
    for j in range(n_joints):
        k = int(np.argmax(magnitude[j]))
        if magnitude[j, k] > max_abs[j]:
            fail("format", f"joint {j} sample {k} is {int(samples[j, k])}, "
                 f"beyond max_abs {max_abs[j]}")
    header = {
        "version": version,
        "header_size": header_size,
        "n_joints": n_joints,
        "sample_format": sample_format,
        "flags": flags,
        "n_samples": n_samples,
        "period_ns": period_ns,
        "lsb_uv": list(lsb_uv[:n_joints]),
        "joint_crc": list(joint_crc[:n_joints]),
        "max_abs": list(max_abs[:n_joints]),
        "file_crc": stored,
        "size": size,
    }
    return header, samples


# ---- version 2 -------------------------------------------------------------------------------


def _f32_nonneg_finite(bits):
    """Finite and >= 0 (-0.0 included), judged on the IEEE-754 binary32 bits."""
    return (bits & 0x7F800000) != 0x7F800000 and (bits == 0x80000000 or not bits & 0x80000000)


def _slot2_ok(raw):
    (lsb, _crc, max_abs, hold, sat, q_lsb, q0, *_gains, safe, reserved) = _SLOT2.unpack(raw)
    bits = struct.unpack("<5I", raw[24:44])
    return (lsb >= 1 and max_abs >= 0 and hold != -32768 and sat >= 1 and q_lsb >= 1
            and q0 != -(2**31) and safe <= SAFE_HOLD and reserved == b"\0\0\0"
            and all(_f32_nonneg_finite(b) for b in bits[:4])
            and _f32_nonneg_finite(bits[4]) and bits[4] & 0x7FFFFFFF != 0
            and max_abs * lsb <= sat and abs(hold) * lsb <= sat)


def _decode_v2(data, name, fail):
    n = len(data)
    if n < HEADER_SIZE_2:
        fail("truncated", f"truncated: {n} bytes, shorter than the {HEADER_SIZE_2}-byte "
             "version-2 header")
    stored_hcrc = struct.unpack_from("<I", data, 188)[0]
    hcrc = crc32c(data[:188])
    if hcrc != stored_hcrc:
        fail("crc", f"checksum mismatch: header CRC-32C is 0x{hcrc:08X}, "
             f"the header says 0x{stored_hcrc:08X}")
    (_m, version, header_size, n_joints, sample_format, flags, n_samples,
     period_ns) = _HEADER2_COMMON.unpack_from(data)
    if header_size != HEADER_SIZE_2:
        fail("format", f"malformed header: header_size is {header_size}, not {HEADER_SIZE_2}")
    if sample_format != SAMPLE_FORMAT_INT16_DQ:
        fail("format", f"malformed header: sample_format is {sample_format}, not 2 "
             "(int16 voltage, int16 step)")
    if flags != 0:
        fail("format", f"malformed header: flags are 0x{flags:04X}, not zero")
    if not 1 <= n_joints <= MAX_JOINTS:
        fail("format", f"malformed header: n_joints is {n_joints}, not 1..{MAX_JOINTS}")
    if n_samples == 0:
        fail("format", "malformed header: n_samples is zero")
    if period_ns == 0:
        fail("format", "malformed header: period_ns is zero")
    slots = []
    for j in range(MAX_JOINTS):
        raw = data[_SLOT2_OFFSET + _SLOT2_SIZE * j : _SLOT2_OFFSET + _SLOT2_SIZE * (j + 1)]
        if j < n_joints:
            if not _slot2_ok(raw):
                fail("format", f"malformed header: a field of joint {j}'s slot is out of range")
            slots.append(_SLOT2.unpack(raw))
        elif any(raw):
            fail("format", f"malformed header: the slot of unused joint {j} is not zero")
    if any(data[20:32]) or any(data[176:188]):
        fail("format", "malformed header: reserved bytes are not zero")
    if n_samples > MAX_SAMPLES:
        fail("capacity", f"{n_samples} samples per joint, more than the maximum {MAX_SAMPLES}")

    size, stored = _check_size_and_crcs(data, n, HEADER_SIZE_2, 4, n_joints, n_samples,
                                        [sl[1] for sl in slots], "records", fail)
    rec = (np.frombuffer(data, dtype="<i2", count=2 * n_joints * n_samples, offset=HEADER_SIZE_2)
           .reshape(n_joints, n_samples, 2).astype(np.int16))
    samples, dq = rec[:, :, 0].copy(), rec[:, :, 1].copy()
    magnitude = np.abs(samples.astype(np.int32))
    for j in range(n_joints):
        k = int(np.argmax(magnitude[j]))
        if magnitude[j, k] > slots[j][2]:
            fail("format", f"joint {j} sample {k} is {int(samples[j, k])}, "
                 f"beyond max_abs {slots[j][2]}")
    q = np.array([slots[j][6] for j in range(n_joints)], dtype=np.int64)[:, None] + np.cumsum(
        dq.astype(np.int64), axis=1)
    if (np.abs(q) > POSITION_MAX).any():
        j, k = (int(x[0]) for x in np.nonzero(np.abs(q) > POSITION_MAX))
        fail("format", f"joint {j} position reference {k} leaves the int32 range")
    loop = []
    for sl in slots:
        (_l, _c, _m, hold, sat, q_lsb, q0, kp, ki, kd, tau_d, e_max, safe, _r) = sl
        loop.append({"q_lsb_p": q_lsb, "q0": q0, "u_sat_uv": sat, "u_hold": hold,
                     "safe_state": safe, "kp": kp, "ki": ki, "kd": kd, "tau_d": tau_d,
                     "e_max": e_max})
    header = {
        "version": version,
        "header_size": header_size,
        "n_joints": n_joints,
        "sample_format": sample_format,
        "flags": flags,
        "n_samples": n_samples,
        "period_ns": period_ns,
        "lsb_uv": [sl[0] for sl in slots],
        "joint_crc": [sl[1] for sl in slots],
        "max_abs": [sl[2] for sl in slots],
        "header_crc": stored_hcrc,
        "loop": loop,
        "dq": dq,
        "q": q,
        "file_crc": stored,
        "size": size,
    }
    return header, samples


def encode_vtab2(samples, q, period_ns, lsb_uv, loop):
    """The bytes of a version-2 table, as scara_vtab_write_v2 writes them.

    samples: int (n_joints, N) feed-forward in -32767..32767 LSB of lsb_uv uV; q: int
    (n_joints, N) absolute position references in q_lsb_p steps (the reference for the
    measurement at the end of interval k); loop: one dict per joint with the keys of
    header["loop"] (q0 is q_ref[-1], the position at t = 0). Steps q[k] - q[k-1] must fit int16."""
    s = np.asarray(samples)
    qq = np.asarray(q)
    if s.ndim != 2 or not np.issubdtype(s.dtype, np.integer) or qq.shape != s.shape or \
            not np.issubdtype(qq.dtype, np.integer):
        raise ValueError("samples and q must be 2-D integer arrays of one shape (n_joints, N)")
    n_joints, n_samples = s.shape
    if not 1 <= n_joints <= MAX_JOINTS:
        raise ValueError(f"n_joints must be 1..{MAX_JOINTS}, not {n_joints}")
    if not 1 <= n_samples <= MAX_SAMPLES:
        raise ValueError(f"n_samples must be 1..{MAX_SAMPLES}, not {n_samples}")
    if s.min() < -SAMPLE_MAX or s.max() > SAMPLE_MAX:
        raise ValueError(f"samples must be in -{SAMPLE_MAX}..{SAMPLE_MAX}")
    if isinstance(period_ns, bool) or not isinstance(period_ns, (int, np.integer)) or \
            not 1 <= int(period_ns) <= 0xFFFFFFFF:
        raise ValueError(f"period_ns must be an integer in 1..4294967295, not {period_ns!r}")
    lsb = [_check_lsb(x) for x in lsb_uv]
    if len(lsb) != n_joints or len(loop) != n_joints:
        raise ValueError(f"lsb_uv and loop need {n_joints} entries each")
    blocks, slots = [], []
    for j in range(n_joints):
        lp = {k: loop[j][k] for k in _LOOP_KEYS}
        q0 = int(lp["q0"])
        if abs(q0) > POSITION_MAX or (np.abs(qq[j].astype(np.int64)) > POSITION_MAX).any():
            raise ValueError(f"joint {j}: positions must be within +-(2^31 - 1)")
        steps = np.diff(np.concatenate(([q0], qq[j].astype(np.int64))))
        if steps.min() < -32768 or steps.max() > 32767:
            raise ValueError(f"joint {j}: a position step does not fit int16")
        hold = int(lp["u_hold"])
        max_abs = int(np.abs(s[j].astype(np.int32)).max())
        sat = _check_lsb(lp["u_sat_uv"], "u_sat_uv")
        if not -SAMPLE_MAX <= hold <= SAMPLE_MAX:
            raise ValueError(f"joint {j}: u_hold must be in -{SAMPLE_MAX}..{SAMPLE_MAX}")
        if max_abs * lsb[j] > sat or abs(hold) * lsb[j] > sat:
            raise ValueError(f"joint {j}: the feed-forward exceeds u_sat_uv")
        gains = [float(lp[k]) for k in ("kp", "ki", "kd", "tau_d", "e_max")]
        bits = struct.unpack("<5I", struct.pack("<5f", *gains))
        if not all(_f32_nonneg_finite(b) for b in bits) or bits[4] & 0x7FFFFFFF == 0:
            raise ValueError(f"joint {j}: gains must be finite and >= 0, e_max > 0")
        if int(lp["safe_state"]) not in (SAFE_COAST, SAFE_HOLD):
            raise ValueError(f"joint {j}: safe_state must be 0 (coast) or 1 (hold)")
        rec = np.empty((n_samples, 2), dtype="<i2")
        rec[:, 0] = s[j]
        rec[:, 1] = steps
        block = rec.tobytes()
        blocks.append(block)
        slots.append(_SLOT2.pack(lsb[j], crc32c(block), max_abs, hold, sat,
                                 _check_lsb(lp["q_lsb_p"], "q_lsb_p"), q0, *gains,
                                 int(lp["safe_state"]), b"\0\0\0"))
    header = _HEADER2_COMMON.pack(MAGIC, VERSION_2, HEADER_SIZE_2, n_joints,
                                  SAMPLE_FORMAT_INT16_DQ, 0, n_samples, int(period_ns))
    header += bytes(12) + b"".join(slots) + bytes(_SLOT2_SIZE * (MAX_JOINTS - n_joints))
    header += bytes(12)
    header += struct.pack("<I", crc32c(header))
    data = header + b"".join(blocks)
    return data + struct.pack("<I", crc32c(data))


def write_vtab2(path, volts, q, period_s, loop, lsb_uv=1000):
    """Quantise volts (V) and positions q (rad or m, the references at the sample ends) and
    write a version-2 table atomically. loop: per joint, the keys of header["loop"] except q0
    and with q_start (the position at t = 0, rad) instead. Returns the header dict."""
    v = np.asarray(volts, dtype=np.float64)
    qv = np.asarray(q, dtype=np.float64)
    if v.ndim != 2 or qv.shape != v.shape:
        raise ValueError("volts and q must be 2-D of one shape (n_joints, n_samples)")
    n_joints = v.shape[0]
    lsb = [lsb_uv] * n_joints if isinstance(lsb_uv, (int, np.integer)) else list(lsb_uv)
    period_ns = round(float(period_s) * 1e9)
    samples = np.empty(v.shape, dtype=np.int16)
    qi = np.empty(v.shape, dtype=np.int64)
    loops = []
    for j in range(n_joints):
        samples[j], _ = quantize(v[j], lsb[j])
        qi[j], _ = quantize_position(qv[j], loop[j]["q_lsb_p"])
        lp = dict(loop[j])
        lp["q0"] = int(quantize_position([lp.pop("q_start")], lp["q_lsb_p"])[0][0])
        loops.append(lp)
    data = encode_vtab2(samples, qi, period_ns, lsb, loops)
    _atomic_write(Path(path), data)
    return decode_vtab(data, str(path))[0]


def joint_blob(data, joint):
    """The upload blob of one joint (scara_vtab_blob): the table's header followed by that
    joint's block of records. Checks the table first (VtabError)."""
    header, _ = decode_vtab(data)
    if not 0 <= joint < header["n_joints"]:
        raise ValueError(f"the table has no joint {joint}")
    hs = header["header_size"]
    rec = 4 if header["version"] == VERSION_2 else 2
    block = rec * header["n_samples"]
    return bytes(data[:hs]) + bytes(data[hs + block * joint : hs + block * (joint + 1)])


# ---- files ---------------------------------------------------------------------------------


def read_vtab(path):
    """Read and check a table file: (header dict, int16 samples (n_joints, n_samples)).
    Raises VtabError (a ValueError) "PATH: reason" for a file that is not a valid table."""
    path = Path(path)
    largest = HEADER_SIZE_2 + 4 * MAX_JOINTS * MAX_SAMPLES + CRC_SIZE
    with open(path, "rb") as f:
        data = f.read(largest + 1)
    if len(data) > largest:
        raise VtabError(str(path), "format", f"larger than any table (at most {largest} bytes)")
    return decode_vtab(data, str(path))


def write_vtab(path, volts, period_s, lsb_uv=1000):
    """Quantise `volts` (n_joints, N) in V and write the table to `path` atomically (a
    temporary file beside it, fsync, rename; nothing is left behind on failure; a special file
    such as /dev/null or a FIFO is written into, never renamed over: scara_ref.fileio).

    period_s is the sample period in seconds, rounded to whole nanoseconds. lsb_uv is the
    step in microvolts, one integer for all joints or one per joint. Returns the header
    dict read_vtab would give for the file."""
    v = np.asarray(volts, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"volts must be 2-D (n_joints, n_samples), not shape {v.shape}")
    n_joints = v.shape[0]
    lsb = [lsb_uv] * n_joints if isinstance(lsb_uv, (int, np.integer)) else list(lsb_uv)
    if len(lsb) != n_joints:
        raise ValueError(f"lsb_uv needs {n_joints} values, got {len(lsb)}")
    period = float(period_s)
    if not np.isfinite(period) or not 0.5 <= period * 1e9 < 0xFFFFFFFF + 0.5:
        raise ValueError(f"period_s = {period_s!r} is not a period of 1 ns .. 4.29 s")
    period_ns = round(period * 1e9)
    if not 1 <= n_joints <= MAX_JOINTS:
        raise ValueError(f"n_joints must be 1..{MAX_JOINTS}, not {n_joints}")
    samples = np.empty(v.shape, dtype=np.int16)
    for j in range(n_joints):
        try:
            samples[j], _ = quantize(v[j], lsb[j])
        except ValueError as e:
            raise ValueError(f"joint {j}: {e}") from None
    data = encode_vtab(samples, period_ns, lsb)
    _atomic_write(Path(path), data)
    return decode_vtab(data, str(path))[0]


def _atomic_write(path, data):
    # whole or not at all; a special file (/dev/null, a FIFO) is written into (fileio.py)
    write_file(path, data)
