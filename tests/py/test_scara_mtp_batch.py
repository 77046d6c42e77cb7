"""Batches on Dask (scara_mtp.batch, scara-batch) and workcells (scara_mtp.cell, scara-cell).

A small generated cell (tests/data/cells/small.json: 26 moves, planner grid 1000, run with
--control-points 20 so that a plan takes a fraction of a second) with bad, infeasible and
unreachable tasks mixed in, on a LocalCluster with 2 worker processes: every task is in the
manifest exactly once with its status; a re-run skips what is done; an interrupted batch
(the whole process group killed) resumes; a worker killed mid-task costs nothing.
"""

import csv
import dataclasses
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from conftest import BUILD, ROOT

import scara_mtp as sm
from scara_mtp import batch, cell

PLAN = BUILD / "bin" / "scara-plan"
VENV_BIN = Path(sys.executable).parent
SMALL = ROOT / "tests" / "data" / "cells" / "small.json"
PALLET = ROOT / "tools" / "cells" / "pallet.json"
LINE = ROOT / "tools" / "tasks" / "line.json"
K = 20  # control points for the test batches (speed, not quality)
TIMEOUT = 600
PLANNER_FAILURES = {"refused": 3, "infeasible": 4, "not_converged": 5}  # status -> scara-plan's exit code


def cli_plan(task, outdir):
    return subprocess.run([str(PLAN), str(task), "-o", str(outdir), "--quiet", "--control-points", str(K)],
                          capture_output=True, text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def cell_files(tmp_path_factory):
    return cell.write_tasks(cell.generate(SMALL), tmp_path_factory.mktemp("cell") / "tasks")


def _variant(d, **changes):
    t = json.loads(LINE.read_text())
    for path, value in changes.items():
        obj = t
        keys = path.split(".")
        for k in keys[:-1]:
            obj = obj[int(k)] if k.isdigit() else obj[k]
        obj[int(keys[-1]) if keys[-1].isdigit() else keys[-1]] = value
    t["name"] = d.stem
    t["planner"] = {"grid": 1000}
    d.write_text(json.dumps(t))
    return d


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "bad_json.json").write_text('{"format": "scara-task/1", ')
    return {
        "bad_json": (d / "bad_json.json", "invalid", "$: "),
        "bad_field": (_variant(d / "bad_field.json", **{"motors.0.R": 0}), "invalid", "motors[0].R: "),
        "infeasible": (_variant(d / "infeasible.json", **{"motors.0.I_max": 0.01}), "infeasible", "I_max"),
        "unreachable": (_variant(d / "unreachable.json", **{"path.p1": [0.7, 0.0]}), "refused", "gamma"),
        "missing": (d / "missing.json", "invalid", "cannot read"),
    }


@pytest.fixture(scope="module")
def mixed(cell_files, bad_files, tmp_path_factory):
    """The 26 cell tasks with the bad ones mixed in, planned on a LocalCluster of 2 workers."""
    files = list(cell_files)
    for k, (f, _, _) in enumerate(bad_files.values()):
        files.insert(3 + 5 * k, f)
    out = tmp_path_factory.mktemp("mixed") / "out"
    log = io.StringIO()
    res = batch.run_batch(files, out, workers=2, control_points=K, progress=False, log=log)
    return files, out, res, log.getvalue()


def test_batch_on_two_workers_accounts_for_every_task_once(mixed, bad_files):
    files, out, res, log = mixed
    assert res.workers == 2 and res.planned == len(files) and res.skipped == 0
    assert [r["task"] for r in res.rows] == [str(f) for f in files]  # in order, each once
    assert {r["status"] for r in res.rows} <= set(batch.STATUSES)
    by_task = {r["task"]: r for r in res.rows}
    for f, status, text in bad_files.values():
        r = by_task[str(f)]
        assert r["status"] == status, r
        assert text in r["message"] and r["message"].startswith(str(f)), r
        assert math.isnan(r["tf"])
    good = [r for r in res.rows if r["task"] not in {str(f) for f, _, _ in bad_files.values()}]
    assert len(good) == 26
    for r in good:
        if r["status"] == "ok":
            assert r["tf"] > 0 and r["worst_violation"] <= 1e-3  # the planner's accepted violation
        else:  # a planner failure must be what scara-plan says for the same task
            assert r["status"] in PLANNER_FAILURES, r
            proc = cli_plan(r["task"], out.parent / "cli-fail")
            assert proc.returncode == PLANNER_FAILURES[r["status"]], (r, proc.stderr)
    assert sum(r["status"] == "ok" for r in good) >= 20  # the cell is meant to plan
    assert len({r["worker"] for r in good}) == 2  # both workers planned
    assert "dashboard http" in log


def test_batch_folders_hold_the_clis_files(mixed, tmp_path):
    files, out, res, _ = mixed
    ok = [r for r in res.rows if r["status"] == "ok"][:2]
    for r in ok:
        proc = cli_plan(r["task"], tmp_path / r["folder"])
        assert proc.returncode == 0, proc.stderr
        for n in ("table.vtab", "table.csv", "trajectory.csv"):
            assert (out / r["folder"] / n).read_bytes() == (tmp_path / r["folder"] / n).read_bytes()
    for f, r in zip(files, res.rows):
        folder = out / r["folder"]
        assert json.loads((folder / "result.json").read_text())["hash"] == r["hash"]
        if f.exists():
            assert (folder / "task.json").read_bytes() == f.read_bytes()
        expected = {"task.json", "result.json"} | ({"plan.json", "table.vtab", "table.csv", "trajectory.csv"}
                                                  if r["status"] == "ok" else set())
        assert {p.name for p in folder.iterdir()} == expected
    assert not list(out.glob(".*.tmp"))


def test_results_record_their_run_and_the_solves_cpu_time(mixed):
    """Every result.json a batch writes names its run (one token for the batch, what the client
    checks before it takes a folder's result as the task's) and, when it planned, the CPU time
    of its C solve, part of the worker's CPU time for the task."""
    _, out, res, _ = mixed
    recs = [json.loads((out / r["folder"] / "result.json").read_text()) for r in res.rows]
    runs = {x["run"] for x in recs}
    assert len(runs) == 1 and len(runs.pop()) == 8
    for x in recs:
        if x["status"] == "ok":
            assert 0 < x["solve_cpu"] <= x["cpu"]
        else:
            assert x["solve_cpu"] is None


def test_a_result_the_clients_folder_does_not_show_comes_from_the_worker(cell_files, tmp_path, monkeypatch):
    """The client takes a finished task's record from its folder only when the folder holds this
    run's result; else (a shared file system not yet up to date where the client runs) from the
    worker. Both halves on a real cluster: the folder check, and a batch that never trusts a folder
    (its records then all come from the workers) counting and reporting every task."""
    from distributed import Client

    over = {"control_points": K}
    job = dataclasses.replace(batch.make_jobs([cell_files[0]], over)[0], run="run-a")
    records = []
    with batch.local_cluster(1) as cluster, Client(cluster) as client:
        fut = client.submit(batch._plan_job_task, job, str(tmp_path), over, pure=False)
        worker_rec = batch._parse_result(fut.result())
        assert worker_rec["status"] == "ok" and worker_rec["run"] == "run-a"
        assert batch._finished_record(fut, job, tmp_path) == batch.read_result(tmp_path / job.folder)
        stale = dict(worker_rec, run="run-b")  # another run's result with the same task hash
        (tmp_path / job.folder / "result.json").write_bytes(batch._dump(stale))
        assert batch._finished_record(fut, job, tmp_path) is None
        (tmp_path / job.folder / "result.json").unlink()
        assert batch._finished_record(fut, job, tmp_path) is None

        monkeypatch.setattr(batch, "_finished_record", lambda fut, job, out: None)
        out = tmp_path / "out"
        res = batch.run_batch(cell_files[:3], out, client=client, progress=False, log=None,
                              on_result=records.append, **over)
    assert res.planned == 3 and res.ok
    assert sorted(r["folder"] for r in records) == sorted(r["folder"] for r in res.rows)
    for r in records:
        assert r == batch.read_result(out / r["folder"])


def test_manifest_csv_and_parquet_agree(mixed):
    _, out, res, _ = mixed
    with open(out / "manifest.csv", newline="") as f:
        rows_csv = list(csv.DictReader(f))
    rows_pq = pq.read_table(out / "manifest.parquet").to_pylist()
    assert len(rows_csv) == len(rows_pq) == len(res.rows)
    assert list(rows_csv[0]) == list(batch.MANIFEST_COLUMNS) == list(rows_pq[0])
    for c, p in zip(rows_csv, rows_pq):
        for k in ("task", "hash", "status", "message", "folder"):
            assert c[k] == p[k]
        for k in ("tf", "wall", "worst_violation"):
            a, b = float(c[k]), p[k]
            assert (math.isnan(a) and math.isnan(b)) or a == b  # repr() round-trips a double


def test_rerun_skips_done_tasks_and_replans_a_changed_one(mixed):
    files, out, res, _ = mixed
    stamps = {r["folder"]: (out / r["folder"] / "result.json").stat().st_mtime_ns for r in res.rows}
    again = batch.run_batch(files, out, workers=2, control_points=K, progress=False, log=None)
    assert again.planned == 0 and again.skipped == len(files) and again.workers == 0  # no cluster started
    assert [r["status"] for r in again.rows] == [r["status"] for r in res.rows]
    assert {r["folder"]: (out / r["folder"] / "result.json").stat().st_mtime_ns for r in again.rows} == stamps
    # another control-point count is another hash: everything would be planned again; a changed
    # task file is planned again on its own
    changed = next(f for f, r in zip(files, res.rows) if r["status"] == "ok")
    task = json.loads(changed.read_text())
    task["planner"]["grid"] = 1200
    changed.write_text(json.dumps(task))
    third = batch.run_batch(files, out, workers=1, control_points=K, progress=False, log=None)
    assert third.planned == 1 and third.skipped == len(files) - 1
    row = next(r for r in third.rows if r["task"] == str(changed))
    assert row["status"] == "ok" and row["hash"] == batch.task_hash(changed.read_bytes(), {"control_points": K})


def test_a_cell_planned_from_its_files_is_done_for_the_cell_itself(mixed):
    """scara-cell's files and scara-batch --cell give each move the same text, so the same
    hash: a batch of the cell skips what a batch of its files planned."""
    files, out, res, _ = mixed
    tasks = cell.generate(SMALL)
    by_name = {f.stem: f for f in files}
    # (another test may have edited one of the files since)
    unchanged = [t for t in tasks if sm.task_json(t) == by_name[t["name"]].read_bytes()]
    assert len(unchanged) >= 25
    again = batch.run_batch(tasks, out, control_points=K, progress=False, log=None)
    assert again.skipped == len(unchanged) and again.planned == len(tasks) - len(unchanged)


def _results(out):
    """folder -> (inode, mtime, status) of each task folder's result.json: a rewritten result
    shows. pathlib's "*" also matches the hidden staging folders (.NAME.*.tmp) of a set being
    written, which are not results: a kill leaves one per worker, and the re-run removes them."""
    return {p.parent.name: (p.stat().st_ino, p.stat().st_mtime_ns, json.loads(p.read_text())["status"])
            for p in out.glob("*/result.json") if not p.parent.name.startswith(".")}


def test_interrupted_batch_resumes_without_redoing_or_losing_tasks(cell_files, tmp_path):
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "scara-batch"), *map(str, cell_files), "-o", str(out), "--workers", "2",
           "--control-points", str(K), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 300
    while len(_results(out)) < 6 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the batch finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGKILL)  # client, scheduler and workers at once
    proc.communicate(timeout=60)
    time.sleep(0.5)
    before = _results(out)
    assert 6 <= len(before) < len(cell_files)
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)
    assert done.returncode in (0, 7), done.stderr
    summary = [line for line in done.stderr.splitlines() if " planned, " in line][-1]
    # an "error" result (a worker lost under load before the kill) is planned again by design
    kept = {k: v for k, v in before.items() if v[2] != "error"}
    assert f"{len(cell_files) - len(kept)} planned, {len(kept)} skipped" in summary
    after = _results(out)
    assert {k: after[k] for k in kept} == kept  # what was done was not redone
    rows = pq.read_table(out / "manifest.parquet").to_pylist()
    assert [r["task"] for r in rows] == [str(f) for f in cell_files]
    assert not [r for r in rows if r["status"] in ("missing", "error")]
    assert not list(out.glob(".*.tmp"))


def _folder(key):
    """The task folder of a batch's Dask key (scara-plan-FOLDER-TOKEN)."""
    return key.rsplit("-", 1)[0].removeprefix("scara-plan-")


def _wait_dead(pid, timeout=10.0):
    """Until pid has exited (gone, or a zombie its nanny has not reaped yet)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1].startswith("Z"):
                return
        except (FileNotFoundError, ProcessLookupError, IndexError):
            return
        time.sleep(0.01)


def test_killed_worker_loses_and_duplicates_nothing(cell_files, tmp_path):
    from distributed import Client

    out = tmp_path / "out"
    killed = {}
    with batch.local_cluster(2) as cluster, Client(cluster) as client:
        def on_result(rec):
            if killed or len(_results(out)) < 3:
                return
            # a key the scheduler still lists may already have its result on disk (the worker
            # wrote it, the scheduler has not heard yet): only keys without one can be lost
            done = _results(out)
            busy = {a: [k for k in keys if _folder(k) not in done]
                    for a, keys in client.processing().items()}
            busy = {a: keys for a, keys in busy.items() if keys}
            if not busy:
                return
            victim, keys = next(iter(busy.items()))
            pid = client.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            _wait_dead(pid)
            done = _results(out)  # what it finished between the look above and its death
            killed.update(addr=victim, keys=[k for k in keys if _folder(k) not in done])

        res = batch.run_batch(cell_files, out, client=client, control_points=K, progress=False, log=None,
                              on_result=on_result)
    assert killed, "no worker was busy when the batch was three tasks in"
    assert [r["task"] for r in res.rows] == [str(f) for f in cell_files]
    assert not [r for r in res.rows if r["status"] in ("missing", "error")]
    lost = {_folder(k) for k in killed["keys"]}
    moved = [r for r in res.rows if r["folder"] in lost]
    assert moved and all(r["worker"] != killed["addr"] for r in moved)  # redone elsewhere
    assert not list(out.glob(".*.tmp"))


@contextmanager
def dask_cluster(tmp_path, nworkers, env=None):
    """`dask scheduler` and `dask worker` processes on loopback (README's cluster command); the
    workers with env added to theirs. Yields the scheduler's address once the workers are up."""
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(VENV_BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        # the scheduler creates the file before it has written it: wait for a whole document
        deadline, addr = time.monotonic() + 120, None
        while addr is None and time.monotonic() < deadline:
            try:
                addr = json.loads(sched_file.read_text())["address"]
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                time.sleep(0.1)
        assert addr is not None, "dask scheduler wrote no scheduler file within 120 s"
        procs.append(subprocess.Popen([str(VENV_BIN / "dask"), "worker", addr, "--nworkers", str(nworkers),
                                       "--nthreads", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True, env={**os.environ, **(env or {})}))
        from distributed import Client
        with Client(addr, timeout=120) as c:
            c.wait_for_workers(nworkers, timeout=120)
        yield addr
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_scara_batch_runs_on_a_running_scheduler_as_the_readme_says(cell_files, tmp_path):
    """README's cluster command on this machine (loopback): `dask scheduler`, `dask worker`,
    then `scara-batch --scheduler ADDR`."""
    with dask_cluster(tmp_path, 2) as addr:
        tasks = [str(f) for f in cell_files[:6]]
        proc = subprocess.run([str(VENV_BIN / "scara-batch"), *tasks, "-o", str(tmp_path / "out"), "--scheduler",
                               addr, "--control-points", str(K), "--no-progress"],
                              capture_output=True, text=True, timeout=TIMEOUT)
        assert proc.returncode in (0, 7), proc.stderr
        assert "2 workers" in proc.stderr
        rows = pq.read_table(tmp_path / "out" / "manifest.parquet").to_pylist()
        assert [r["task"] for r in rows] == tasks
        assert not [r for r in rows if r["status"] in ("missing", "error")]
        assert {r["planner"] for r in rows} == {sm.library_version()}


VARIANT_ID = "0123456789abcdef"


@pytest.fixture(scope="module")
def rebuilt_libscara(tmp_path_factory):
    """A folder with libscara.so.0.1 rebuilt as another build of the planner: the objects of
    build/lib/libscara.so with scara_version.c compiled with another SCARA_BUILD_ID, linked
    with the libraries the real one needs. Put first on LD_LIBRARY_PATH, it is the library
    a new process's extension loads (LD_LIBRARY_PATH comes before the extension's RUNPATH)."""
    d = tmp_path_factory.mktemp("rebuilt")
    # the objects of today's sources only: build/ may keep one of a source since removed (e.g.
    # lib/plan/scara_plan.o from before the planner's split), which would define symbols twice
    objs = [o for o in sorted((BUILD / "obj" / "host" / "lib").rglob("*.o")) if o.name != "scara_version.o"
            and (ROOT / o.relative_to(BUILD / "obj" / "host").with_suffix(".c")).exists()]
    version_o = d / "scara_version.o"
    cc = subprocess.run(["gcc", "-std=c11", "-O2", "-fPIC", f"-DSCARA_BUILD_ID=\"{VARIANT_ID}\"", "-I",
                         str(ROOT / "lib" / "core"), "-c", str(ROOT / "lib" / "core" / "scara_version.c"), "-o",
                         str(version_o)], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    real = (BUILD / "lib" / "libscara.so").resolve()
    dyn = subprocess.run(["readelf", "-d", str(real)], capture_output=True, text=True, check=True).stdout
    soname = dyn.split("Library soname: [", 1)[1].split("]", 1)[0]
    needed = [line.split("[", 1)[1].rstrip("]") for line in dyn.splitlines() if "(NEEDED)" in line]
    ld = subprocess.run(["gcc", "-shared", f"-Wl,-soname,{soname}", "-o", str(d / soname), *map(str, objs),
                         str(version_o), *(f"-l:{n}" for n in needed)], capture_output=True, text=True)
    assert ld.returncode == 0, ld.stderr
    return d


def _scara_batch(tasks, out, env=None):
    proc = subprocess.run([str(VENV_BIN / "scara-batch"), *map(str, tasks), "-o", str(out), "--workers", "1",
                           "--control-points", str(K), "--no-progress"], capture_output=True, text=True,
                          timeout=TIMEOUT, env={**os.environ, **(env or {})})
    assert proc.returncode in (0, 7), proc.stderr
    summary = [line for line in proc.stderr.splitlines() if " planned, " in line][-1]
    return summary, pq.read_table(out / "manifest.parquet").to_pylist()


def test_a_rebuilt_planner_replans_every_task_and_the_old_build_its_own(cell_files, rebuilt_libscara, tmp_path):
    """The task hash holds the planner's build (library_version()): a re-run with the same
    build skips; with another build (here: libscara rebuilt with another identity) it plans
    everything again, and result.json and the manifest say which build planned."""
    tasks, out = cell_files[:4], tmp_path / "out"
    mine = sm.library_version()
    other = f"{mine.split('+')[0]}+{VARIANT_ID}"
    assert mine != other
    first, rows1 = _scara_batch(tasks, out)
    assert "4 planned, 0 skipped" in first and {r["planner"] for r in rows1} == {mine}
    again, _ = _scara_batch(tasks, out)
    assert "0 planned, 4 skipped" in again
    rebuilt = {"LD_LIBRARY_PATH": str(rebuilt_libscara)}
    third, rows3 = _scara_batch(tasks, out, rebuilt)
    assert "4 planned, 0 skipped" in third
    assert {r["planner"] for r in rows3} == {other}
    assert not {r["hash"] for r in rows3} & {r["hash"] for r in rows1}
    assert all(json.loads((out / r["folder"] / "result.json").read_text())["planner"] == other for r in rows3)
    back, rows4 = _scara_batch(tasks, out)  # the other build's plans are not this build's
    assert "4 planned, 0 skipped" in back and [r["hash"] for r in rows4] == [r["hash"] for r in rows1]


def test_a_worker_with_another_build_records_errors_instead_of_planning(cell_files, rebuilt_libscara, tmp_path):
    """A cluster whose worker runs another build than the client: its plans would not be what
    the hash says, so each task is an error naming both builds (and a re-run retries it)."""
    tasks = cell_files[:3]
    with dask_cluster(tmp_path, 1, {"LD_LIBRARY_PATH": str(rebuilt_libscara)}) as addr:
        res = batch.run_batch(tasks, tmp_path / "out", scheduler=addr, control_points=K, progress=False, log=None)
    assert [r["status"] for r in res.rows] == ["error"] * 3
    for r in res.rows:
        assert VARIANT_ID in r["message"] and sm.library_version() in r["message"], r["message"]
        assert r["planner"].endswith(VARIANT_ID) and not (tmp_path / "out" / r["folder"] / "table.vtab").exists()


def test_scara_batch_exit_codes_follow_the_cli_scheme(bad_files, tmp_path):
    """7: ran and wrote the manifest, some tasks failed; 2: an invalid cell file; 1: usage."""
    f, _, _ = bad_files["bad_field"]
    proc = subprocess.run([str(VENV_BIN / "scara-batch"), str(f), "-o", str(tmp_path / "out"), "--workers", "1",
                           "--no-progress"], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 7, proc.stderr
    (row,) = pq.read_table(tmp_path / "out" / "manifest.parquet").to_pylist()
    assert row["status"] == "invalid" and "motors[0].R" in row["message"]
    (tmp_path / "cell.json").write_text('{"format": "scara-cell/1"}')
    proc = subprocess.run([str(VENV_BIN / "scara-batch"), "--cell", str(tmp_path / "cell.json"), "-o",
                           str(tmp_path / "out2")], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 2 and "name" in proc.stderr
    proc = subprocess.run([str(VENV_BIN / "scara-batch"), str(f)], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 1


def test_batch_refuses_two_tasks_with_one_folder(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "line.json").write_bytes(LINE.read_bytes())
    with pytest.raises(ValueError, match="share the output folder"):
        batch.run_batch([tmp_path / "a" / "line.json", tmp_path / "b" / "line.json"], tmp_path / "out", log=None)


def test_batch_refuses_an_outdir_another_batch_holds(tmp_path):
    import fcntl
    out = tmp_path / "out"
    out.mkdir()
    fd = os.open(out / batch.LOCK, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(RuntimeError, match="another batch"):
            batch.run_batch([LINE], out, log=None)
    finally:
        os.close(fd)


# ---- workcells ------------------------------------------------------------------------------

def test_example_cell_gives_500_followable_moves():
    tasks = cell.generate(PALLET)
    assert len(tasks) == 500 and len({t["name"] for t in tasks}) == 500
    spec = json.loads(PALLET.read_text())
    feeds = spec["points"]["feed"]
    for t in tasks:
        m = sm.path_margins(t)
        assert m["ok"] and m["min_abs_sin_q2"] > 0.5, t["name"]  # the planner refuses < 0.05
        assert m["max_reach"] < 0.49  # l1 + l2 = 0.51 m
    first = tasks[0]["path"]
    assert first == {"type": "line", "p0": feeds[0], "p1": [0.20, 0.06], "elbow": "positive"}


@pytest.mark.parametrize("bulge", [0.12, -0.3, 0.5, 1.5])
def test_arc_between_joins_the_points_with_the_asked_bulge(bulge):
    a, b = [0.30, 0.10, 0.0], [0.25, -0.20, 0.0]
    p = cell.arc_between(a, b, bulge)
    c, r = p["center"], p["radius"]

    def at(theta):
        return [c[0] + r * math.cos(theta), c[1] + r * math.sin(theta)]

    assert math.dist(at(p["theta0"]), a[:2]) < 1e-12
    assert math.dist(at(p["theta1"]), b[:2]) < 1e-12
    mid = at((p["theta0"] + p["theta1"]) / 2)
    chord = math.dist(a[:2], b[:2])
    centre_of_chord = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2]
    assert math.dist(mid, centre_of_chord) == pytest.approx(abs(bulge) * chord, rel=1e-12)
    # to the left of a -> b for bulge > 0: positive cross product
    cross = (b[0] - a[0]) * (mid[1] - a[1]) - (b[1] - a[1]) * (mid[0] - a[0])
    assert math.copysign(1, cross) == math.copysign(1, bulge)


def test_example_cell_moves_plan(tmp_path):
    tasks = cell.generate(PALLET)
    for t in (tasks[0], tasks[499]):  # a line and an arc
        p = sm.plan(t, grid=2000, control_points=30)
        assert p.tf > 0 and p.max_violation_dense <= 1e-3


@pytest.mark.parametrize("change,field", [
    ({"moves": [{"from": "feed", "to": "nowhere", "path": "line"}]}, "moves[0].to"),
    ({"moves": [{"from": "feed", "to": "slot", "path": "arc"}]}, "moves[0].bulge"),
    ({"moves": [{"from": "feed", "to": "slot", "path": "zigzag"}]}, "moves[0].path"),
    ({"colour": "red"}, "colour"),
    ({"arm": "no/such/task.json"}, "arm"),
    ({"points": {"feed": [[0.2, "x"]]}}, "points.feed[0]"),
    ({"points": {"slot": {"grid": {"origin": [0.2, 0], "step": [[0.1, 0], [0, 0.1]], "count": [0, 2]}}}},
     "points.slot.grid.count"),
])
def test_cell_errors_name_the_field(change, field):
    spec = {**json.loads(PALLET.read_text()), "arm": str(LINE), **change}
    with pytest.raises(cell.CellError) as ei:
        cell.generate(spec)
    assert ei.value.field == field


def test_scara_cell_writes_the_tasks_and_checks_reach(tmp_path):
    proc = subprocess.run([str(VENV_BIN / "scara-cell"), str(SMALL), "--check", "-o", str(tmp_path / "t")],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "t").glob("*.json"))) == 26
    spec = json.loads(SMALL.read_text())
    spec["arm"] = str(LINE)
    spec["points"]["feed"].append([0.60, 0.0])  # beyond l1 + l2 = 0.51 m
    (tmp_path / "far.json").write_text(json.dumps(spec))
    proc = subprocess.run([str(VENV_BIN / "scara-cell"), str(tmp_path / "far.json"), "--check"],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 3 and "path refused" in proc.stderr
