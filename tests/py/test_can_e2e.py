"""End to end over a real Linux vcan (tools/vcan/vcan_run.sh, one boot for the whole module):
scara-stream -> two scara-drive processes, python-can streamer -> C drive (a version-1 and a
version-2 table), host killed mid-run while an impostor keeps beating, a drive stopped by
SIGTERM, a logged run recorded by python-can, a version-2 table in closed loop against
simulated joints, and the candump log of it all decoded with the DBC. The scenario itself is tests/can/e2e_scenario.sh; this file only
runs it once and checks what it left behind."""
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import can
import numpy as np
import pytest
import scara_can
from scara_ref import vtab

REPO = Path(__file__).resolve().parents[2]
VENV_BIN = REPO / ".venv" / "bin"
# the exit codes of tools/cli/cli_exit.h
CLI = {name: int(v) for name, v in re.findall(r"\b(CLI_[A-Z_]+) = (\d+)",
                                              (REPO / "tools/cli/cli_exit.h").read_text())}

OUT = REPO / "build" / "can-e2e"
HARNESS = REPO / "tools" / "vcan" / "vcan_run.sh"


@pytest.fixture(scope="module")
def run():
    if not HARNESS.exists():
        pytest.skip("tools/vcan/vcan_run.sh not present")
    for b in ("scara-drive", "scara-stream"):
        if not (REPO / "build" / "bin" / b).exists():
            pytest.fail(f"build/bin/{b} missing (make all)")
    if OUT.exists():
        for p in OUT.iterdir():
            shutil.rmtree(p) if p.is_dir() else p.unlink()  # v2plan/ is a folder
    r = subprocess.run([str(HARNESS), "--timeout", "400", "--out", str(OUT), "--",
                        "bash", "tests/can/e2e_scenario.sh"], cwd=REPO,
                       capture_output=True, text=True, timeout=460)
    assert (OUT / "finished").exists(), f"scenario did not finish: rc {r.returncode}\n{r.stderr[-3000:]}"
    return OUT


def rc(out, name):
    return int((out / f"{name}.rc").read_text().strip())


def played(log):
    """Samples applied while RUNNING, by index; and whether anything non-zero came outside."""
    samples, outside = {}, 0
    for line in Path(log).read_text().splitlines():
        p = line.split()
        if p[0] != "O":
            continue
        if p[2] == "RUNNING":
            samples[int(p[3])] = int(p[4])
        elif int(p[4]) != 0:
            outside += 1
    return samples, outside


def end_line(log):
    last = Path(log).read_text().splitlines()[-1]
    assert last.startswith("END "), last
    return dict(kv.split("=", 1) for kv in last.split()[1:])


def test_can_e2e_c_streamer_two_drives_done_crcs_equal_table(run):
    assert rc(run, "stream") == 0, (run / "stream.err").read_text()[-2000:]
    rep = json.loads((run / "stream.json").read_text())
    hdr, cols = vtab.read_vtab(run / "table.vtab")
    for nd in rep["nodes"]:  # "joint" is 1-based, as in every program
        assert nd["played_crc"] == nd["table_crc"] == hdr["joint_crc"][nd["joint"] - 1]
    print(f"\nupload {rep['upload_s']:.3f} s, {rep['data_frames']} DATA frames, "
          f"{rep['data_frames'] / rep['upload_s']:.0f} frames/s, resent {rep['resent']}")


@pytest.mark.parametrize("node", [1, 2])
def test_can_e2e_applied_samples_equal_table_bit_for_bit(run, node):
    hdr, cols = vtab.read_vtab(run / "table.vtab")
    samples, outside = played(run / f"drive{node}.log")
    assert outside == 0
    assert [samples.get(k) for k in range(hdr["n_samples"])] == cols[node - 1].tolist()
    e = end_line(run / f"drive{node}.log")
    assert e["state"] == "DONE" and int(e["played_crc"], 16) == hdr["joint_crc"][node - 1]
    assert rc(run, f"drive{node}") == 0


# the drives' tick slack in e2e_scenario.sh (E2E_TICK_SLACK_US): a tick later than this faults
# the drive (MISSED_TICK), so no sample of a run that finished is applied later than this
E2E_TICK_SLACK_US = 3_000_000


def test_can_e2e_drives_start_together(run):
    """Both drives schedule sample 0 for the instant the broadcast START names (from the
    kernel receive time stamp of one frame); each applies it at that instant or later, by
    its process's scheduling (in the emulated VM, under load, up to hundreds of ms)."""
    due, applied = [], []
    for node in (1, 2):
        lines = [ln.split() for ln in (run / f"drive{node}.log").read_text().splitlines()]
        due.append(next(int(p[1]) for p in lines if p[0] == "A"))
        applied.append(next(int(p[1]) for p in lines if p[0] == "O" and p[2] == "RUNNING"
                            and p[3] == "0"))
    late = [a - d for a, d in zip(applied, due)]
    print(f"\nsample 0 due {abs(due[0] - due[1])} us apart, applied {late[0]} / {late[1]} us "
          f"after it ({abs(applied[0] - applied[1])} us apart)")
    # same clock, one frame's time stamp: only a lost first copy of START (then the host's
    # estimate of a later copy's lateness) can part them, by its send jitter
    assert abs(due[0] - due[1]) <= 2000
    # never early (the tick timer is armed for that instant); how late is the VM's scheduling,
    # which the spread of the applied instants measures, not the protocol: bounded only by
    # the slack within which the drive would not have faulted
    assert all(0 <= x <= E2E_TICK_SLACK_US for x in late), late


def test_can_e2e_python_streamer_interoperates_with_c_drive(run):
    assert rc(run, "pystream") == 0, (run / "pystream.err").read_text()[-2000:]
    hdr, cols = vtab.read_vtab(run / "small.vtab")
    samples, outside = played(run / "drive_py.log")
    assert outside == 0
    assert [samples.get(k) for k in range(hdr["n_samples"])] == cols[0].tolist()


def test_can_e2e_python_streamer_plays_a_v2_table_on_a_c_drive(run):
    """The Python streamer's blob of a version-2 table (whole header, 4-byte records) is the
    one the C drive checks: loaded, played in closed loop, DONE with the table's CRC."""
    assert rc(run, "pystream_v2") == 0, (run / "pystream_v2.err").read_text()[-2000:]
    hdr, _ = vtab.decode_vtab((run / "v2plan" / "table.vtab").read_bytes())
    assert hdr["version"] == 2
    nd = json.loads((run / "pystream_v2.json").read_text())["nodes"][0]
    assert nd["played_crc"] == nd["table_crc"] == hdr["joint_crc"][0]
    assert nd["data_frames"] >= -(-(192 + 4 * hdr["n_samples"]) // 6)  # every segment sent
    e = end_line(run / "drive_pyv2.log")
    assert int(e["k"]) == hdr["n_samples"] and e["fault"] == "0x0000"
    assert int(e["played_crc"], 16) == hdr["joint_crc"][0]
    assert rc(run, "drive_pyv2") == 0


def test_can_e2e_host_killed_mid_run_drive_safe_despite_impostor_then_cleared(run):
    """Issue 12 item 2: after the host is killed, another node goes on with its heartbeats
    (the next sequence numbers); the drive, bound to the run that armed it, faults anyway."""
    imp = (run / "impostor.out").read_text()
    assert rc(run, "impostor") == 0, imp
    assert int(imp.split()[1]) >= 100, imp  # >= 1 s of the impostor's heartbeats
    lines = (run / "drive_kill.log").read_text().splitlines()
    outs = [ln.split() for ln in lines if ln.startswith("O ")]
    states = [o[2] for o in outs]
    assert "RUNNING" in states and "FAULT" in states
    i = states.index("FAULT")
    assert all(int(o[4]) == 0 for o in outs[i:] if o[2] != "RUNNING")
    k_played = max(int(o[3]) for o in outs if o[2] == "RUNNING")
    assert k_played < 14000, "the drive played on with nobody but the impostor"
    e = end_line(run / "drive_kill.log")
    assert int(e["hb_timeouts"]) >= 1 and int(e["faults"]) >= 1
    assert int(e["hb_foreign"]) >= 50  # the impostor's, ignored
    assert rc(run, "kill2") == 0, (run / "kill2.err").read_text()[-2000:]


def test_can_e2e_sigterm_to_a_playing_drive_applies_zero_volts_first(run):
    """Issue 12 item 6: the log of a drive stopped by SIGTERM ends on 0 V, in FAULT (HALT)."""
    outs = [ln.split() for ln in (run / "drive_term.log").read_text().splitlines()
            if ln.startswith("O ")]
    running = [o for o in outs if o[2] == "RUNNING"]
    assert sum(int(o[4]) != 0 for o in running) > 500, "the drive was not playing yet"
    assert outs[-1][2] == "FAULT" and outs[-1][4] == "0" and outs[-1][5] == "0", outs[-1]
    e = end_line(run / "drive_term.log")
    assert e["state"] == "FAULT" and int(e["fault"], 16) == 0xFF09
    assert rc(run, "drive_term") == CLI["CLI_INTERRUPTED"]
    assert rc(run, "term") == CLI["CLI_FAULT"], (run / "term.err").read_text()[-2000:]


def test_can_e2e_report_into_dev_full_fails_loudly_and_stays_a_device(run):
    """Issue 12 item 8: a report that cannot be written is an error, with a message; a
    special file is written into, never replaced."""
    err = (run / "ident.err").read_text()
    assert rc(run, "ident") == CLI["CLI_IO"], err
    assert "/dev/full" in err and "No space left on device" in err, err
    assert (run / "devfull.type").read_text().strip() == "character special file"
    hdr, _ = vtab.read_vtab(run / "small.vtab")
    e = end_line(run / "drive_ident.log")  # the run itself went well
    assert e["state"] == "DONE" and int(e["played_crc"], 16) == hdr["joint_crc"][0]


def plant_model(volts, ks, period=1e-3):
    """The joint behind the logged run (e2e_scenario.sh LOG_PLANT, scara-drive --plant
    --encoder-cpr 4096: firmware/port/linux/sim_plant.c), integrated again here the same way:
    RK4, 20 steps a tick, from rest at 0; (amps, counts) at the ticks ks."""
    J, Fv, R, L, Kt, Kb, N = 0.01, 0.01, 2.0, 0.002, 0.05, 0.05, 10.0
    scale = 2.0 * math.pi / (4096 * N)
    h = period / 20

    def deriv(x, u):
        tau = N * Kt * x[2] - Fv * x[1]  # Fs = G = 0
        return (x[1], tau / J, (u - R * x[2] - Kb * N * x[1]) / L)

    x = [0.0, 0.0, 0.0]
    want = set(int(k) for k in ks)
    out = {}
    for k in range(int(max(ks)) + 1):
        if k in want:
            out[k] = (round(x[2] * 1000) / 1000, math.floor(x[0] / scale))
        u = volts[k]
        for _ in range(20):
            k1 = deriv(x, u)
            k2 = deriv([x[i] + 0.5 * h * k1[i] for i in range(3)], u)
            k3 = deriv([x[i] + 0.5 * h * k2[i] for i in range(3)], u)
            k4 = deriv([x[i] + h * k3[i] for i in range(3)], u)
            x = [x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(3)]
    return np.array([out[int(k)][0] for k in ks]), np.array([out[int(k)][1] for k in ks])


def test_can_e2e_logged_run_recorded_by_python_can_reads_into_arrays(run):
    """Issue 11 item 1: the drive's LOG records of a run (decimation 4), recorded with
    python -m can.logger as a candump .log, read back per joint by scara_can.read_log."""
    assert rc(run, "ident_logger") == 0, (run / "ident_logger.err").read_text()[-2000:]
    hdr, cols = vtab.read_vtab(run / "small.vtab")
    logs = scara_can.read_log(run / "ident.log")
    assert set(logs) == {0}
    j = logs[0]
    assert j["node"] == 1 and j["decimation"] == 4  # from the CTRL LOG frame in the log
    k = j["k"]
    assert np.all(k % 4 == 0) and np.all(np.diff(k) > 0) and k[-1] < hdr["n_samples"]
    # every record received, plus every one reported missing, covers the run
    assert len(k) + j["missing"] == (k[-1] - k[0]) // 4 + 1
    # python's logger in the emulated VM drops frames when the guest stalls (the drive sent
    # every record: its tx_dropped is 0); at least half must arrive for the checks below
    assert int(end_line(run / "drive_ident.log")["tx_dropped"]) == 0
    assert len(k) >= 0.5 * hdr["n_samples"] / 4, f"{len(k)} records, {j['missing']} missing"
    # LogVolt is the applied sample (1 mV per LSB in this table): exact
    assert np.array_equal(np.round(j["volts"] * 1000).astype(int), cols[0][k].astype(int))
    np.testing.assert_allclose(j["t"], k * 1e-3)
    # the simulated joint, integrated again: record k carries the state after samples
    # 0..k-1 were each applied for one tick (the encoder and the current of the drive's port)
    amps, counts = plant_model(cols[0].astype(float) * 1e-3, k)
    assert np.max(np.abs(j["amps"] - amps)) <= 0.0011  # 1 mA fields, rounded twice
    assert np.max(np.abs(j["counts"] - j["counts"][0] - (counts - counts[0]))) <= 1
    assert np.ptp(j["counts"]) > 100
    print(f"\n{len(k)} records, {j['missing']} missing in {len(j['gaps'])} gaps")


def test_can_e2e_candump_log_decodes_completely_with_dbc(run):
    r = subprocess.run([str(VENV_BIN / "scara-can-monitor"), "--log", str(run / "run.log"),
                        "--strict", "--quiet"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert " 0 undecoded" in r.stderr
    print("\n" + r.stderr)


@pytest.mark.parametrize("ext", ["asc", "blf"])
def test_can_e2e_python_can_logger_writes_asc_and_logconvert_blf(run, ext):
    assert rc(run, "logger") == 0, (run / "logger.err").read_text()[-2000:]
    assert rc(run, "logconvert") == 0, (run / "logconvert.out").read_text()[-2000:]
    msgs = list(can.LogReader(str(run / f"py.{ext}")))
    assert len(msgs) > 100
    ids = {m.frame_id for m in scara_can.load_dbc().messages}
    assert all(m.arbitration_id in ids for m in msgs if not m.is_error_frame)


# ---- version 2: closed loop against simulated joints (scenario step 4) -----------------------

# 1 mrad: the drives' plants are decoupled single joints (scara_can.plant) while the
# feed-forward carries the arm's coupling torques, a model error the loop has to correct;
# measured 1.5e-4 (joint 1) and 3.5e-4 rad (joint 2) under QEMU. Open loop the same table
# leaves such a plant centimetres off within a second.
V2_TRACK_TOL = 1e-3


def v2_table(run):
    return vtab.decode_vtab((run / "v2plan" / "table.vtab").read_bytes())


def test_can_e2e_v2_table_uploads_and_plays_with_done_crcs_equal_table(run):
    assert rc(run, "stream_v2") == 0, (run / "stream_v2.err").read_text()[-2000:]
    hdr, _ = v2_table(run)
    assert hdr["version"] == 2
    rep = json.loads((run / "stream_v2.json").read_text())
    for nd in rep["nodes"]:  # "joint" is 1-based, as in every program
        assert nd["played_crc"] == nd["table_crc"] == hdr["joint_crc"][nd["joint"] - 1]
    for node in (1, 2):
        assert rc(run, f"drive_v2_{node}") == 0
        e = end_line(run / f"drive_v2_{node}.log")
        # after DONE the drive holds the last reference: still RUNNING, no fault
        assert e["state"] == "RUNNING" and e["fault"] == "0x0000"
        assert int(e["k"]) == hdr["n_samples"]
        assert int(e["played_crc"], 16) == hdr["joint_crc"][node - 1]


@pytest.mark.parametrize("node", [1, 2])
def test_can_e2e_v2_loop_closes_on_the_simulated_encoder(run, node):
    hdr, samples = v2_table(run)
    j = node - 1
    lp = hdr["loop"][j]
    lsb = lp["q_lsb_p"] * 1e-12
    ref = np.concatenate(([lp["q0"]], hdr["q"][j])) * lsb  # r[k]: the reference at tick k
    ks, qs = [], []
    applied = {}
    for line in (run / f"drive_v2_{node}.log").read_text().splitlines():
        p = line.split()
        if p[0] == "P":
            ks.append(int(p[2]))
            qs.append(float(p[3]))
        elif p[0] == "O" and p[2] == "RUNNING":
            applied.setdefault(int(p[3]), int(p[4]))
    ks, qs = np.array(ks), np.array(qs)
    assert ks.max() == hdr["n_samples"] and np.all(np.diff(ks) >= 0)
    err = np.abs(qs - ref[ks])
    print(f"\njoint {node}: largest tracking error {err.max():.3g} rad over {len(ks)} ticks")
    assert err.max() <= V2_TRACK_TOL
    # the loop acts: the applied voltages are not the feed-forward alone
    ff = samples[j]
    differ = sum(1 for k, s in applied.items() if k < hdr["n_samples"] and s != ff[k])
    assert differ > hdr["n_samples"] // 2
