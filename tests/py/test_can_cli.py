"""The CAN programs at their edges, without a CAN bus (on a kernel without AF_CAN, or with no
such interface, opening the bus fails, which is one of the error paths checked here):

- issue 12 item 9: every number is checked and a bad one is refused with a message naming
  the option (scara-stream --nodes 1,2,3,4,5 / --nodes 1,1 / --window 300, scara-drive
  --joint 256 ...);
- issue 12 item 8: the report is written whole or not at all, into a special file (never
  renamed over it), and a report that cannot be written is an error with a message;
- issue 12 item 10: the error exits run under AddressSanitizer with leak checks (the
  build/asan/bin programs), where a leak would turn the documented exit code into 1;
- the Python tools say what is wrong in one line (no traceback), read the table before they
  open the bus, and take python-can's --interface/--channel configuration.
"""

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scara_ref import vtab

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "can"))
from make_table import pattern_columns  # noqa: E402

ASAN_ENV = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
                UBSAN_OPTIONS="halt_on_error=1")
# an interface no test machine has: opening it fails whether or not the kernel has AF_CAN
NO_IF = "scaranone0"


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    p = tmp_path_factory.mktemp("can_cli") / "t.vtab"
    p.write_bytes(vtab.encode_vtab(pattern_columns(2, 300), 1_000_000, [1000, 1000]))
    return p


def prog(name, asan):
    p = REPO / "build" / ("asan/bin" if asan else "bin") / name
    if not p.exists():
        pytest.fail(f"{p} missing (make test builds it)")
    return str(p)


def run(args, env=None, timeout=60):
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=timeout,
                          stdin=subprocess.DEVNULL)


# ---- issue 12 item 9: bad arguments refused, naming the argument --------------------------

STREAM_BAD = [
    (["--nodes", "1,2,3,4,5"], "--nodes"),
    (["--nodes", "1,1"], "--nodes"),
    (["--nodes", "1", "--window", "300"], "--window"),
    (["--nodes", "1", "--window", "1"], "--window"),
    (["--nodes", "0"], "--nodes"),
    (["--nodes", "127"], "--nodes"),
    (["--nodes", "1,x"], "--nodes"),
    (["--nodes", "1,,2"], "--nodes"),
    (["--nodes", "1", "--joints", "4"], "--joints"),
    (["--nodes", "1", "--joints", "0"], "--joints"),
    (["--nodes", "1,2", "--joints", "0"], "--joints"),
    (["--nodes", "1,2", "--joints", "1,1"], "--joints"),
    (["--nodes", "1", "--start-delay", "0"], "--start-delay"),
    (["--nodes", "1", "--max-skew", "-1"], "--max-skew"),
    (["--nodes", "1", "--timeout", "abc"], "--timeout"),
    (["--nodes", "1", "--log-decimation", "256"], "--log-decimation"),
    (["--nodes", "1", "--bogus"], "--bogus"),
    (["--nodes", "1", "--window"], "--window"),
    (["--if"], "--if"),
]


@pytest.mark.parametrize("asan", [False, True], ids=["host", "asan"])
@pytest.mark.parametrize("args,named", STREAM_BAD, ids=[" ".join(a) for a, _ in STREAM_BAD])
def test_scara_stream_refuses_bad_argument_naming_it(table, asan, args, named):
    r = run([prog("scara-stream", asan), str(table), "--if", NO_IF, *args],
            env=ASAN_ENV if asan else None)
    assert r.returncode == 1, r.stderr
    assert named in r.stderr, r.stderr
    assert "Sanitizer" not in r.stderr


def test_scara_stream_names_what_is_missing(table):
    for args, missing in (([], "TABLE"), ([str(table)], "--if"), ([str(table), "--if", NO_IF],
                                                                   "--nodes")):
        r = run([prog("scara-stream", False), *args])
        assert r.returncode == 1 and f"missing {missing}" in r.stderr, r.stderr


def test_scara_stream_refuses_a_joint_the_table_does_not_have(table):
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1,2,3"])
    assert r.returncode == 1 and "no joint 3 for node 3" in r.stderr, r.stderr  # 1-based


DRIVE_BAD = [
    (["--node", "1", "--if", NO_IF, "--joint", "256"], "--joint"),
    (["--node", "1", "--if", NO_IF, "--joint", "4"], "--joint"),
    (["--node", "1", "--if", NO_IF, "--joint", "0"], "--joint"),
    (["--node", "0", "--if", NO_IF], "--node"),
    (["--node", "127", "--if", NO_IF], "--node"),
    (["--node", "1x", "--if", NO_IF], "--node"),
    (["--node", "1", "--if", NO_IF, "--period-us", "50"], "--period-us"),
    (["--node", "1", "--if", NO_IF, "--hb-timeout-ms", "0"], "--hb-timeout-ms"),
    (["--node", "1", "--if", NO_IF, "--tick-slack-us", "-5"], "--tick-slack-us"),
    (["--node", "1", "--if", NO_IF, "--bogus"], "--bogus"),
    (["--node", "1", "--if", NO_IF, "stray"], "stray"),
    (["--node", "1", "--if", NO_IF, "--if"], "--if"),
    (["--node", "1"], "--if"),
]


@pytest.mark.parametrize("asan", [False, True], ids=["host", "asan"])
@pytest.mark.parametrize("args,named", DRIVE_BAD, ids=[" ".join(a) for a, _ in DRIVE_BAD])
def test_scara_drive_refuses_bad_argument_naming_it(asan, args, named):
    r = run([prog("scara-drive", asan), *args], env=ASAN_ENV if asan else None)
    assert r.returncode == 1, r.stderr
    assert named in r.stderr, r.stderr
    assert "Sanitizer" not in r.stderr


def test_scara_drive_and_stream_help_go_to_stdout_with_exit_codes():
    for name in ("scara-drive", "scara-stream"):
        r = run([prog(name, False), "--help"])
        assert r.returncode == 0 and "usage:" in r.stdout and "exit codes:" in r.stdout, r


# ---- issue 12 item 10: error exits keep their codes under ASan (no leaks) -----------------

# the exit codes of tools/cli/cli_exit.h
CLI = {name: int(v) for name, v in re.findall(r"\b(CLI_[A-Z_]+) = (\d+)",
                                              (REPO / "tools/cli/cli_exit.h").read_text())}


def test_python_tools_use_the_exit_codes_of_cli_exit_h():
    from scara_can import cli as pycli
    for name, value in CLI.items():
        if hasattr(pycli, "EXIT_" + name[4:]):
            assert getattr(pycli, "EXIT_" + name[4:]) == value, name
    assert pycli.EXIT_BUS == CLI["CLI_BUS"] and pycli.EXIT_IO == CLI["CLI_IO"]


@pytest.mark.parametrize("case,code", [
    ("missing table", "CLI_IO"), ("invalid table", "CLI_INVALID_INPUT"), ("no bus", "CLI_BUS"),
    ("no bus, report", "CLI_BUS"), ("report under a file", "CLI_IO"),
    ("report is a folder", "CLI_IO")])
def test_scara_stream_error_exits_keep_their_code_under_asan(table, tmp_path, case, code):
    bad = tmp_path / "bad.vtab"
    bad.write_bytes(table.read_bytes()[:-1] + b"\x00")  # file CRC wrong
    afile = tmp_path / "afile"
    afile.write_text("x")
    args = {
        "missing table": [str(tmp_path / "none.vtab")],
        "invalid table": [str(bad)],
        "no bus": [str(table)],
        "no bus, report": [str(table), "--report", str(tmp_path / "r.json")],
        "report under a file": [str(table), "--report", str(afile / "r.json")],
        "report is a folder": [str(table), "--report", str(tmp_path)],
    }[case]
    r = run([prog("scara-stream", True), *args, "--if", NO_IF, "--nodes", "1"], env=ASAN_ENV)
    assert r.returncode == CLI[code], r.stderr
    assert "Sanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr
    assert "scara-stream:" in r.stderr


def test_scara_drive_error_exits_keep_their_code_under_asan(tmp_path):
    for args in (["--node", "1", "--if", NO_IF],
                 ["--node", "1", "--if", NO_IF, "--log", str(tmp_path / "d.log")]):
        r = run([prog("scara-drive", True), *args], env=ASAN_ENV)
        assert r.returncode == CLI["CLI_BUS"], r.stderr
        assert "Sanitizer" not in r.stderr and NO_IF in r.stderr, r.stderr


# ---- issue 12 item 8: the report -----------------------------------------------------------

def test_scara_stream_report_replaces_a_regular_file_whole(table, tmp_path):
    out = tmp_path / "r.json"
    out.write_text("old")
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1,2",
             "--report", str(out)])
    assert r.returncode == CLI["CLI_BUS"]  # the bus could not be opened: the report says so
    rep = json.loads(out.read_text())
    assert rep["exit"] == CLI["CLI_BUS"] and NO_IF in rep["why"] and len(rep["nodes"]) == 2
    assert [n["joint"] for n in rep["nodes"]] == [1, 2]  # 1-based, as everywhere
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary left


def test_scara_stream_report_checked_before_the_run(table, tmp_path):
    """A report path that cannot be written is refused before anything is sent."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", str(afile / "r.json")])
    assert r.returncode == CLI["CLI_IO"] and "--report" in r.stderr and "afile" in r.stderr, r.stderr
    assert NO_IF not in r.stderr  # refused before the bus was even opened


def test_scara_stream_report_creates_missing_folders(table, tmp_path):
    out = tmp_path / "a" / "b" / "r.json"
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", str(out)])
    assert r.returncode == CLI["CLI_BUS"] and json.loads(out.read_text())["nodes"][0]["node"] == 1


@pytest.mark.skipif(os.geteuid() != 0, reason="replacing /dev/null needs root to go wrong")
def test_scara_stream_report_into_dev_null_leaves_it_a_device(table):
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", "/dev/null"])
    assert r.returncode == CLI["CLI_BUS"]
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_scara_stream_report_into_dev_full_is_an_error_with_a_message(table):
    r = run([prog("scara-stream", True), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", "/dev/full"], env=ASAN_ENV)
    assert r.returncode == CLI["CLI_BUS"]  # the run's own code (the report failed as well)
    assert "/dev/full" in r.stderr and "No space left on device" in r.stderr, r.stderr
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_scara_stream_report_into_a_fifo_is_written_into(table, tmp_path):
    fifo = tmp_path / "report.fifo"
    os.mkfifo(fifo)
    reader = subprocess.Popen(["cat", str(fifo)], stdout=subprocess.PIPE, text=True)
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", str(fifo)])
    out, _ = reader.communicate(timeout=30)
    assert r.returncode == CLI["CLI_BUS"]
    assert json.loads(out)["exit"] == CLI["CLI_BUS"]
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_scara_stream_report_dash_is_stdout(table):
    r = run([prog("scara-stream", False), str(table), "--if", NO_IF, "--nodes", "1",
             "--report", "-", "--quiet"])
    assert json.loads(r.stdout)["nodes"][0]["n_samples"] == 300


# ---- the upload blob of either table version --------------------------------------------

SEG_BYTES = 6          # Data:48 in the DBC (SCARA_PROTO_SEG_BYTES)
UPLOAD_MAX = 6 * 16384  # the 14-bit segment index: bytes one upload carries, header included
LOOP = dict(q_lsb_p=1000, q0=0, u_sat_uv=24_000_000, u_hold=0, safe_state=0, kp=1.0, ki=0.0,
            kd=0.0, tau_d=0.0, e_max=0.1)


def v1_table(n):
    return vtab.encode_vtab(pattern_columns(2, n), 1_000_000, [1000, 1000])


def v2_table(n):
    q = np.cumsum(np.ones((2, n), dtype=np.int64), axis=1)
    return vtab.encode_vtab2(pattern_columns(2, n), q, 1_000_000, [1000, 1000], [LOOP, LOOP])


@pytest.mark.parametrize("make", [v1_table, v2_table], ids=["v1", "v2"])
def test_scara_stream_cuts_the_blob_of_either_version(tmp_path, make):
    """The engine is given each joint's whole blob (the reference's joint_blob: header + that
    joint's records, 2 or 4 bytes each), seen in the report's segments and table_crc."""
    data = make(300)
    t = tmp_path / "t.vtab"
    t.write_bytes(data)
    r = run([prog("scara-stream", True), str(t), "--if", NO_IF, "--nodes", "1,2",
             "--report", "-", "--quiet"], env=ASAN_ENV)
    assert r.returncode == CLI["CLI_BUS"], r.stderr
    header, _ = vtab.decode_vtab(data)
    for j, node in enumerate(json.loads(r.stdout)["nodes"]):
        blob = vtab.joint_blob(data, j)
        assert node["segments"] == -(-len(blob) // SEG_BYTES), (j, len(blob))
        assert node["table_crc"] == header["joint_crc"][j] and node["n_samples"] == 300


@pytest.mark.parametrize("make,fits", [(v1_table, (UPLOAD_MAX - 64) // 2),
                                       (v2_table, (UPLOAD_MAX - 192) // 4)], ids=["v1", "v2"])
def test_scara_stream_refuses_a_table_one_upload_cannot_carry(tmp_path, make, fits):
    """The largest table whose blob fits one upload is streamed (here: the bus is missing);
    one sample more is refused as invalid input before the bus is opened."""
    t = tmp_path / "t.vtab"
    t.write_bytes(make(fits))
    r = run([prog("scara-stream", False), str(t), "--if", NO_IF, "--nodes", "1"])
    assert r.returncode == CLI["CLI_BUS"], r.stderr
    t.write_bytes(make(fits + 1))
    r = run([prog("scara-stream", False), str(t), "--if", NO_IF, "--nodes", "1"])
    assert r.returncode == CLI["CLI_INVALID_INPUT"], r.stderr
    assert f"{fits + 1} samples per joint" in r.stderr and str(UPLOAD_MAX) in r.stderr, r.stderr
    assert NO_IF not in r.stderr


# ---- the Python tools ------------------------------------------------------------------------

def pytool(name, *args):
    exe = REPO / ".venv" / "bin" / name
    if not exe.exists():
        pytest.fail(f"{exe} missing (make deps installs tools/can)")
    return run([str(exe), *args])


def test_python_streamer_reads_the_table_before_opening_the_bus(table, tmp_path):
    bad = tmp_path / "bad.vtab"
    bad.write_bytes(table.read_bytes()[:-1] + b"\x00")
    r = pytool("scara-can-stream", str(bad), "-i", "socketcan", "-c", NO_IF)
    assert r.returncode == CLI["CLI_INVALID_INPUT"], r.stderr
    assert "checksum mismatch" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "bus" not in r.stderr


def test_python_streamer_says_why_the_bus_did_not_open(table):
    r = pytool("scara-can-stream", str(table), "-i", "socketcan", "-c", NO_IF)
    assert r.returncode == CLI["CLI_BUS"], r.stderr
    assert "cannot open the CAN bus" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_python_streamer_takes_python_cans_interface_option(table):
    """-i virtual opens python-can's in-process bus (no socketcan hard-coded): nobody answers
    there, so the streamer times out waiting for the drive's INFO (no node)."""
    r = pytool("scara-can-stream", str(table), "-i", "virtual", "-c", "scara-test", "--nodes", "1")
    assert r.returncode == CLI["CLI_NO_NODE"], r.stderr
    assert "timeout waiting for info" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("args", [["--nodes", "1,1"], ["--nodes", "0"], ["--window", "300"]])
def test_python_streamer_refuses_bad_arguments_with_exit_1(table, args):
    r = pytool("scara-can-stream", str(table), "-i", "virtual", "-c", "x", *args)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("make,hs,rec", [(v1_table, 64, 2), (v2_table, 192, 4)], ids=["v1", "v2"])
def test_python_joint_blob_is_the_whole_header_and_the_joints_records(make, hs, rec):
    import scara_can
    data = make(301)
    header, _ = vtab.decode_vtab(data)
    for j in range(2):
        blob, crc, _ = scara_can.joint_blob(data, j)
        assert blob[:hs] == data[:hs] and len(blob) == hs + rec * 301
        assert blob[hs:] == data[hs + j * rec * 301:hs + (j + 1) * rec * 301]
        assert crc == header["joint_crc"][j] == vtab.crc32c(blob[hs:])


@pytest.mark.parametrize("make,fits", [(v1_table, (UPLOAD_MAX - 64) // 2),
                                       (v2_table, (UPLOAD_MAX - 192) // 4)], ids=["v1", "v2"])
def test_python_streamer_refuses_a_table_one_upload_cannot_carry(tmp_path, make, fits):
    t = tmp_path / "t.vtab"
    t.write_bytes(make(fits))
    r = pytool("scara-can-stream", str(t), "-i", "socketcan", "-c", NO_IF)
    assert r.returncode == CLI["CLI_BUS"], r.stderr
    t.write_bytes(make(fits + 1))
    r = pytool("scara-can-stream", str(t), "-i", "socketcan", "-c", NO_IF)
    assert r.returncode == CLI["CLI_INVALID_INPUT"], r.stderr
    assert str(UPLOAD_MAX) in r.stderr and NO_IF not in r.stderr, r.stderr


def test_python_monitor_missing_log_is_one_line(tmp_path):
    r = pytool("scara-can-monitor", "--log", str(tmp_path / "none.log"))
    assert r.returncode == CLI["CLI_IO"] and "Traceback" not in r.stderr, r.stderr


# ---- the drive plant of a planned joint (scara_can.plant: tools/demo_stream.sh, the e2e run) --

def _plan_json(tmp_path, inertias):
    """plan.json as far as the plant reads it: the loop's inertia of each joint."""
    p = tmp_path / "plan.json"
    p.write_text(json.dumps({"table": {"loop": [{"inertia": x} for x in inertias]}}))
    return p


def _spec(text):
    return {k: float(v) for k, v in (kv.split("=") for kv in text.split(","))}


def test_plant_spec_is_the_joints_task_model_with_the_plans_inertia_and_rrps_gravity(tmp_path):
    from scara_can.plant import plant_spec
    task_file = REPO / "tools" / "tasks" / "thesis_rrp.json"
    task = json.loads(task_file.read_text())
    plan = _plan_json(tmp_path, [0.25, 0.125, 0.0625])
    for joint in (1, 2, 3):
        j, mot, fr = joint - 1, task["motors"][joint - 1], task["robot"]["friction"]
        got = _spec(plant_spec(task_file, plan, joint))
        assert got == {"J": [0.25, 0.125, 0.0625][j], "Fv": fr["viscous"][j], "Fs": fr["coulomb"][j],
                       "eps": fr["smoothing"], "R": mot["R"], "L": mot["L"], "Kt": mot["Kt"], "Kb": mot["Kb"],
                       "N": mot["gear"],
                       # the vertical axis carries m3 g, pulling towards growing d; the others none
                       "G": -task["robot"]["m3"] * task["robot"]["g"] if joint == 3 else 0.0}


def test_plant_spec_is_accepted_by_scara_drive_and_a_joint_the_task_lacks_is_refused(tmp_path):
    task_file = REPO / "tools" / "tasks" / "thesis_spiral.json"
    plan = _plan_json(tmp_path, [0.5, 0.25])
    cmd = [sys.executable, "-m", "scara_can.plant", str(task_file), str(plan)]
    good = run(cmd + ["2"])
    assert good.returncode == 0, good.stderr
    # the drive parses the spec before it opens the bus: past the spec, it fails on the interface
    drive = run([prog("scara-drive", False), "--node", "1", "--if", NO_IF, "--plant", good.stdout.strip()])
    assert drive.returncode == 10, drive.stderr
    assert "--plant" not in drive.stderr
    bad = run(cmd + ["3"])
    assert bad.returncode == 1 and "joint 3: the task has joints 1..2" in bad.stderr, bad.stderr
    assert "Traceback" not in bad.stderr
