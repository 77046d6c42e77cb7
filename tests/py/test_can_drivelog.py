"""scara_can.read_log, the converter from a recorded run to arrays per joint (issue 11 item 1),
on logs written here with python-can's own writers from frames the DBC encodes: the 24-bit
position unwraps, the 8-bit record counter unwraps across gaps longer than 256 records, gaps
are reported, the decimation and the joint come from the log, and bad logs are refused with
a message saying what is missing. (The same reader on a real run: test_can_e2e.py.)"""

import subprocess
from pathlib import Path

import can
import numpy as np
import pytest
import scara_can

REPO = Path(__file__).resolve().parents[2]
DB = scara_can.load_dbc()
T = 1e-3  # drive tick


def frame(name, t, **sig):
    m = DB.get_message_by_name(name)
    return can.Message(timestamp=t, arbitration_id=m.frame_id, is_extended_id=False,
                       data=m.encode(sig), channel="vcan0")


def write_log(path, msgs):
    with can.Logger(str(path)) as w:  # the writer by suffix: .log candump, .asc Vector
        for m in msgs:
            w.on_message_received(m)


def run_frames(node=1, joint=0, n=1000, dec=1, drop=(), t0=100.0, counts=None, ctrl=True,
               loaded=True, dup=()):
    """Frames of one logged run: CTRL LOG, LOADED, then a LOG record every dec ticks."""
    msgs = []
    if ctrl:
        msgs.append(frame(f"CTRL_N{node}", t0 - 0.5, Opcode="LOG", Sid=3, LogDecimation=dec,
                          LogAlways=0))
    if loaded:
        msgs.append(frame(f"STATUS_N{node}", t0 - 0.4, Kind="LOADED", LdSid=3, LdState="LOADED",
                          LdJoint=joint, LdCrc=1))
    kept = []
    for i in range(n):
        k = i * dec
        if k in drop:
            continue
        c = counts[i] if counts is not None else 10 * i
        raw = ((int(c) + (1 << 23)) % (1 << 24)) - (1 << 23)  # what the 24-bit field carries
        volts = round(12.0 * np.sin(0.01 * i), 3)
        amps = round(-2.5 + 0.001 * (i % 5000), 3)
        m = frame(f"LOG_N{node}", t0 + k * T + 2e-4 * ((i * 7) % 3), LogSeq=i % 256, LogPos=raw,
                  LogVolt=volts, LogCurr=amps)
        msgs.append(m)
        kept.append((k, c, volts, amps))
        if i in dup:
            msgs.append(m)
    return msgs, kept


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_read_log_gives_per_joint_arrays_in_si_units(tmp_path, suffix):
    msgs, kept = run_frames(node=2, joint=1, n=600, dec=5)
    p = tmp_path / f"run{suffix}"
    write_log(p, msgs)
    out = scara_can.read_log(p)
    assert set(out) == {1}
    j = out[1]
    k, c, v, a = (np.array(x) for x in zip(*kept))
    assert j["node"] == 2 and j["decimation"] == 5 and j["missing"] == 0
    assert np.array_equal(j["k"], k)
    np.testing.assert_allclose(j["t"], k * T)
    assert np.array_equal(j["counts"], c)
    # LogVolt and LogCurr are whole mV and mA: the reader's floats are those values exactly
    # up to binary rounding of 0.001 steps (1e-9 V is far below one LSB)
    np.testing.assert_allclose(j["volts"], v, atol=1e-9)
    np.testing.assert_allclose(j["amps"], a, atol=1e-9)
    assert len(j["t_rx"]) == len(k)


def test_read_log_unwraps_the_24_bit_position(tmp_path):
    n = 4000
    counts = 8_388_000 + 12_000 * np.arange(n)  # wraps the 24-bit field more than 3 times
    msgs, _ = run_frames(n=n, counts=counts)
    write_log(tmp_path / "run.log", msgs)
    j = scara_can.read_log(tmp_path / "run.log")[0]
    assert np.array_equal(j["counts"], counts)
    assert j["counts"][-1] > 3 * (1 << 24)


def test_read_log_unwraps_the_record_counter_across_long_gaps(tmp_path):
    """600 records lost in a row (more than the 8-bit counter's 256) and some single ones:
    the time stamps place the records after the gap, and every gap is reported."""
    lost = set(range(1000, 1600)) | {10, 11, 2500}
    msgs, kept = run_frames(n=3000, drop=lost)
    write_log(tmp_path / "run.log", msgs)
    j = scara_can.read_log(tmp_path / "run.log")[0]
    assert np.array_equal(j["k"], [k for k, *_ in kept])
    assert j["gaps"].tolist() == [[9, 2], [999, 600], [2499, 1]]
    assert j["missing"] == 603


def test_read_log_drops_a_record_received_twice(tmp_path):
    msgs, kept = run_frames(n=300, dup={5, 200})
    write_log(tmp_path / "run.log", msgs)
    j = scara_can.read_log(tmp_path / "run.log")[0]
    assert np.array_equal(j["k"], [k for k, *_ in kept]) and j["missing"] == 0


def test_read_log_two_drives_two_joints(tmp_path):
    a, _ = run_frames(node=1, joint=0, n=500, dec=1)
    b, _ = run_frames(node=2, joint=1, n=250, dec=2)
    write_log(tmp_path / "run.log", sorted(a + b, key=lambda m: m.timestamp))
    out = scara_can.read_log(tmp_path / "run.log")
    assert {j: (r["node"], r["decimation"], len(r["k"])) for j, r in out.items()} == {
        0: (1, 1, 500), 1: (2, 2, 250)}


def test_read_log_without_joint_reports_maps_node_n_to_joint_n_minus_1(tmp_path):
    msgs, _ = run_frames(node=3, n=100, loaded=False)
    write_log(tmp_path / "run.log", msgs)
    assert list(scara_can.read_log(tmp_path / "run.log")) == [2]


def test_read_log_unknown_decimation_is_refused_unless_given(tmp_path):
    msgs, kept = run_frames(n=200, dec=4, ctrl=False)
    write_log(tmp_path / "run.log", msgs)
    with pytest.raises(scara_can.LogError, match="decimation"):
        scara_can.read_log(tmp_path / "run.log")
    j = scara_can.read_log(tmp_path / "run.log", decimation=4)[0]
    assert np.array_equal(j["k"], [k for k, *_ in kept])


def test_read_log_without_records_says_so(tmp_path):
    msgs, _ = run_frames(n=0)
    write_log(tmp_path / "run.log", msgs + [frame("HOST_HB", 1.0, HostState="RUN", HostSeq=1,
                                                  HostToken=5)])
    with pytest.raises(scara_can.LogError, match="no drive log records"):
        scara_can.read_log(tmp_path / "run.log")


def test_read_log_two_nodes_on_one_joint_is_refused(tmp_path):
    a, _ = run_frames(node=1, joint=0, n=50)
    b, _ = run_frames(node=2, joint=0, n=50)
    write_log(tmp_path / "run.log", a + b)
    with pytest.raises(scara_can.LogError, match="both play joint 0"):
        scara_can.read_log(tmp_path / "run.log")


def test_scara_can_log_writes_npz_and_summarises(tmp_path):
    msgs, kept = run_frames(n=400, drop={100})
    write_log(tmp_path / "run.log", msgs)
    out = tmp_path / "run.npz"
    exe = str(REPO / ".venv/bin/scara-can-log")
    r = subprocess.run([exe, str(tmp_path / "run.log")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "joint 1 (node 1): 399 records" in r.stdout and "1 missing in 1 gaps" in r.stdout
    # the aligned run for identification needs every record: refused, with the reason
    r = subprocess.run([exe, str(tmp_path / "run.log"), "-o", str(out)], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "records lost" in r.stderr and not out.exists(), r.stderr
    msgs, kept = run_frames(n=400)
    write_log(tmp_path / "full.log", msgs)
    r = subprocess.run([exe, str(tmp_path / "full.log"), "-o", str(out)], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    z = np.load(out)
    assert len(z["t"]) == 400 and z["counts"].shape == (400, 1)
    assert np.array_equal(z["counts"][:, 0], [c for _, c, *_ in kept])
    r = subprocess.run([exe, str(tmp_path / "none.log")], capture_output=True, text=True)
    assert r.returncode == 6 and "Traceback" not in r.stderr, r.stderr  # CLI_IO
