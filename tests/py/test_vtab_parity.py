"""The C voltage-table code (lib/vtab) and the Python reference (scara_ref.vtab) agree.

Both were written from lib/vtab/README.md. Here they must write identical bytes for the same
volts, read each other's tables, reject the same corrupt tables for the same reason, and the
README's worked example must be what both of them write. C is reached two ways: the library
itself through ctypes (a shared object built from lib/vtab for this test), and the shipped
program scara-vtab-tool (build/bin, or $SCARA_VTAB_TOOL, or built here if neither exists).
"""

import ctypes
import os
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
try:
    from scara_ref import vtab
except ImportError:  # not installed into the venv: use the source tree
    sys.path.insert(0, str(ROOT / "reference_py"))
    from scara_ref import vtab

CC = os.environ.get("CC", "gcc")
WARN = (
    "-std=c11 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wdouble-promotion "
    "-Wstrict-prototypes -Wmissing-prototypes -Wundef -Wcast-align -Wswitch-enum"
).split()
INC = ["-I", str(ROOT / "lib/core"), "-I", str(ROOT / "lib/vtab")]
LIB_SRC = [
    str(ROOT / "lib/vtab/scara_vtab.c"),
    str(ROOT / "lib/vtab/scara_crc32c.c"),
    str(ROOT / "lib/core/scara_status.c"),
]
KIND = {-5: "capacity", -7: "format", -8: "version", -9: "truncated", -10: "crc"}
SCARA_OK, SCARA_E_NONFINITE, SCARA_E_RANGE = 0, -2, -11

# README "Worked example"
EXAMPLE_SAMPLES = np.array([[1500, -250, 0], [24000, -32767, 1]], dtype=np.int16)
EXAMPLE_PERIOD_NS = 1_000_000
EXAMPLE_LSB = [1000, 500]


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


# ---- the C side ----------------------------------------------------------------------------


class Loop(ctypes.Structure):
    """scara_vtab_loop_t"""
    _fields_ = [
        ("q_lsb_p", ctypes.c_uint32),
        ("q0", ctypes.c_int32),
        ("u_sat_uv", ctypes.c_uint32),
        ("u_hold", ctypes.c_int16),
        ("safe_state", ctypes.c_uint8),
        ("kp", ctypes.c_float),
        ("ki", ctypes.c_float),
        ("kd", ctypes.c_float),
        ("tau_d", ctypes.c_float),
        ("e_max", ctypes.c_float),
    ]


class Header(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint16),
        ("n_joints", ctypes.c_uint8),
        ("n_samples", ctypes.c_uint32),
        ("period_ns", ctypes.c_uint32),
        ("lsb_uv", ctypes.c_uint32 * 3),
        ("joint_crc", ctypes.c_uint32 * 3),
        ("max_abs", ctypes.c_int16 * 3),
        ("header_crc", ctypes.c_uint32),
        ("loop", Loop * 3),
    ]


LOOP_KEYS = ("q_lsb_p", "q0", "u_sat_uv", "u_hold", "safe_state", "kp", "ki", "kd", "tau_d",
             "e_max")


class CVtab:
    """scara_vtab_* and scara_crc32c through ctypes."""

    def __init__(self, so):
        lib = ctypes.CDLL(str(so))
        u8p = ctypes.POINTER(ctypes.c_uint8)
        lib.scara_crc32c.restype = ctypes.c_uint32
        lib.scara_crc32c.argtypes = [ctypes.c_uint32, ctypes.c_char_p, ctypes.c_size_t]
        lib.scara_vtab_check.restype = ctypes.c_int
        lib.scara_vtab_check.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(Header)]
        lib.scara_vtab_sample.restype = ctypes.c_int16
        lib.scara_vtab_sample.argtypes = [
            ctypes.c_char_p, ctypes.POINTER(Header), ctypes.c_uint, ctypes.c_uint32]
        lib.scara_vtab_quantize.restype = ctypes.c_int
        lib.scara_vtab_quantize.argtypes = [
            ctypes.POINTER(ctypes.c_double), ctypes.c_uint32, ctypes.c_uint32,
            ctypes.POINTER(ctypes.c_int16), ctypes.POINTER(ctypes.c_double)]
        lib.scara_vtab_write.restype = ctypes.c_int
        lib.scara_vtab_write.argtypes = [
            ctypes.POINTER(Header), ctypes.POINTER(ctypes.POINTER(ctypes.c_int16)), u8p,
            ctypes.c_size_t, ctypes.POINTER(ctypes.c_size_t)]
        lib.scara_vtab_write_v2.restype = ctypes.c_int
        lib.scara_vtab_write_v2.argtypes = [
            ctypes.POINTER(Header), ctypes.POINTER(ctypes.POINTER(ctypes.c_int16)),
            ctypes.POINTER(ctypes.POINTER(ctypes.c_int32)), u8p, ctypes.c_size_t,
            ctypes.POINTER(ctypes.c_size_t)]
        lib.scara_vtab_quantize_position.restype = ctypes.c_int
        lib.scara_vtab_quantize_position.argtypes = [
            ctypes.POINTER(ctypes.c_double), ctypes.c_uint32, ctypes.c_uint32,
            ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double)]
        lib.scara_vtab_dq.restype = ctypes.c_int16
        lib.scara_vtab_dq.argtypes = [
            ctypes.c_char_p, ctypes.POINTER(Header), ctypes.c_uint, ctypes.c_uint32]
        lib.scara_vtab_blob.restype = ctypes.c_int
        lib.scara_vtab_blob.argtypes = [
            ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, u8p, ctypes.c_size_t,
            ctypes.POINTER(ctypes.c_size_t), ctypes.POINTER(Header)]
        self.lib = lib

    def quantize_position(self, q, q_lsb_p):
        v = np.ascontiguousarray(q, dtype=np.float64)
        out = np.zeros(v.size, dtype=np.int32)
        err = ctypes.c_double(-1.0)
        st = self.lib.scara_vtab_quantize_position(
            v.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), v.size, q_lsb_p,
            out.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)), ctypes.byref(err))
        return st, out, err.value

    def write_v2(self, samples, q, period_ns, lsb_uv, loop):
        s = [np.ascontiguousarray(row, dtype=np.int16) for row in samples]
        qq = [np.ascontiguousarray(row, dtype=np.int32) for row in q]
        h = Header()
        h.n_joints, h.n_samples, h.period_ns = len(s), len(s[0]), period_ns
        for j, lsb in enumerate(lsb_uv):
            h.lsb_uv[j] = lsb
            for k in LOOP_KEYS:
                setattr(h.loop[j], k, loop[j][k])
        up = (ctypes.POINTER(ctypes.c_int16) * 3)(
            *[row.ctypes.data_as(ctypes.POINTER(ctypes.c_int16)) for row in s])
        qp = (ctypes.POINTER(ctypes.c_int32) * 3)(
            *[row.ctypes.data_as(ctypes.POINTER(ctypes.c_int32)) for row in qq])
        cap = 192 + 4 * len(s) * len(s[0]) + 4
        out = (ctypes.c_uint8 * cap)()
        n = ctypes.c_size_t(0)
        st = self.lib.scara_vtab_write_v2(ctypes.byref(h), up, qp, out, cap, ctypes.byref(n))
        return st, bytes(out)[: n.value]

    def blob(self, data, joint):
        data = bytes(data)
        out = (ctypes.c_uint8 * len(data))()
        n = ctypes.c_size_t(0)
        st = self.lib.scara_vtab_blob(data, len(data), joint, out, len(data), ctypes.byref(n),
                                      None)
        return st, bytes(out)[: n.value]

    def crc32c(self, data, crc=0):
        return self.lib.scara_crc32c(crc, bytes(data), len(data))

    def quantize(self, volts, lsb_uv):
        """(status, int16 array, max_err_v)"""
        v = np.ascontiguousarray(volts, dtype=np.float64)
        out = np.zeros(v.size, dtype=np.int16)
        err = ctypes.c_double(-1.0)
        st = self.lib.scara_vtab_quantize(
            v.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), v.size, lsb_uv,
            out.ctypes.data_as(ctypes.POINTER(ctypes.c_int16)), ctypes.byref(err))
        return st, out, err.value

    def write_samples(self, samples, period_ns, lsb_uv):
        s = [np.ascontiguousarray(row, dtype=np.int16) for row in samples]
        h = Header()
        h.n_joints, h.n_samples, h.period_ns = len(s), len(s[0]), period_ns
        for j, lsb in enumerate(lsb_uv):
            h.lsb_uv[j] = lsb
        ptrs = (ctypes.POINTER(ctypes.c_int16) * 3)(
            *[row.ctypes.data_as(ctypes.POINTER(ctypes.c_int16)) for row in s])
        cap = 64 + 2 * len(s) * len(s[0]) + 4
        out = (ctypes.c_uint8 * cap)()
        n = ctypes.c_size_t(0)
        st = self.lib.scara_vtab_write(ctypes.byref(h), ptrs, out, cap, ctypes.byref(n))
        assert st == SCARA_OK, f"scara_vtab_write: {st}"
        return bytes(out)[: n.value]

    def write_volts(self, volts, period_ns, lsb_uv):
        """What the planner does: quantize each joint, then write."""
        rows = []
        for j, lsb in enumerate(lsb_uv):
            st, q, _ = self.quantize(volts[j], lsb)
            assert st == SCARA_OK, f"scara_vtab_quantize: {st}"
            rows.append(q)
        return self.write_samples(rows, period_ns, lsb_uv)

    def check(self, data):
        """(status, header, samples or None)"""
        data = bytes(data)
        h = Header()
        st = self.lib.scara_vtab_check(data, len(data), ctypes.byref(h))
        if st != SCARA_OK:
            return st, None, None
        samples = np.array(
            [[self.lib.scara_vtab_sample(data, ctypes.byref(h), j, k)
              for k in range(h.n_samples)] for j in range(h.n_joints)], dtype=np.int16)
        return st, h, samples


@pytest.fixture(scope="session")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("vtab_build")


@pytest.fixture(scope="session")
def c(build_dir):
    so = build_dir / "libvtab_test.so"
    r = run([CC, *WARN, "-O2", "-shared", "-fPIC", *INC, *LIB_SRC, "-lm", "-o", str(so)])
    assert r.returncode == 0, r.stderr
    return CVtab(so)


@pytest.fixture(scope="session")
def tool(build_dir):
    env = os.environ.get("SCARA_VTAB_TOOL")
    if env:
        return env
    shipped = ROOT / "build/bin/scara-vtab-tool"
    if shipped.is_file() and os.access(shipped, os.X_OK):
        return str(shipped)
    exe = build_dir / "scara-vtab-tool"
    r = run([CC, *WARN, "-O2", *INC, str(ROOT / "tools/cli/scara_vtab_tool.c"),
             str(ROOT / "tools/cli/cli.c"), *LIB_SRC, "-lm", "-o", str(exe)])
    assert r.returncode == 0, r.stderr
    return str(exe)


def readme_example(which="## Worked example"):
    text = (ROOT / "lib/vtab/README.md").read_text()
    section = text.split(which, 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^    ([0-9a-f]{4}): ((?:[0-9a-f]{2} ?)+)$", section, re.M)
    data = b"".join(bytes.fromhex(hexes) for _, hexes in rows)
    assert [int(off, 16) for off, _ in rows] == list(range(0, len(data), 16))
    return data


def reseal(data):
    """Recompute the trailing file CRC, so that only the planted fault remains."""
    body = bytes(data[:-4])
    return body + struct.pack("<I", vtab.crc32c(body))


def planted(data, offset, fmt, value):
    b = bytearray(data)
    struct.pack_into("<" + fmt, b, offset, value)
    return reseal(b)


def random_volts(rng, n_joints, n, lsb_uv):
    """Volts that exercise the rounding: random, exact ties, the range limits, signed zeros."""
    rows = []
    for j in range(n_joints):
        lsb_v = lsb_uv[j] * 1e-6
        v = rng.uniform(-32767.4, 32767.4, n) * lsb_v
        k = min(n, 8)
        v[:k] = np.array([0.0, -0.0, 0.5, -0.5, 2.5, -2.5, 32767.0, -32767.0][:k]) * lsb_v
        rows.append(v)
    return np.array(rows)


# ---- the README example --------------------------------------------------------------------


def test_readme_example_ShouldBeWhatBothWritersProduce(c):
    data = readme_example()
    assert len(data) == 80
    assert vtab.encode_vtab(EXAMPLE_SAMPLES, EXAMPLE_PERIOD_NS, EXAMPLE_LSB) == data
    assert c.write_samples(EXAMPLE_SAMPLES, EXAMPLE_PERIOD_NS, EXAMPLE_LSB) == data
    header, samples = vtab.decode_vtab(data)
    assert header["joint_crc"] == [0xDACD6727, 0xA5A604CB]
    assert header["file_crc"] == 0xEE926400
    np.testing.assert_array_equal(samples, EXAMPLE_SAMPLES)


def test_readme_example_ShouldPrintAsTheReadmeShows(tool, tmp_path):
    path = tmp_path / "example.vtab"
    path.write_bytes(readme_example())
    r = run([tool, "info", "example.vtab"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (ROOT / "lib/vtab/README.md").read_text()
    shown = text.split("`scara-vtab-tool info` on it:", 1)[1].split("\n## ", 1)[0]
    expected = [line[4:] for line in shown.strip("\n").splitlines()]
    assert r.stdout.splitlines() == expected


# ---- CRC and quantisation ------------------------------------------------------------------


def test_crc32c_ShouldAgreeBetweenCAndPython(c):
    rng = np.random.default_rng(1)
    assert vtab.crc32c(b"123456789") == c.crc32c(b"123456789") == 0xE3069283
    for n in [0, 1, 2, 3, 7, 64, 255, 1000]:
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert vtab.crc32c(data) == c.crc32c(data)
        cut = n // 3
        assert vtab.crc32c(data[cut:], vtab.crc32c(data[:cut])) == c.crc32c(data)


def test_crc32c_ShouldAgreeWithAnIndependentImplementation():
    crc = pytest.importorskip("crccheck.crc")
    data = bytes(range(256)) * 3
    assert vtab.crc32c(data) == crc.Crc32c.calc(data)


def test_quantize_ShouldAgreeOnEveryValueAndError(c):
    rng = np.random.default_rng(2)
    for lsb in [1, 7, 500, 1000, 1_000_000]:
        v = random_volts(rng, 1, 5000, [lsb])[0]
        st, q_c, err_c = c.quantize(v, lsb)
        q_py, err_py = vtab.quantize(v, lsb)
        assert st == SCARA_OK
        np.testing.assert_array_equal(q_c, q_py)
        assert err_c == err_py
        assert err_py <= 0.5 * lsb * 1e-6 * (1 + 1e-12)


def test_quantize_ShouldRoundTiesAwayFromZeroInBoth(c):
    v = np.array([0.5, -0.5, 1.5, -1.5, 2.5, -2.5, 32766.5, -32766.5])
    expected = [1, -1, 2, -2, 3, -3, 32767, -32767]
    st, q_c, _ = c.quantize(v, 1_000_000)
    assert st == SCARA_OK and q_c.tolist() == expected
    assert vtab.quantize(v, 1_000_000)[0].tolist() == expected


@pytest.mark.parametrize(
    "value, status",
    [(np.nan, SCARA_E_NONFINITE), (np.inf, SCARA_E_NONFINITE), (-np.inf, SCARA_E_NONFINITE),
     (32767.5, SCARA_E_RANGE), (-32767.5, SCARA_E_RANGE), (1e300, SCARA_E_RANGE)])
def test_quantize_ShouldRejectTheSameValuesInBoth(c, value, status):
    v = np.array([1.0, value, 2.0])
    st, q, err = c.quantize(v, 1_000_000)
    assert st == status
    assert q.tolist() == [0, 0, 0] and err == -1.0  # nothing written
    with pytest.raises(ValueError, match=r"volts\[1\]"):
        vtab.quantize(v, 1_000_000)


# ---- byte-identical writers, each reading the other ----------------------------------------


@pytest.mark.parametrize("n_joints, n, lsb_uv, period_ns", [
    (1, 1, [1000], 1),
    (2, 3, [1000, 500], 1_000_000),
    (3, 1001, [1000, 1000, 1000], 250_000),
    (3, 20_000, [1, 1000, 4_000_000], 0xFFFFFFFF),
])
def test_write_ShouldBeByteIdenticalInCAndPython(c, tmp_path, n_joints, n, lsb_uv, period_ns):
    rng = np.random.default_rng(n)
    volts = random_volts(rng, n_joints, n, lsb_uv)
    data_c = c.write_volts(volts, period_ns, lsb_uv)
    path = tmp_path / "py.vtab"
    header = vtab.write_vtab(path, volts, period_ns * 1e-9, lsb_uv)
    assert path.read_bytes() == data_c
    assert header["period_ns"] == period_ns

    # Python reads the C table
    (tmp_path / "c.vtab").write_bytes(data_c)
    header_py, samples_py = vtab.read_vtab(tmp_path / "c.vtab")
    st, header_c, samples_c = c.check(data_c)
    assert st == SCARA_OK
    np.testing.assert_array_equal(samples_py, samples_c)
    assert header_py["n_joints"] == header_c.n_joints == n_joints
    assert header_py["n_samples"] == header_c.n_samples == n
    assert header_py["lsb_uv"] == list(header_c.lsb_uv)[:n_joints] == lsb_uv
    assert header_py["joint_crc"] == list(header_c.joint_crc)[:n_joints]
    assert header_py["max_abs"] == list(header_c.max_abs)[:n_joints]
    assert header_py["max_abs"] == np.abs(samples_py.astype(int)).max(axis=1).tolist()


def exact(value, decimals):
    sign = "-" if value < 0 else ""
    mag = abs(int(value))
    return f"{sign}{mag // 10**decimals}.{mag % 10**decimals:0{decimals}d}"


def test_python_table_ShouldBeReadByTheTool(tool, tmp_path):
    rng = np.random.default_rng(3)
    lsb = [1000, 250, 2000]
    volts = random_volts(rng, 3, 500, lsb)
    path = tmp_path / "py.vtab"
    header = vtab.write_vtab(path, volts, 1e-3, lsb)
    _, samples = vtab.read_vtab(path)

    r = run([tool, "info", str(path)])
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines()[-3:]]
    for j, row in enumerate(rows):
        uv = samples[j].astype(np.int64) * lsb[j]
        assert row == [str(j + 1), str(lsb[j]), str(header["max_abs"][j]), exact(uv.min(), 6),
                       exact(uv.max(), 6), f"0x{header['joint_crc'][j]:08X}"]
    assert f"file CRC   0x{header['file_crc']:08X}" in r.stdout

    out = tmp_path / "py.csv"
    r = run([tool, "csv", str(path), "-o", str(out)])
    assert r.returncode == 0, r.stderr
    expected = ["t_s,U1_V,U2_V,U3_V"] + [
        ",".join([exact(k * 1_000_000, 9)] + [exact(int(samples[j, k]) * lsb[j], 6)
                                             for j in range(3)])
        for k in range(500)]
    assert out.read_text().splitlines() == expected


def test_export_c_ShouldCompileAndPassTheCheckInC(tool, tmp_path):
    data = readme_example()
    (tmp_path / "t.vtab").write_bytes(data)
    r = run([tool, "export-c", "t.vtab", "-o", "move_table.h", "--name", "move_table"],
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    main = tmp_path / "main.c"
    main.write_text(
        '#include "move_table.h"\n#include "scara_vtab.h"\n'
        "int main(void)\n{\n    scara_vtab_header_t h;\n"
        "    return scara_vtab_check(move_table, MOVE_TABLE_SIZE, &h) == SCARA_OK &&\n"
        "           MOVE_TABLE_SIZE == 80u && scara_vtab_sample(move_table, &h, 1, 0) == 24000\n"
        "               ? 0 : 1;\n}\n")
    exe = tmp_path / "main"
    r = run([CC, *WARN, "-I", str(tmp_path), *INC, str(main), *LIB_SRC, "-lm", "-o", str(exe)])
    assert r.returncode == 0, r.stderr
    assert run([str(exe)]).returncode == 0


# ---- corrupt tables ------------------------------------------------------------------------


def corrupt_variants():
    """(description, bytes) of damaged versions of the README example."""
    good = readme_example()
    out = []
    for bit in range(8 * len(good)):
        b = bytearray(good)
        b[bit // 8] ^= 1 << (bit % 8)
        out.append((f"bit {bit} flipped", bytes(b)))
    out += [(f"cut to {n} bytes", good[:n]) for n in range(len(good))]
    out += [(f"{n} extra bytes", good + bytes(n)) for n in (1, 2, 16)]
    out += [
        ("text", b"hello world\n"),
        ("version 2", planted(good, 4, "H", 2)),
        ("version 0", planted(good, 4, "H", 0)),
        ("header_size 63", planted(good, 6, "H", 63)),
        ("sample_format 2", planted(good, 9, "B", 2)),
        ("flags 1", planted(good, 10, "H", 1)),
        ("0 joints", planted(good, 8, "B", 0)),
        ("4 joints", planted(good, 8, "B", 4)),
        ("0 samples", planted(good, 12, "I", 0)),
        ("too many samples", planted(good, 12, "I", vtab.MAX_SAMPLES + 1)),
        ("period 0", planted(good, 16, "I", 0)),
        ("lsb 0", planted(good, 24, "I", 0)),
        ("unused lsb", planted(good, 28, "I", 1000)),
        ("unused crc", planted(good, 40, "I", 1)),
        ("unused max_abs", planted(good, 48, "h", 1)),
        ("negative max_abs", planted(good, 44, "h", -1)),
        ("reserved", planted(good, 63, "B", 1)),
        ("max_abs too low", planted(good, 44, "h", 1499)),
        ("joint crc", planted(good, 32, "I", 0xDACD6726)),
        ("changed sample", planted(good, 64, "h", 1499)),
    ]
    b = bytearray(good)  # -32768, with both CRCs right
    struct.pack_into("<h", b, 70, -32768)
    struct.pack_into("<I", b, 36, vtab.crc32c(bytes(b[70:76])))
    out.append(("-32768", reseal(b)))
    return out


def test_corrupt_tables_ShouldBeRejectedByBothForTheSameReason(c):
    for what, data in corrupt_variants():
        st, _, _ = c.check(data)
        assert st != SCARA_OK, what
        with pytest.raises(vtab.VtabError) as e:
            vtab.decode_vtab(data)
        assert e.value.kind == KIND[st], f"{what}: C {st}, Python {e.value}"


@pytest.mark.parametrize("what", ["bit 608 flipped", "cut to 70 bytes", "cut to 3 bytes",
                                  "1 extra bytes", "text", "version 2", "reserved",
                                  "too many samples", "-32768", "joint crc"])
def test_tool_ShouldExitTwoWithOneLineForCorruptFiles(tool, tmp_path, what):
    data = dict(corrupt_variants())[what]
    path = tmp_path / "bad.vtab"
    path.write_bytes(data)
    r = run([tool, "info", str(path)])
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}: ") and len(lines[0]) > len(
        f"{path}: ") + 5
    with pytest.raises(ValueError, match=re.escape(str(path)) + ": "):
        vtab.read_vtab(path)


# ---- atomic outputs ------------------------------------------------------------------------


def test_tool_ShouldLeaveNothingBehindOnFailure(tool, tmp_path):
    good = tmp_path / "good.vtab"
    good.write_bytes(readme_example())
    bad = tmp_path / "bad.vtab"
    bad.write_bytes(readme_example()[:70])
    (tmp_path / "old.csv").write_text("old\n")
    (tmp_path / "blocker").write_text("a file where a folder is needed\n")
    before = sorted(p.name for p in tmp_path.iterdir())

    assert run([tool, "csv", str(bad), "-o", str(tmp_path / "old.csv")]).returncode == 2
    assert (tmp_path / "old.csv").read_text() == "old\n"
    (tmp_path / "adir").mkdir()
    r = run([tool, "export-c", str(good), "-o", str(tmp_path / "adir"), "--name", "t"])
    assert r.returncode == 6 and "adir: is a directory" in r.stderr  # tools/cli/cli_exit.h: CLI_IO
    (tmp_path / "adir").rmdir()
    r = run([tool, "csv", str(good), "-o", str(tmp_path / "blocker" / "x.csv")])
    assert r.returncode == 6 and "cannot create the folder" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_tool_ShouldCreateTheParentFolders(tool, tmp_path):
    good = tmp_path / "good.vtab"
    good.write_bytes(readme_example())
    r = run([tool, "csv", str(good), "-o", str(tmp_path / "missing" / "x.csv")])
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "missing" / "x.csv").read_text().startswith("t_s,U1_V,U2_V\n")


def test_write_vtab_ShouldLeaveNothingBehindOnFailure(tmp_path, monkeypatch):
    path = tmp_path / "t.vtab"
    path.write_bytes(b"old")
    with pytest.raises(ValueError, match="joint 1"):
        vtab.write_vtab(path, [[0.0, 1.0], [np.nan, 0.0]], 1e-3)
    with pytest.raises(ValueError):
        vtab.write_vtab(path, [[40.0]], 1e-3)  # beyond 32.767 V at 1 mV

    def broken_replace(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)  # scara_ref.fileio renames with it
    with pytest.raises(OSError, match="disk gone"):
        vtab.write_vtab(path, [[0.0, 1.0]], 1e-3)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.vtab"]


# ---- version 2 -------------------------------------------------------------------------------

EXAMPLE2_U = np.array([[1500, -250, 0], [24000, -32767, 1]], dtype=np.int16)
EXAMPLE2_Q = np.array([[500100, 500300, 500300], [-232768, -200001, -199996]], dtype=np.int64)
EXAMPLE2_LSB = [1000, 500]
EXAMPLE2_LOOP = [
    dict(q_lsb_p=1000, q0=500000, u_sat_uv=20_000_000, u_hold=0, safe_state=0, kp=1000.0,
         ki=5000.0, kd=20.0, tau_d=0.0005, e_max=0.01),
    dict(q_lsb_p=1_000_000, q0=-200000, u_sat_uv=24_000_000, u_hold=1040, safe_state=1,
         kp=25000.0, ki=0.0, kd=150.0, tau_d=0.00025, e_max=0.005),
]


def readme_example2():
    return readme_example("### Worked example (version 2)")


def reseal2(data, joint_crcs=True):
    """Recompute (optionally) the joint CRCs, then the header CRC and the file CRC."""
    b = bytearray(data)
    n_joints, n = b[8], struct.unpack_from("<I", b, 12)[0]
    if joint_crcs and len(b) == 192 + 4 * n_joints * n + 4:
        for j in range(n_joints):
            block = bytes(b[192 + 4 * n * j : 192 + 4 * n * (j + 1)])
            struct.pack_into("<I", b, 32 + 48 * j + 4, vtab.crc32c(block))
    struct.pack_into("<I", b, 188, vtab.crc32c(bytes(b[:188])))
    return reseal(b)


def planted2(data, offset, fmt, value, joint_crcs=True):
    b = bytearray(data)
    struct.pack_into("<" + fmt, b, offset, value)
    return reseal2(b, joint_crcs)


def test_readme_example2_ShouldBeWhatBothWritersProduce(c):
    data = readme_example2()
    assert len(data) == 220
    assert vtab.encode_vtab2(EXAMPLE2_U, EXAMPLE2_Q, 1_000_000, EXAMPLE2_LSB, EXAMPLE2_LOOP) == data
    st, data_c = c.write_v2(EXAMPLE2_U, EXAMPLE2_Q, 1_000_000, EXAMPLE2_LSB, EXAMPLE2_LOOP)
    assert st == SCARA_OK and data_c == data
    header, samples = vtab.decode_vtab(data)
    assert header["version"] == 2 and header["header_crc"] == 0x55D6E4C0
    assert header["joint_crc"] == [0xA9F0249E, 0x20C13BB6] and header["file_crc"] == 0x93FCBBB6
    np.testing.assert_array_equal(samples, EXAMPLE2_U)
    np.testing.assert_array_equal(header["q"], EXAMPLE2_Q)
    np.testing.assert_array_equal(header["dq"], [[100, 200, 0], [-32768, 32767, 5]])


def random_v2(rng, n_joints, n):
    """Feed-forward samples, absolute positions with steps up to the int16 extremes, loops."""
    u = rng.integers(-32767, 32768, (n_joints, n)).astype(np.int16)
    q0 = rng.integers(-2**30, 2**30, n_joints)
    steps = rng.integers(-32768, 32768, (n_joints, n))
    steps[:, :2] = [-32768, 32767][: min(n, 2)] if n >= 2 else steps[:, :1]
    q = q0[:, None] + np.cumsum(steps, axis=1)
    lsb = [int(x) for x in rng.integers(1, 5000, n_joints)]
    loop = []
    for j in range(n_joints):
        loop.append(dict(q_lsb_p=int(rng.integers(1, 10**7)), q0=int(q0[j]),
                         u_sat_uv=32767 * lsb[j] + int(rng.integers(0, 1000)),
                         u_hold=int(rng.integers(-32767, 32768)), safe_state=int(j % 2),
                         kp=float(rng.uniform(0, 1e5)), ki=float(rng.uniform(0, 1e6)),
                         kd=float(rng.uniform(0, 1e3)), tau_d=float(rng.uniform(0, 1e-2)),
                         e_max=float(rng.uniform(1e-6, 1.0))))
    return u, q, lsb, loop


@pytest.mark.parametrize("n_joints, n, period_ns", [(1, 1, 1), (2, 7, 1_000_000),
                                                    (3, 5000, 250_000)])
def test_write_v2_ShouldBeByteIdenticalInCAndPython(c, n_joints, n, period_ns):
    rng = np.random.default_rng(100 + n)
    u, q, lsb, loop = random_v2(rng, n_joints, n)
    data_py = vtab.encode_vtab2(u, q, period_ns, lsb, loop)
    st, data_c = c.write_v2(u, q, period_ns, lsb, loop)
    assert st == SCARA_OK
    assert data_c == data_py
    # each reads the other's, and C's accessors agree with Python's accumulation
    header, samples = vtab.decode_vtab(data_c)
    st, h, samples_c = c.check(data_py)
    assert st == SCARA_OK and h.version == 2
    np.testing.assert_array_equal(samples, samples_c)
    np.testing.assert_array_equal(header["q"], q)
    for j in range(n_joints):
        dq = [c.lib.scara_vtab_dq(data_py, ctypes.byref(h), j, k) for k in range(n)]
        np.testing.assert_array_equal(dq, header["dq"][j])
        for key in LOOP_KEYS:
            assert getattr(h.loop[j], key) == header["loop"][j][key], key
        assert h.header_crc == header["header_crc"]


def test_quantize_position_ShouldAgreeOnEveryValueAndError(c):
    rng = np.random.default_rng(7)
    for lsb in [1, 1000, 123_456, 10**7]:
        scale = lsb * 1e-12
        q = rng.uniform(-2e9, 2e9, 4000) * scale
        q[:6] = np.array([0.0, -0.0, 0.5, -0.5, 2.5, -2.5]) * scale
        st, q_c, err_c = c.quantize_position(q, lsb)
        q_py, err_py = vtab.quantize_position(q, lsb)
        assert st == SCARA_OK
        np.testing.assert_array_equal(q_c, q_py)
        assert err_c == err_py and err_py <= 0.5 * scale * (1 + 1e-12)
    st, _, _ = c.quantize_position([2.2], 1000)
    assert st == SCARA_E_RANGE
    with pytest.raises(ValueError):
        vtab.quantize_position([2.2], 1000)


def test_blob_ShouldBeTheSameInCAndPython(c):
    rng = np.random.default_rng(5)
    u, q, lsb, loop = random_v2(rng, 3, 301)
    v2 = vtab.encode_vtab2(u, q, 1_000_000, lsb, loop)
    v1 = vtab.encode_vtab(u, 1_000_000, lsb)
    for data, hs, rec in [(v2, 192, 4), (v1, 64, 2)]:
        for j in range(3):
            st, blob_c = c.blob(data, j)
            assert st == SCARA_OK
            assert blob_c == vtab.joint_blob(data, j)
            assert blob_c[:hs] == data[:hs] and len(blob_c) == hs + rec * 301
            header, _ = vtab.decode_vtab(data)
            assert vtab.crc32c(blob_c[hs:]) == header["joint_crc"][j]


def corrupt_variants2():
    good = readme_example2()
    out = []
    for bit in range(8 * len(good)):
        b = bytearray(good)
        b[bit // 8] ^= 1 << (bit % 8)
        out.append((f"bit {bit} flipped", bytes(b)))
    out += [(f"cut to {n} bytes", good[:n]) for n in range(len(good))]
    out += [(f"{n} extra bytes", good + bytes(n)) for n in (1, 4)]
    s0, s1, s2 = 32, 80, 128
    out += [
        ("header crc only", reseal(bytearray(good[:16]) + bytes([good[16] ^ 1]) + good[17:])),
        ("version 3", planted2(good, 4, "H", 3)),
        ("header_size 64", planted2(good, 6, "H", 64)),
        ("sample_format 1", planted2(good, 9, "B", 1)),
        ("flags", planted2(good, 10, "H", 2)),
        ("4 joints", planted2(good, 8, "B", 4)),
        ("0 samples", planted2(good, 12, "I", 0)),
        ("period 0", planted2(good, 16, "I", 0)),
        ("too many samples", planted2(good, 12, "I", vtab.MAX_SAMPLES + 1)),
        ("reserved A", planted2(good, 25, "B", 1)),
        ("reserved B", planted2(good, 187, "B", 1)),
        ("unused slot", planted2(good, s2 + 44, "B", 1)),
        ("lsb 0", planted2(good, s0, "I", 0)),
        ("max_abs negative", planted2(good, s0 + 8, "h", -1)),
        ("max_abs too low", planted2(good, s0 + 8, "h", 1499)),
        ("hold -32768", planted2(good, s1 + 10, "h", -32768)),
        ("u_sat 0", planted2(good, s0 + 12, "I", 0)),
        ("u_sat below max_abs", planted2(good, s0 + 12, "I", 1_499_999)),
        ("u_sat below hold", planted2(good, s1 + 12, "I", 519_999)),
        ("q_lsb 0", planted2(good, s1 + 16, "I", 0)),
        ("q0 int32 min", planted2(good, s0 + 20, "i", -(2**31))),
        ("kp negative", planted2(good, s0 + 24, "f", -1.0)),
        ("ki nan", planted2(good, s0 + 28, "I", 0x7FC00000)),
        ("kd inf", planted2(good, s1 + 32, "I", 0x7F800000)),
        ("tau negative", planted2(good, s1 + 36, "f", -1e-4)),
        ("e_max zero", planted2(good, s0 + 40, "f", 0.0)),
        ("e_max -0", planted2(good, s0 + 40, "I", 0x80000000)),
        ("safe 2", planted2(good, s1 + 44, "B", 2)),
        ("slot reserved", planted2(good, s0 + 46, "B", 1)),
        ("position overflow", planted2(good, s0 + 20, "i", 2**31 - 1 - 99)),
        # the gap an audit found in the C fuzzer: file CRC right, joint CRC wrong
        ("joint crc", planted2(good, s1 + 4, "I", 0x20C13BB7, joint_crcs=False)),
        ("changed record", planted2(good, 192 + 2, "h", 101, joint_crcs=False)),
        ("sample -32768", planted2(good, 204 + 4, "h", -32768)),
    ]
    return out


def test_corrupt_v2_tables_ShouldBeRejectedByBothForTheSameReason(c):
    for what, data in corrupt_variants2():
        st, _, _ = c.check(data)
        assert st != SCARA_OK, what
        with pytest.raises(vtab.VtabError) as e:
            vtab.decode_vtab(data)
        assert e.value.kind == KIND[st], f"{what}: C {st}, Python {e.value}"


def test_valid_v2_edge_values_ShouldBeAcceptedByBoth(c):
    good = readme_example2()
    for what, data in [("kp -0", planted2(good, 56, "I", 0x80000000)),
                       ("u_sat exactly max_abs", planted2(good, 44, "I", 1_500_000)),
                       ("q0 near the top", planted2(good, 52, "i", 2**31 - 1 - 300))]:
        st, _, _ = c.check(data)
        assert st == SCARA_OK, what
        vtab.decode_vtab(data)
