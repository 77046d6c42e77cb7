"""Batches of tasks planned in parallel on Dask (dask.distributed).

    result = run_batch(["a.json", "b.json"], "out")              # a LocalCluster on this machine
    result = run_batch(tasks, "out", scheduler="tcp://host:8786") # a running cluster

Every task gets one folder, OUTDIR/NAME/ (NAME: the file's stem, or the dict's "name"), which
a worker writes as one set (scara_mtp.files): the plan's four files (plan.json, table.vtab,
table.csv, trajectory.csv) when it planned, and always task.json (the text planned) and
result.json (task, hash, status, t_f, wall, cpu, solve_cpu, worst violation, message,
worker, run). A task that fails is a folder with its status and message; it never stops the
batch. The batch is submitted as one graph (client.map); as a task finishes, the client reads
its record from the folder when that holds this run's result (else it asks Dask for the
worker's copy), so a task's result makes no round trip client - scheduler - worker.

The manifest (OUTDIR/manifest.csv and manifest.parquet, one row per task in the order given)
is made from the folders at the end, not from messages, so that a worker that dies mid-task
costs nothing: its task runs again elsewhere (Dask reschedules it; after
distributed.scheduler.allowed-failures deaths it is recorded as an error) and its folder,
written whole or not at all, exists once. A re-run skips every task whose folder holds a
result for the same task hash (sha256 of the task text, the batch's planner overrides and the
planner's build, scara_mtp.library_version(): a rebuilt C library with other sources, flags,
compiler or NLopt, SUNDIALS or cJSON is another build, and its re-run plans everything again)
unless that result is an error (or, with retry_failed, any failure). A worker whose C library is
not the client's build records its tasks as errors instead of planning them with other code
than the hash says.

The workers write OUTDIR themselves: on a cluster it must be the same path on every worker
(a shared file system). One batch at a time per OUTDIR (a lock file says so).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import fcntl
import hashlib
import io
import json
import math
import os
import re
import shutil
import socket
import sys
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterator

from .api import METHODS, library_version, load_task_text, plan, task_json
from .errors import InfeasibleError, NotConvergedError, PathRefusedError, TaskError
from .files import write_file_set

RESULT = "result.json"
RESULT_FORMAT = "scara-batch-result/1"
LOCK = ".scara-batch.lock"
STATUSES = ("ok", "invalid", "refused", "infeasible", "not_converged", "error")
"""ok; invalid (the task reader refused it); refused (path unreachable or near-singular);
infeasible; not_converged; error (anything else: internal, I/O, a worker that kept dying)."""
MANIFEST_COLUMNS = ("task", "name", "folder", "hash", "planner", "status", "tf", "wall", "worst_violation",
                    "message", "worker", "finished")
"""task: as given (path or name); name: the task's own name (empty if unreadable); planner: the
C library's build that planned it (library_version(); empty if no worker ran it); tf (s),
worst_violation (plan's worst |value| / limit - 1 on the check grid), both NaN unless ok;
wall (s, on the worker: read, plan, render, write); finished (UTC, ISO 8601)."""
_FLOATS = ("tf", "wall", "worst_violation", "cpu", "solve_cpu")  # NaN in a record, null in result.json
_SAFE = re.compile(r"[^A-Za-z0-9._-]")
LOCAL_CLUSTER_CONFIG = {
    # The LocalCluster run_batch starts runs long CPU-bound tasks: Dask's defaults for
    # interactive work cost CPU that the plans then lack (tools/bench/bench_batch.py --idle: the
    # idle 1-worker cluster 22-29 ms of CPU a second in the client's process and 20-29 in the
    # worker with Dask's defaults; 5.5 and 3.0-3.5 with all of these).
    "distributed.worker.profile.enabled": False,  # a sampling profiler every 10 ms
    "distributed.admin.tick.interval": "1s",  # the event-loop watchdog, every 20 ms
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
    # and the periodic work a batch of small results does not need (with LOCAL_CLUSTER_KWARGS:
    # the idle client's process 5.5 ms of CPU a second instead of 6.9-7.6, bench_batch.py --idle;
    # its part 1 charges that rate to every task for its wall time):
    "distributed.admin.system-monitor.disk": False,  # host-wide disk I/O counters, for a dashboard plot
    "distributed.scheduler.active-memory-manager.start": False,  # replicas: a result is held once, briefly
    "distributed.client.scheduler-info-interval": "10s",  # run_batch's client asks the scheduler when it needs
}
LOCAL_CLUSTER_KWARGS = {
    "scheduler_sync_interval": 10,  # s: the cluster's name and type to the scheduler, for a notebook widget
    "heartbeat_interval": "5s",  # each worker's metrics to the scheduler (a death is seen at once: the comm closes)
}


@dataclass(frozen=True)
class Job:
    """One task of a batch, as the client prepares it."""
    index: int
    task: str      # as given: the path, or the dict's name
    folder: str    # OUTDIR/folder
    text: bytes    # the JSON text to plan (b"" when it could not be read)
    hash: str
    planner: str   # the client's library_version(), part of the hash
    read_error: str = ""
    run: str = ""  # the batch run that submits it (run_batch's token), written into result.json


@dataclass
class BatchResult:
    """What run_batch did: rows (the manifest, one dict per task, MANIFEST_COLUMNS), the
    counts of this run (planned, skipped, failed), startup (s, to start the cluster or
    connect), wall (s, from submitting the first task to the manifest written), workers (how
    many the cluster had), dashboard (its address, "" if none) and the manifest files."""
    rows: list[dict[str, Any]]
    planned: int
    skipped: int
    failed: int
    startup: float
    wall: float
    workers: int
    dashboard: str
    manifest_csv: Path
    manifest_parquet: Path
    status_counts: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every task planned."""
        return all(r["status"] == "ok" for r in self.rows)


def planner_identity() -> str:
    """The build of the C library that plans here (scara_mtp.library_version())."""
    return library_version()


def task_hash(text: bytes, overrides: Mapping[str, Any], planner: str | None = None) -> str:
    """sha256 over the planner's build (default: this process's, planner_identity()), the
    batch's planner overrides and the task's text."""
    h = hashlib.sha256(b"scara-batch/2\n")
    h.update((planner if planner is not None else planner_identity()).encode() + b"\n")
    h.update(json.dumps(dict(overrides), sort_keys=True).encode() + b"\n")
    h.update(text)
    return h.hexdigest()


def _folder_name(name: str) -> str:
    f = _SAFE.sub("_", name) or "_"
    return "_" + f if f.startswith(".") else f


def make_jobs(tasks: Iterable[str | os.PathLike[str] | Mapping[str, Any]],
              overrides: Mapping[str, Any]) -> list[Job]:
    """Jobs of a batch: paths are read here (an unreadable one becomes a failed task), dicts
    serialised. Raises ValueError when two tasks would share a folder."""
    jobs: list[Job] = []
    owner: dict[str, str] = {}
    planner = planner_identity()
    for i, t in enumerate(tasks):
        err = ""
        if isinstance(t, Mapping):
            label = str(t.get("name") or f"task{i + 1}")
            text = task_json(t)
        else:
            label = os.fspath(t)
            try:
                text = Path(label).read_bytes()
            except OSError as exc:
                text, err = b"", f"{label}: $: cannot read: {exc.strerror}"
        stem = label if isinstance(t, Mapping) else Path(label).stem
        folder = _folder_name(stem)
        if folder in owner:
            raise ValueError(f"tasks {owner[folder]!r} and {label!r} would share the output folder {folder!r}")
        owner[folder] = label
        jobs.append(Job(i, label, folder, text, task_hash(text, overrides, planner), planner, err))
    return jobs


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _worker_name() -> str:
    try:
        from distributed import get_worker
        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def _record(job: Job, status: str, message: str, *, name: str = "", tf: float = math.nan,
            worst: float = math.nan, wall: float = math.nan, worker: str = "") -> dict[str, Any]:
    return {"format": RESULT_FORMAT, "task": job.task, "name": name, "folder": job.folder,
            "hash": job.hash, "planner": "", "status": status, "tf": tf, "wall": wall, "worst_violation": worst,
            "message": message, "worker": worker, "finished": _now()}


def _dump(rec: Mapping[str, Any]) -> bytes:
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}
    return (json.dumps(clean, indent=1) + "\n").encode()


def plan_job(job: Job, outdir: str, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Plan one job and write its folder (runs on a worker). Never raises for a task that
    fails: the failure is the result."""
    t0 = time.monotonic()
    c0 = time.thread_time()
    files: dict[str, bytes] = {"task.json": job.text}
    name = ""
    solve_cpu = math.nan
    mine = planner_identity()
    if mine != job.planner:  # its plan would not be what the hash says
        rec = _record(job, "error", f"{job.task}: this worker's C library is build {mine}, the client's "
                                    f"{job.planner}: every machine of a batch needs the same build")
    elif job.read_error:
        rec = _record(job, "invalid", job.read_error)
    else:
        try:
            task = load_task_text(job.text, job.task)
            name = task.name
            p = plan(task, **overrides)
            solve_cpu = p.solve_cpu
            files.update(p.files)
            rec = _record(job, "ok", "", name=name, tf=p.tf, worst=p.max_violation_dense)
        except TaskError as exc:
            rec = _record(job, "invalid", str(exc))
        except PathRefusedError as exc:
            rec = _record(job, "refused", f"{job.task}: {exc}", name=name)
        except InfeasibleError as exc:
            rec = _record(job, "infeasible", f"{job.task}: {exc}", name=name)
        except NotConvergedError as exc:
            rec = _record(job, "not_converged", f"{job.task}: {exc}", name=name)
        except Exception as exc:  # noqa: BLE001 - recorded, never stops the batch
            rec = _record(job, "error", f"{job.task}: {type(exc).__name__}: {exc}", name=name)
    rec["planner"] = mine
    rec["worker"] = _worker_name()
    rec["run"] = job.run
    rec["wall"] = time.monotonic() - t0  # written into the folder below, so measured first
    rec["cpu"] = time.thread_time() - c0
    rec["solve_cpu"] = solve_cpu
    files[RESULT] = _dump(rec)
    write_file_set(Path(outdir) / job.folder, files, keep_others=False)
    return rec


def _plan_job_task(job: Job, outdir: str, overrides: Mapping[str, Any]) -> bytes:
    """What run_batch submits: plan_job, its record returned as result.json's bytes (Dask sizes
    a task's result by walking it: a dict's every entry, bytes at once)."""
    return _dump(plan_job(job, outdir, overrides))


def _parse_result(text: str | bytes) -> dict[str, Any] | None:
    try:
        rec = json.loads(text)
    except ValueError:
        return None
    if not isinstance(rec, dict) or rec.get("format") != RESULT_FORMAT:
        return None
    return {k: (math.nan if v is None and k in _FLOATS else v) for k, v in rec.items()}


def read_result(folder: Path) -> dict[str, Any] | None:
    """A folder's result.json, or None if it has none (or an unreadable one)."""
    try:
        return _parse_result((folder / RESULT).read_bytes())
    except OSError:
        return None


@contextmanager
def _locked(outdir: Path) -> Iterator[None]:
    fd = os.open(outdir / LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RuntimeError(f"{outdir}: another batch is running on this folder") from None
        yield
    finally:
        os.close(fd)


def _clean_staging(outdir: Path) -> None:
    """Leftovers of writers that died (hidden .NAME.*.tmp folders); safe under the lock."""
    for p in outdir.glob(".*.tmp"):
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)


def manifest_rows(jobs: Sequence[Job], outdir: Path) -> list[dict[str, Any]]:
    """One row per job, from its folder: the result when its hash is the job's, else status
    "missing"."""
    rows = []
    for j in jobs:
        rec = read_result(outdir / j.folder)
        if rec is None or rec.get("hash") != j.hash:
            rec = _record(j, "missing", "no result for this task (the batch was interrupted)")
            rec["finished"] = ""
        rows.append({c: rec.get(c, "") for c in MANIFEST_COLUMNS})
    return rows


def _replace(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_manifest(rows: Sequence[Mapping[str, Any]], outdir: Path) -> tuple[Path, Path]:
    """manifest.csv and manifest.parquet, each replaced atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=MANIFEST_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    csv_path, pq_path = outdir / "manifest.csv", outdir / "manifest.parquet"
    _replace(csv_path, buf.getvalue().encode())
    floats = {"tf", "wall", "worst_violation"}
    schema = pa.schema([(c, pa.float64() if c in floats else pa.string()) for c in MANIFEST_COLUMNS])
    table = pa.Table.from_pylist([dict(r) for r in rows], schema=schema)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    _replace(pq_path, sink.getvalue().to_pybytes())
    return csv_path, pq_path


def local_cluster(workers: int, **kwargs: Any) -> Any:
    """The LocalCluster run_batch starts: ``workers`` processes of one thread each, the
    dashboard on a free port, LOCAL_CLUSTER_CONFIG (the workers get it when they start) and
    LOCAL_CLUSTER_KWARGS (kwargs override them). Its client: local_client(cluster)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                            **{**LOCAL_CLUSTER_KWARGS, **kwargs})


def local_client(cluster: Any) -> Any:
    """A distributed.Client of a local_cluster() with LOCAL_CLUSTER_CONFIG (what run_batch uses)."""
    import dask
    from distributed import Client

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return Client(cluster)


def _finished_record(fut: Any, job: Job, out: Path) -> dict[str, Any] | None:
    """The record of a task that finished, read from the folder its worker wrote before
    returning (a small file read instead of a gather: a round trip client - scheduler - worker
    per task); None when the task did not finish or the folder does not show this run's result
    (a shared file system that is not up to date here yet): then the caller asks Dask."""
    if fut.status != "finished":
        return None
    rec = read_result(out / job.folder)
    if rec is None or rec.get("hash") != job.hash or rec.get("run") != job.run:
        return None
    return rec


def _validate_overrides(overrides: Mapping[str, Any]) -> None:
    m = overrides.get("method")
    if m is not None and m not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}")


def run_batch(tasks: Iterable[str | os.PathLike[str] | Mapping[str, Any]], outdir: str | os.PathLike[str],
              *, scheduler: str | None = None, workers: int | None = None, client: Any = None,
              method: str | None = None, grid: int | None = None, control_points: int | None = None,
              progress: bool = True, retry_failed: bool = False,
              on_result: Callable[[dict[str, Any]], Any] | None = None,
              log: IO[str] | None = sys.stderr) -> BatchResult:
    """Plan every task (paths or scara-task/1 dicts) into OUTDIR on Dask; see the module doc.

    client: a distributed.Client to use (it is left open); else scheduler: the address of a
    running scheduler; else a LocalCluster of ``workers`` processes (default: the CPU count)
    with one thread each. method, grid, control_points: planner overrides for every task
    (part of the task hash). progress: a progress bar on ``log``; on_result(record) is called
    on this thread for every task as it finishes. Raises ValueError (two tasks, one folder;
    bad overrides) and RuntimeError (another batch holds OUTDIR) before anything runs.
    """
    from distributed import Client, as_completed
    from tqdm import tqdm

    out = Path(os.path.abspath(outdir))
    overrides = {k: v for k, v in (("method", method), ("grid", grid),
                                   ("control_points", control_points)) if v is not None}
    _validate_overrides(overrides)
    jobs = make_jobs(tasks, overrides)
    out.mkdir(parents=True, exist_ok=True)
    say = (lambda msg: print(msg, file=log, flush=True)) if log is not None else (lambda msg: None)
    with _locked(out):
        _clean_staging(out)
        todo: list[Job] = []
        for j in jobs:
            rec = read_result(out / j.folder)
            status = rec.get("status") if rec is not None and rec.get("hash") == j.hash else None
            done = status is not None and status != "error" and (status == "ok" or not retry_failed)
            if not done:
                todo.append(j)
        t0 = t_ready = time.monotonic()
        own_cluster = own_client = None
        n_workers = 0
        dashboard = ""
        counts: Counter[str] = Counter()
        try:
            if todo:
                if client is None:
                    if scheduler:
                        client = own_client = Client(scheduler)
                    else:
                        own_cluster = local_cluster(workers or os.cpu_count() or 1)
                        client = own_client = local_client(own_cluster)
                n_workers = len(client.scheduler_info().get("workers", {}))
                t_ready = time.monotonic()
                dashboard = client.dashboard_link or ""
                say(f"scara-batch: {len(jobs)} tasks, {len(jobs) - len(todo)} already done; "
                    f"{n_workers} workers; dashboard {dashboard or '(none: install bokeh)'}")
                run = uuid.uuid4().hex[:8]
                todo = [dataclasses.replace(j, run=run) for j in todo]
                # one graph for the batch (client.map), not one update-graph message per task
                futures = dict(zip(client.map(_plan_job_task, todo, outdir=str(out), overrides=overrides,
                                              key=[f"scara-plan-{j.folder}-{run}" for j in todo], pure=False),
                                   todo))
                bar = tqdm(total=len(todo), file=log, disable=not progress or log is None, unit="task",
                           desc="scara-batch", dynamic_ncols=True)
                try:
                    for fut in as_completed(futures):
                        job = futures.pop(fut)
                        rec = _finished_record(fut, job, out)
                        if rec is None:
                            try:
                                rec = _parse_result(fut.result())
                                if rec is None:
                                    raise ValueError("the worker's record is not a result")
                            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: recorded
                                rec = _record(job, "error", f"{job.task}: {type(exc).__name__}: {exc}")
                                write_file_set(out / job.folder, {"task.json": job.text, RESULT: _dump(rec)},
                                               keep_others=False)
                        counts[rec["status"]] += 1
                        bar.update(1)
                        bar.set_postfix({k: v for k, v in counts.items()}, refresh=False)
                        if on_result is not None:
                            on_result(rec)
                finally:
                    bar.close()
                    for fut in futures:
                        fut.cancel()
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()
            _clean_staging(out)
            rows = manifest_rows(jobs, out)
            csv_path, pq_path = write_manifest(rows, out)
        wall = time.monotonic() - t_ready
    failed = sum(v for k, v in counts.items() if k != "ok")
    status_counts = dict(Counter(r["status"] for r in rows))
    res = BatchResult(rows, sum(counts.values()), len(jobs) - len(todo), failed, t_ready - t0, wall, n_workers,
                      dashboard, csv_path, pq_path, status_counts)
    say(f"scara-batch: {len(jobs)} tasks: {res.planned} planned, {res.skipped} skipped, {failed} failed"
        f" this run; manifest: " + ", ".join(f"{v} {k}" for k, v in sorted(status_counts.items()))
        + f"; {wall:.1f} s; {csv_path}, {pq_path.name}")
    return res
