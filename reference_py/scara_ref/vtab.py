"""Voltage tables, format `VTAB` version 1 (lib/vtab/README.md), written from that spec only.

It must accept and reject exactly the files the C reader (scara_vtab_check) does, and write
byte for byte what the C writer writes for the same volts, so the checks below follow the
README's "What a reader must reject" in its order.

    header, samples = read_vtab("move.vtab")     # samples: int16, shape (n_joints, n_samples)
    write_vtab("move.vtab", volts, period_s=1e-3) # volts: (n_joints, N) in V; 1 mV per LSB
"""

import os
import struct
import tempfile
from pathlib import Path

import numpy as np

MAGIC = b"VTAB"
VERSION = 1
HEADER_SIZE = 64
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


def _check_lsb(lsb_uv):
    if isinstance(lsb_uv, (bool, np.bool_)) or not isinstance(lsb_uv, (int, np.integer)):
        raise ValueError(f"lsb_uv must be an integer number of microvolts, not {lsb_uv!r}")
    if not 1 <= int(lsb_uv) <= 0xFFFFFFFF:
        raise ValueError(f"lsb_uv must be in 1..4294967295 uV, not {lsb_uv}")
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
    if version != VERSION:
        fail("version", f"unsupported version {version} (this reader knows version {VERSION})")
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

    size = HEADER_SIZE + 2 * n_joints * n_samples + CRC_SIZE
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
    block = 2 * n_samples
    for j in range(n_joints):
        c = crc32c(data[HEADER_SIZE + block * j : HEADER_SIZE + block * (j + 1)])
        if c != joint_crc[j]:
            fail("crc", f"checksum mismatch: joint {j} samples have CRC-32C 0x{c:08X}, "
                 f"the header says 0x{joint_crc[j]:08X}")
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


# ---- files ---------------------------------------------------------------------------------


def read_vtab(path):
    """Read and check a table file: (header dict, int16 samples (n_joints, n_samples)).
    Raises VtabError (a ValueError) "PATH: reason" for a file that is not a valid table."""
    path = Path(path)
    largest = HEADER_SIZE + 2 * MAX_JOINTS * MAX_SAMPLES + CRC_SIZE
    with open(path, "rb") as f:
        data = f.read(largest + 1)
    if len(data) > largest:
        raise VtabError(str(path), "format", f"larger than any table (at most {largest} bytes)")
    return decode_vtab(data, str(path))


def write_vtab(path, volts, period_s, lsb_uv=1000):
    """Quantise `volts` (n_joints, N) in V and write the table to `path` atomically (a
    temporary file beside it, fsync, rename; nothing is left behind on failure).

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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".tmp.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
