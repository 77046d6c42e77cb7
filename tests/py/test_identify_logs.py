"""Drive logs for identification: the LOG_Nn codec (tools/can/scara_canlog.py, layout from the
DBC through cantools), the simulated plant's records (scara_identify.simlog) and the refusals of
scara-identify: a bad log gives a clear error naming what is missing and writes nothing."""
import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from conftest import BUILD, ROOT

sys.path.insert(0, str(ROOT / "tools" / "identify"))
sys.path.insert(0, str(ROOT / "tools" / "can"))
import scara_canlog  # noqa: E402
from scara_identify import estimate, excite, simlog  # noqa: E402
from scara_identify.taskio import read_doc, write_task  # noqa: E402

NOMINAL = ROOT / "tools" / "tasks" / "thesis_spiral.json"
IDENTIFY = [sys.executable, "-m", "scara_identify", "identify"]


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """A planned motion of thesis_spiral (10 % voltage headroom) played by scara-sim on the
    nominal arm, as drive records (t, counts, volts, amps), and the task it used."""
    d = tmp_path_factory.mktemp("idlogs")
    doc, task = read_doc(NOMINAL)
    edoc = excite.excitation_doc(doc, task, None, "spiral_headroom")
    edoc["path"] = doc["path"]
    write_task(d / "task.json", edoc)
    assert excite.plan(d / "task.json", d / "plan")[0] == 0
    sim = simlog.run_sim(d / "task.json", d / "plan" / "table.vtab", d / "sim")
    _, etask = read_doc(d / "task.json")
    return simlog.sim_to_records(sim, etask, seed=7), d


def write(path, rec, keep=None):
    msgs = scara_canlog.encode_run(*rec)
    if keep is not None:
        msgs = [m for m in msgs if keep(m)]
    scara_canlog.write_log(path, msgs)
    return path


def run_identify(tmp_path, *logs):
    out = tmp_path / "identified.json"
    res = subprocess.run(IDENTIFY + [str(p) for p in logs] + ["--task", str(NOMINAL), "-o", str(out),
                                                              "--no-plots"],
                         capture_output=True, text=True, cwd=ROOT / "tools" / "identify")
    return res, out


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_canlog_round_trip_gives_the_records_back_quantised_by_the_dbc(tmp_path, records, suffix):
    (t, counts, volts, amps), _ = records
    run = scara_canlog.read_log(write(tmp_path / f"run{suffix}", (t, counts, volts, amps)), 2)
    np.testing.assert_array_equal(run.counts, counts)
    # LogVolt and LogCurr are 1 mV / 1 mA fields: the round trip is within half an LSB
    assert np.max(np.abs(run.volts - volts)) <= 0.0005 + 1e-12
    assert np.max(np.abs(run.amps - amps)) <= 0.0005 + 1e-12
    assert run.period == pytest.approx(0.001, rel=1e-9)
    assert run.nodes == (1, 2)


def test_canlog_unwraps_the_24_bit_position_counter(tmp_path, records):
    (t, counts, volts, amps), _ = records
    shifted = counts + (1 << 23) - 1 - counts[0]  # starts at the field's maximum: wraps at once
    run = scara_canlog.read_log(write(tmp_path / "wrap.log", (t, shifted, volts, amps)), 2)
    assert np.ptp(shifted[:, 0]) > 1000
    np.testing.assert_array_equal(run.counts - run.counts[0], shifted - shifted[0])


def test_simulated_records_follow_the_drive_log_model(records):
    """Counts are floor(N q cpr / 2 pi) of the simulated q; noise is seeded (same seed, same log)."""
    (t, counts, volts, amps), d = records
    sim = simlog.run_sim(d / "task.json", d / "plan" / "table.vtab", d / "sim2")
    _, task = read_doc(d / "task.json")
    again = simlog.sim_to_records(sim, task, seed=7)
    for a, b in zip(again, (t, counts, volts, amps)):
        np.testing.assert_array_equal(a, b)
    step = 2 * np.pi / (simlog.CPR * task.motors.gear)
    q = np.stack([sim["q1"], sim["q2"]], axis=1)
    assert np.all((counts * step <= q + 1e-12) & (q < (counts + 1) * step + 1e-12))
    # the noise is the stated one: 10 mV and 5 mA, within 5 % over thousands of samples
    assert np.std(volts - np.stack([sim["U1"], sim["U2"]], axis=1)) == pytest.approx(simlog.SIGMA_U, rel=0.05)
    assert np.std(amps - np.stack([sim["I1"], sim["I2"]], axis=1)) == pytest.approx(simlog.SIGMA_I, rel=0.05)


def test_identify_accepts_the_good_log(tmp_path, records):
    """The control for the refusals below: the same records, unspoilt, give an estimate."""
    rec, _ = records
    res, out = run_identify(tmp_path, write(tmp_path / "good.log", rec))
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text())["format"] == "scara-task/1"


def _spoil(rec, what):
    t, counts, volts, amps = (np.array(a, copy=True) for a in rec)
    if what == "short":
        return t[:300], counts[:300], volts[:300], amps[:300]
    if what == "still":
        counts[:, 1] = counts[0, 1]
    if what == "saturated":
        volts[1200:1210, 0] = 40.0  # beyond U_max, and beyond the LogVolt field
    return t, counts, volts, amps


@pytest.mark.parametrize("what, message", [
    ("short", "too short: 300 records"),
    ("still", "joint 2 never moves"),
    ("saturated", "joint 1: voltage saturated"),
])
def test_identify_refuses_a_bad_log_naming_what_is_missing(tmp_path, records, what, message):
    rec, _ = records
    res, out = run_identify(tmp_path, write(tmp_path / "bad.log", _spoil(rec, what)))
    assert res.returncode == 2
    assert message in res.stderr
    assert "bad.log" in res.stderr or what == "still"
    assert not out.exists()


def test_identify_refuses_lost_records(tmp_path, records):
    rec, _ = records
    t = rec[0]
    lost = set(np.round(t[1000:1005] * 1e6).astype(int))
    log = write(tmp_path / "gap.log", rec,
                keep=lambda m: not (m.arbitration_id == 0x381 and round(m.timestamp * 1e6) in lost))
    res, out = run_identify(tmp_path, log)
    assert res.returncode == 2
    assert "node 1: records lost after record 999" in res.stderr and "5 missing" in res.stderr
    assert not out.exists()


def test_identify_refuses_a_pause_in_the_timestamps_with_the_sequence_intact(tmp_path, records):
    """A drive that stops logging for 20 ms and resumes with the next LogSeq (no record counted
    as lost): the gap is in the timestamps alone, and it is refused as records lost."""
    (t, counts, volts, amps), _ = records
    paused = t.copy()
    paused[2000:] += 0.020
    res, out = run_identify(tmp_path, write(tmp_path / "pause.log", (paused, counts, volts, amps)))
    assert res.returncode == 2, res.stderr
    assert "node 1: records lost after record 1999" in res.stderr and "gap 21.000 ms" in res.stderr
    assert "pause.log" in res.stderr and not out.exists()


def test_identify_refuses_a_gap_in_arrays(tmp_path, records):
    """The same pause in .npz arrays (no LogSeq there: the timestamps are all there is)."""
    (t, counts, volts, amps), _ = records
    t = t.copy()
    t[2000:] += 0.020
    npz = tmp_path / "gap.npz"
    np.savez(npz, t=t, counts=counts, volts=volts, amps=amps, period=0.001)
    res, out = run_identify(tmp_path, npz)
    assert res.returncode == 2
    assert "gap.npz: records missing between t = " in res.stderr and "a gap cannot be differentiated" in res.stderr
    assert not out.exists()


def test_identify_refuses_a_log_without_a_joint(tmp_path, records):
    rec, _ = records
    log = write(tmp_path / "one.log", rec, keep=lambda m: m.arbitration_id == 0x381)
    res, out = run_identify(tmp_path, log)
    assert res.returncode == 2 and "no records from node(s) 2 (LOG_N2)" in res.stderr
    assert not out.exists()


def test_identify_refuses_nan_in_arrays(tmp_path, records):
    (t, counts, volts, amps), _ = records
    amps = amps.copy()
    amps[50, 1] = np.nan
    npz = tmp_path / "nan.npz"
    np.savez(npz, t=t, counts=counts, volts=volts, amps=amps, period=0.001)
    res, out = run_identify(tmp_path, npz)
    assert res.returncode == 2
    assert "amps is not finite (NaN or inf) at record 50, joint 2" in res.stderr
    assert not out.exists()


def test_identify_keeps_an_existing_output_when_refusing(tmp_path, records):
    rec, _ = records
    out = tmp_path / "identified.json"
    out.write_text("previous\n")
    res, _ = run_identify(tmp_path, write(tmp_path / "bad.log", _spoil(rec, "short")))
    assert res.returncode == 2 and out.read_text() == "previous\n"


def test_canlog_converter_writes_arrays_that_identify_reads(tmp_path, records):
    rec, _ = records
    log = write(tmp_path / "run.log", rec)
    npz = tmp_path / "run.npz"
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "can" / "scara_canlog.py"), str(log), "-o", str(npz)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    _, task = read_doc(NOMINAL)
    a = estimate.load_run(log, task, estimate.Settings())
    b = estimate.load_run(npz, task, estimate.Settings())
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.U, b.U)


def test_identify_writes_into_a_device_and_its_report_beside_it(tmp_path, records):
    """The identified task, the report and its plots are one output set (scara_ref.fileio): a
    device as the task file is written into, never renamed over (a private node as root)."""
    rec, _ = records
    log = write(tmp_path / "good.log", rec)
    if os.geteuid() == 0:
        null = tmp_path / "null"
        os.mknod(null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    else:
        null = "/dev/null"
    res = subprocess.run(IDENTIFY + [str(log), "--task", str(NOMINAL), "-o", str(null), "--report",
                                     str(tmp_path / "rep" / "r")],
                         capture_output=True, text=True, cwd=ROOT / "tools" / "identify")
    assert res.returncode == 0, res.stderr
    st = os.lstat(null)
    assert stat.S_ISCHR(st.st_mode) and os.minor(st.st_rdev) == 3
    assert sorted(p.name for p in (tmp_path / "rep").iterdir()) == ["r.json", "r_I.png", "r_U.png"]
    assert json.loads((tmp_path / "rep" / "r.json").read_text())["format"] == "scara-identify/1"


def test_simlog_refuses_an_unknown_log_format_before_simulating(tmp_path):
    d = tmp_path
    res = subprocess.run([sys.executable, "-m", "scara_identify", "simlog", str(NOMINAL), str(NOMINAL),
                          str(d / "missing.vtab"), "-o", str(d / "run.txt"), "--seed", "1"],
                         capture_output=True, text=True, cwd=ROOT / "tools" / "identify")
    assert res.returncode == 1 and "unknown log format '.txt'" in res.stderr and "Traceback" not in res.stderr
    assert sorted(p.name for p in d.iterdir()) == []
