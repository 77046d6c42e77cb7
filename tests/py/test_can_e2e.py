"""End to end over a real Linux vcan (tests/vm/vcan_run.sh, one boot for the whole module):
scara-stream -> two scara-drive processes, python-can streamer -> C drive, host killed
mid-run, a version-2 table in closed loop against simulated joints, and the candump log of it
all decoded with the DBC. The scenario itself is
tests/can/e2e_scenario.sh; this file only runs it once and checks what it left behind."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools" / "can"))
import scara_canlib as lib  # noqa: E402

OUT = REPO / "build" / "can-e2e"
HARNESS = REPO / "tests" / "vm" / "vcan_run.sh"


@pytest.fixture(scope="module")
def run():
    if not HARNESS.exists():
        pytest.skip("tests/vm/vcan_run.sh not present")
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
    hdr, cols = lib.read_vtab(run / "table.vtab")
    for nd in rep["nodes"]:
        assert nd["played_crc"] == nd["table_crc"] == hdr["joint_crc"][nd["joint"]]
    print(f"\nupload {rep['upload_s']:.3f} s, {rep['data_frames']} DATA frames, "
          f"{rep['data_frames'] / rep['upload_s']:.0f} frames/s, resent {rep['resent']}")


@pytest.mark.parametrize("node", [1, 2])
def test_can_e2e_applied_samples_equal_table_bit_for_bit(run, node):
    hdr, cols = lib.read_vtab(run / "table.vtab")
    samples, outside = played(run / f"drive{node}.log")
    assert outside == 0
    assert [samples.get(k) for k in range(hdr["n_samples"])] == cols[node - 1]
    e = end_line(run / f"drive{node}.log")
    assert e["state"] == "DONE" and int(e["played_crc"], 16) == hdr["joint_crc"][node - 1]
    assert rc(run, f"drive{node}") == 0


def test_can_e2e_drives_start_together(run):
    t = []
    for node in (1, 2):
        for line in (run / f"drive{node}.log").read_text().splitlines():
            p = line.split()
            if p[0] == "O" and p[2] == "RUNNING" and p[3] == "0":
                t.append(int(p[1]))
                break
    print(f"\nsample 0 applied {abs(t[0] - t[1])} us apart")
    assert abs(t[0] - t[1]) < 5000


def test_can_e2e_python_streamer_interoperates_with_c_drive(run):
    assert rc(run, "pystream") == 0, (run / "pystream.err").read_text()[-2000:]
    hdr, cols = lib.read_vtab(run / "small.vtab")
    samples, outside = played(run / "drive_py.log")
    assert outside == 0
    assert [samples.get(k) for k in range(hdr["n_samples"])] == cols[0]


def test_can_e2e_host_killed_mid_run_drive_safe_then_cleared(run):
    lines = (run / "drive_kill.log").read_text().splitlines()
    states = [ln.split()[2] for ln in lines if ln.startswith("O ")]
    assert "RUNNING" in states and "FAULT" in states
    i = states.index("FAULT")
    assert all(int(ln.split()[4]) == 0 for ln in [x for x in lines if x.startswith("O ")][i:]
               if ln.split()[2] != "RUNNING")
    assert rc(run, "kill2") == 0, (run / "kill2.err").read_text()[-2000:]
    e = end_line(run / "drive_kill.log")
    assert int(e["hb_timeouts"]) >= 1 and int(e["faults"]) >= 1


def test_can_e2e_candump_log_decodes_completely_with_dbc(run):
    r = subprocess.run([sys.executable, "tools/can/monitor.py", "--log", str(run / "run.log"),
                        "--strict", "--quiet"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert " 0 undecoded" in r.stderr
    print("\n" + r.stderr)


@pytest.mark.parametrize("ext", ["asc", "blf"])
def test_can_e2e_python_logger_writes_asc_and_blf(run, ext):
    assert rc(run, "logger") == 0
    msgs = list(can.LogReader(str(run / f"py.{ext}")))
    assert len(msgs) > 100
    db = lib.load_dbc()
    ids = {m.frame_id for m in db.messages}
    assert all(m.arbitration_id in ids for m in msgs if not m.is_error_frame)


# ---- version 2: closed loop against simulated joints (scenario step 4) -----------------------

# 1 mrad: the drives' plants are decoupled single joints (tests/can/plant_args.py) while the
# feed-forward carries the arm's coupling torques, a model error the loop has to correct;
# measured 1.5e-4 (joint 1) and 3.5e-4 rad (joint 2) under QEMU. Open loop the same table
# leaves such a plant centimetres off within a second.
V2_TRACK_TOL = 1e-3


def v2_table(run):
    sys.path.insert(0, str(REPO / "reference_py"))
    from scara_ref import vtab

    return vtab.decode_vtab((run / "v2plan" / "table.vtab").read_bytes())


def test_can_e2e_v2_table_uploads_and_plays_with_done_crcs_equal_table(run):
    assert rc(run, "stream_v2") == 0, (run / "stream_v2.err").read_text()[-2000:]
    hdr, _ = v2_table(run)
    assert hdr["version"] == 2
    rep = json.loads((run / "stream_v2.json").read_text())
    for nd in rep["nodes"]:
        assert nd["played_crc"] == nd["table_crc"] == hdr["joint_crc"][nd["joint"]]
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
