"""scara_ref.fileio: the Python writers' outputs are replaced whole or not at all, a special file
(/dev/null, a FIFO) is written into and never renamed over, a link is written through; and the
writers that use it (scara_ref.vtab.write_vtab / write_vtab2, scara_identify's task, report and
log writers) keep those rules. tools/plot_plan.py and tools/plot_sim.py are checked in
test_plan_plot.py and test_sim_plot.py on their real figures.

Device nodes: as root, private nodes made with mknod (a writer that renamed over its target
would break only this test's node, never the system's /dev/null); otherwise the system's
/dev/null and /dev/full, which a user cannot replace (as in test_cli.py)."""
import os
import stat
import sys
import threading

import numpy as np
import pytest

from conftest import ROOT, fail_on_call, is_device

sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_ref import fileio, vtab  # noqa: E402
from scara_identify import simlog  # noqa: E402
from scara_identify.taskio import read_doc, write_task  # noqa: E402

from scara_can import drivelog as scara_canlog  # noqa: E402  (tools/can, installed)

NOMINAL = ROOT / "tools" / "tasks" / "thesis_spiral.json"


class FifoReader:
    """A FIFO at path and a thread that reads everything written into it."""

    def __init__(self, path):
        self.path = path
        os.mkfifo(path)
        self.data = b""
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        with open(self.path, "rb") as f:
            self.data = f.read()

    def join(self):
        self.thread.join(timeout=60)
        assert not self.thread.is_alive(), "nothing was written into the FIFO"
        return self.data


def names(folder):
    return sorted(p.name for p in folder.iterdir())


# ---- fileio itself ----------------------------------------------------------------------------


def test_write_file_replaces_a_regular_file_keeping_its_mode(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old")
    p.chmod(0o640)
    fileio.write_file(p, "new")
    assert p.read_text() == "new" and stat.S_IMODE(p.stat().st_mode) == 0o640
    assert names(tmp_path) == ["out.txt"]


def test_write_file_gives_a_new_file_the_umask_mode_and_creates_its_folders(tmp_path):
    mask = os.umask(0o022)
    try:
        fileio.write_file(tmp_path / "a" / "b" / "new.bin", b"\x00\x01")
    finally:
        os.umask(mask)
    p = tmp_path / "a" / "b" / "new.bin"
    assert p.read_bytes() == b"\x00\x01" and stat.S_IMODE(p.stat().st_mode) == 0o644


def test_write_file_writes_into_a_device_and_never_renames_over_it(dev, tmp_path):
    fileio.write_file(dev["null"], b"x" * 100_000)
    assert is_device(dev["null"], 3)
    with pytest.raises(OSError) as err:  # /dev/full: ENOSPC is reported, the node stays
        fileio.write_file(dev["full"], b"x")
    assert err.value.errno == 28 and is_device(dev["full"], 7)


def test_write_file_writes_into_a_fifo(tmp_path):
    reader = FifoReader(tmp_path / "pipe")
    fileio.write_file(tmp_path / "pipe", "through the pipe\n")
    assert reader.join() == b"through the pipe\n"
    assert stat.S_ISFIFO(os.lstat(tmp_path / "pipe").st_mode) and names(tmp_path) == ["pipe"]


def test_write_file_writes_through_a_link_and_keeps_the_link(tmp_path):
    (tmp_path / "real.txt").write_text("old")
    (tmp_path / "link.txt").symlink_to("real.txt")
    (tmp_path / "dangling.txt").symlink_to("made.txt")
    fileio.write_file(tmp_path / "link.txt", "new")
    fileio.write_file(tmp_path / "dangling.txt", "made")
    assert (tmp_path / "link.txt").is_symlink() and (tmp_path / "real.txt").read_text() == "new"
    assert (tmp_path / "dangling.txt").is_symlink() and (tmp_path / "made.txt").read_text() == "made"


def test_write_file_refuses_a_directory(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(IsADirectoryError):
        fileio.write_file(tmp_path / "d", "x")
    assert names(tmp_path) == ["d"] and names(tmp_path / "d") == []


def test_write_set_keeps_the_old_set_when_a_rename_fails(tmp_path, monkeypatch):
    for k in "abc":
        (tmp_path / f"{k}.txt").write_text(f"old {k}")
    calls = fail_on_call(monkeypatch, os, "replace", 3)
    with pytest.raises(OSError):
        fileio.write_set([(tmp_path / f"{k}.txt", f"new {k}") for k in "abcd"])
    monkeypatch.undo()
    assert len(calls) >= 3  # two files had been swapped in before the failure
    assert {k: (tmp_path / f"{k}.txt").read_text() for k in "abc"} == {k: f"old {k}" for k in "abc"}
    assert names(tmp_path) == ["a.txt", "b.txt", "c.txt"]  # d.txt (new) removed, no temporaries


def test_write_set_changes_nothing_when_a_target_cannot_be_staged(tmp_path):
    (tmp_path / "a.txt").write_text("old")
    (tmp_path / "blocker").write_text("a file where a folder is needed")
    with pytest.raises(OSError):
        fileio.write_set([(tmp_path / "a.txt", "new"), (tmp_path / "new" / "x.txt", "x"),
                          (tmp_path / "blocker" / "y.txt", "y")])
    assert (tmp_path / "a.txt").read_text() == "old"
    assert names(tmp_path) == ["a.txt", "blocker"]  # the folder "new" it made is gone again


def test_write_set_writes_a_device_in_the_set_only_when_every_temporary_is_complete(dev, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old")
    with pytest.raises(OSError):  # /dev/full fails after staging: the regular file is untouched
        fileio.write_set([(out / "a.txt", "new"), (dev["full"], "x")])
    assert (out / "a.txt").read_text() == "old" and names(out) == ["a.txt"]
    fileio.write_set([(out / "a.txt", "new"), (dev["null"], "x")])
    assert (out / "a.txt").read_text() == "new" and is_device(dev["null"], 3)


def test_write_set_refuses_the_same_file_twice(tmp_path):
    (tmp_path / "link").symlink_to("a.txt")
    with pytest.raises(ValueError, match="twice"):
        fileio.write_set([(tmp_path / "a.txt", "1"), (tmp_path / "link", "2")])
    assert names(tmp_path) == ["link"]


# ---- the writers that use it ------------------------------------------------------------------


def test_write_vtab_writes_into_a_device_and_a_fifo(dev, tmp_path):
    volts = [[0.0, 1.5, -2.0]]
    vtab.write_vtab(dev["null"], volts, 1e-3)
    assert is_device(dev["null"], 3)
    reader = FifoReader(tmp_path / "pipe.vtab")
    header = vtab.write_vtab(tmp_path / "pipe.vtab", volts, 1e-3)
    data = reader.join()
    assert vtab.decode_vtab(data)[0]["file_crc"] == header["file_crc"]
    assert stat.S_ISFIFO(os.lstat(tmp_path / "pipe.vtab").st_mode)


def test_write_vtab2_writes_into_a_device(dev):
    loop = [dict(q_lsb_p=1000, q_start=0.0, u_sat_uv=20_000_000, u_hold=0, safe_state=0, kp=1.0, ki=0.0,
                 kd=0.0, tau_d=0.0, e_max=0.01)]
    vtab.write_vtab2(dev["null"], [[0.0, 1.0]], [[0.0, 1e-6]], 1e-3, loop)
    assert is_device(dev["null"], 3)


def test_identify_task_writer_writes_into_a_device_and_replaces_a_file_whole(dev, tmp_path):
    doc, _ = read_doc(NOMINAL)
    write_task(dev["null"], doc)
    assert is_device(dev["null"], 3)
    out = tmp_path / "out"
    out.mkdir()
    (out / "t.json").write_text("old")
    write_task(out / "t.json", doc)
    assert read_doc(out / "t.json")[0] == doc and names(out) == ["t.json"]


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_identify_log_writer_writes_into_a_fifo_and_replaces_a_file_whole(tmp_path, suffix):
    t = np.arange(3) * 1e-3
    rec = (t, np.array([[0, 1], [2, 3], [4, 5]]), np.zeros((3, 2)), np.zeros((3, 2)))
    msgs = scara_canlog.encode_run(*rec)
    reader = FifoReader(tmp_path / f"pipe{suffix}")
    simlog.write_log(tmp_path / f"pipe{suffix}", msgs)
    assert len(reader.join()) > 0 and stat.S_ISFIFO(os.lstat(tmp_path / f"pipe{suffix}").st_mode)
    (tmp_path / f"run{suffix}").write_text("old")
    simlog.write_log(tmp_path / f"run{suffix}", msgs)
    np.testing.assert_array_equal(scara_canlog.read_run(tmp_path / f"run{suffix}", 2).counts, rec[1])
    assert names(tmp_path) == [f"pipe{suffix}", f"run{suffix}"]


def test_identify_log_writer_writes_candump_into_a_device(dev):
    msgs = scara_canlog.encode_run(np.arange(2) * 1e-3, np.zeros((2, 2), int), np.zeros((2, 2)), np.zeros((2, 2)))
    simlog.write_log(dev["null"], msgs)  # no suffix: candump, the documented default
    assert is_device(dev["null"], 3)
