"""Self-test of tools/vcan/vcan_run.sh, the real-SocketCAN (vcan) test harness.

Three runs of the harness (on a host without AF_CAN each is a QEMU boot of about
7-10 s; the last two run concurrently):

1. --ifaces 2: python-can sends 100 frames on vcan0 from one can.Bus and receives them
   on another, vcan1 exists, candump/cansend (can-utils) work, and the environment,
   the working directory, --out/VCAN_OUT and writes into the repository get through.
2. COMMAND's exit status 3 and its stdout/stderr come back; on the way it runs the
   harness again inside the first one, which then takes the direct (host-kernel) path.
3. --timeout: a COMMAND that runs too long is killed and the harness exits 124.
"""

import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HARNESS = REPO / "tools" / "vcan" / "vcan_run.sh"
RUN_TIMEOUT = 300  # seconds, per harness run (a boot takes about 10 s)

# Runs inside the harness. Prints "CHECK <name> ok" for each check that passed and
# fails (non-zero exit, traceback) on the first one that does not.
CAN_SCRIPT = r'''
import os, subprocess, sys, time
import can

def ok(name, detail=""):
    print("CHECK", name, "ok", detail, flush=True)

token, repo_file = sys.argv[1], sys.argv[2]
assert os.environ.get("VCAN_SELFTEST_TOKEN") == token, "environment not passed"
ok("env")
print("CWD", os.getcwd(), flush=True)
print("MODE", os.environ.get("VCAN_MODE"), flush=True)
assert os.environ.get("VCAN_IFACES") == "vcan0 vcan1", os.environ.get("VCAN_IFACES")

for iface in ("vcan0", "vcan1"):
    mtu = int(open(f"/sys/class/net/{iface}/mtu").read())
    assert mtu == 16, f"{iface}: mtu {mtu}, want 16 (classic CAN)"
    flags = int(open(f"/sys/class/net/{iface}/flags").read(), 16)
    assert flags & 1, f"{iface} is not up"
ok("ifaces", "vcan0 vcan1 mtu 16 up")

# python-can: 100 frames from one Bus to another on vcan0.
N = 100
rx = can.Bus(interface="socketcan", channel="vcan0")
tx = can.Bus(interface="socketcan", channel="vcan0")
try:
    sent = [can.Message(arbitration_id=0x100 + i, is_extended_id=False,
                        data=bytes([i, 255 - i, i ^ 0x5A, 0, 1, 2, 3, i]))
            for i in range(N)]
    t0 = time.monotonic()
    for m in sent:
        tx.send(m, timeout=1.0)
    got = []
    while len(got) < N:
        m = rx.recv(timeout=5.0)
        assert m is not None, f"timed out after {len(got)} of {N} frames"
        if not m.is_error_frame:
            got.append(m)
    dt = time.monotonic() - t0
    for a, b in zip(sent, got):
        assert (a.arbitration_id, bytes(a.data)) == (b.arbitration_id, bytes(b.data)), (a, b)
    assert rx.recv(timeout=0.2) is None, "more frames than were sent"
finally:
    rx.shutdown()
    tx.shutdown()
ok("python_can", f"{N} frames in order in {dt:.3f} s")

bus1 = can.Bus(interface="socketcan", channel="vcan1")
bus1.shutdown()
ok("vcan1")

# can-utils: candump sees what cansend sends (cansend repeats until candump is ready).
dump = subprocess.Popen(["candump", "-L", "-n", "1", "vcan1"], stdout=subprocess.PIPE,
                        stderr=subprocess.PIPE, text=True)
try:
    deadline = time.monotonic() + 20
    while dump.poll() is None and time.monotonic() < deadline:
        subprocess.run(["cansend", "vcan1", "123#DEADBEEF"], check=True)
        time.sleep(0.2)
finally:
    if dump.poll() is None:
        dump.kill()
out, err = dump.communicate()
assert dump.returncode == 0 and "vcan1 123#DEADBEEF" in out, (dump.returncode, out, err)
ok("can_utils", out.strip())

out_dir = os.environ["VCAN_OUT"]
with open(os.path.join(out_dir, "from_command.txt"), "w") as f:
    f.write(token)
ok("vcan_out", out_dir)
with open(repo_file, "w") as f:
    f.write(token)
ok("repo_write", repo_file)
'''


def run_harness(args, extra_env=None):
    env = dict(os.environ)
    env.update(extra_env or {})
    return subprocess.Popen(
        [str(HARNESS), *args], cwd=REPO, env=env, stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc):
    try:
        out, err = proc.communicate(timeout=RUN_TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"harness did not return within {RUN_TIMEOUT} s\n{out}\n{err}")
    return proc.returncode, out, err


@pytest.fixture(scope="module")
def can_run(tmp_path_factory):
    token = uuid.uuid4().hex
    out_dir = tmp_path_factory.mktemp("vcan_out")
    repo_file = REPO / "build" / f"vcan-selftest-{token}.txt"
    repo_file.parent.mkdir(parents=True, exist_ok=True)
    proc = run_harness(
        ["--ifaces", "2", "--out", str(out_dir), "--",
         sys.executable, "-c", CAN_SCRIPT, token, str(repo_file)],
        extra_env={"VCAN_SELFTEST_TOKEN": token})
    rc, out, err = finish(proc)
    repo_text = repo_file.read_text() if repo_file.exists() else None
    repo_file.unlink(missing_ok=True)
    checks = {line.split()[1] for line in out.splitlines() if line.startswith("CHECK ")}
    return dict(rc=rc, out=out, err=err, token=token, out_dir=out_dir,
                repo_text=repo_text, checks=checks)


def _explain(r):
    return f"exit {r['rc']}\n--- stdout\n{r['out']}\n--- stderr\n{r['err']}"


def test_command_succeeds(can_run):
    assert can_run["rc"] == 0, _explain(can_run)


@pytest.mark.parametrize("check", ["env", "ifaces", "python_can", "vcan1", "can_utils",
                                   "vcan_out", "repo_write"])
def test_check_inside(can_run, check):
    assert check in can_run["checks"], _explain(can_run)


def test_cwd_and_mode(can_run):
    assert f"CWD {REPO}" in can_run["out"].splitlines(), _explain(can_run)
    modes = [l.split()[1] for l in can_run["out"].splitlines() if l.startswith("MODE ")]
    assert modes and modes[0] in ("host", "vm"), _explain(can_run)


def test_writes_reach_the_host(can_run):
    assert (can_run["out_dir"] / "from_command.txt").read_text() == can_run["token"], _explain(can_run)
    assert can_run["repo_text"] == can_run["token"], _explain(can_run)


@pytest.fixture(scope="module")
def exit_and_timeout_runs():
    # Run 2: exit status 3 through two harness levels (the inner one sees a kernel with
    # vcan, so it runs directly, in a network namespace). Run 3 concurrently: timeout.
    inner = 'echo "inner $VCAN_MODE $VCAN_IFACES"; ip link show dev vcan0 >/dev/null && exit 3'
    outer = ('echo "outer $VCAN_MODE"; echo to-stderr >&2; '
             f'exec tools/vcan/vcan_run.sh -- sh -c {inner!r}')
    exit_proc = run_harness(["--", "bash", "-c", outer])
    t0 = time.monotonic()
    timeout_proc = run_harness(["--timeout", "3", "--", "sleep", "100"])
    timeout_res = finish(timeout_proc) + (time.monotonic() - t0,)
    exit_res = finish(exit_proc)
    return exit_res, timeout_res


def test_exit_status_propagates(exit_and_timeout_runs):
    (rc, out, err), _ = exit_and_timeout_runs
    why = f"exit {rc}\n--- stdout\n{out}\n--- stderr\n{err}"
    assert rc == 3, why
    lines = out.splitlines()
    assert any(l.startswith("outer ") and l.split()[1] in ("host", "vm") for l in lines), why
    assert "inner host vcan0" in lines, why
    assert "to-stderr" in err.splitlines(), why
    assert "to-stderr" not in out, why


def test_timeout(exit_and_timeout_runs):
    _, (rc, out, err, elapsed) = exit_and_timeout_runs
    assert rc == 124, f"exit {rc}\n{out}\n{err}"
    assert "TIMEOUT" in err, err
    assert elapsed < 3 + 15, elapsed
