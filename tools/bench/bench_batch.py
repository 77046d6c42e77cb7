#!/usr/bin/env python3
"""Batch benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_batch.py [--overhead-tasks 30] [--tasks 200]
                                                [--grid 2000] [--control-points 30]
                                                [--dask-defaults]

The tasks are moves of the example workcell (tools/cells/pallet.json), taken evenly over its
lines and arcs.

1. Per-task overhead, side by side, with the tasks' own planner settings (grid 5000, 60
   control points: what a cell really runs, ~1.5 s a plan): in chunks of 10 tasks, the bare
   CLI (build/bin/scara-plan as a process: start, read, plan, write), the Python path
   (scara_mtp.plan(...).save(...) in this process) and a Dask batch of the chunk on a
   running 1-worker LocalCluster (scara_mtp.batch.run_batch with client=: wall from the first
   submit to the manifest written, so each chunk pays the batch's fixed costs once), the order
   rotating from chunk to chunk so that the three share whatever else the machine is doing.
   Overhead = mean per-task time minus the CLI's, relative to the CLI's.
2. Throughput: a --tasks batch with --grid / --control-points (coarser than the tasks' own,
   ~0.2 s a plan, so that four batches of 200 stay within minutes) on a running LocalCluster
   of 1 and of 2 worker processes (one thread each), in the order 1, 2, 2, 1 (a linear drift
   of the machine's load cancels); tasks/s from the mean wall per cluster, speed-up =
   wall(1) / wall(2). Printed apart: the clusters' start-up, and the CPU time per task of the
   plans (result.json "cpu"), of the rest of the worker processes and of this process
   (scheduler and client). --dask-defaults starts the clusters with Dask's own configuration
   instead of scara_mtp.batch.LOCAL_CLUSTER_CONFIG, to see what that costs.

The machine is shared: the load average is printed as it goes; a speed-up needs two idle cores
(with a competing job, the kernel shares the cores between sessions, not between processes),
so rerun when the load is high.
"""

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "build" / "bin" / "scara-plan"
CELL = ROOT / "tools" / "cells" / "pallet.json"

import scara_mtp as sm  # noqa: E402
from scara_mtp import batch, cell  # noqa: E402

CHUNK = 10


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def cpu_s(who: int = resource.RUSAGE_SELF) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def pick(items, n):
    """n items spread evenly over the list (the cell lists its lines, then its arcs)."""
    return items if n >= len(items) else [items[(k * len(items)) // n] for k in range(n)]


def overhead(files, tmp, client):
    """Part 1: the tasks' own settings; per-task wall and CPU (ms) of cli, py, dask."""
    tot = {"cli": 0.0, "py": 0.0, "dask": 0.0}
    cpu = {"cli": 0.0, "py": 0.0, "dask": 0.0, "dask-main": 0.0}

    def run_cli(chunk):
        t, c = time.perf_counter(), cpu_s(resource.RUSAGE_CHILDREN)
        for f in chunk:
            subprocess.run([str(PLAN), str(f), "-o", str(tmp / "cli" / f.stem), "--quiet"], capture_output=True)
        cpu["cli"] += cpu_s(resource.RUSAGE_CHILDREN) - c
        return time.perf_counter() - t

    def run_py(chunk):
        t, c = time.perf_counter(), time.thread_time()  # the plans run on this thread
        for f in chunk:
            try:
                sm.plan(f).save(tmp / "py" / f.stem)
            except sm.ScaraError:
                pass
        cpu["py"] += time.thread_time() - c
        return time.perf_counter() - t

    def run_dask(chunk):
        w0, m0 = client.run(cpu_s), cpu_s()
        wall = batch.run_batch(chunk, tmp / "dask-overhead", client=client, progress=False, log=None).wall
        w1, m1 = client.run(cpu_s), cpu_s()
        cpu["dask"] += sum(w1[a] - w0[a] for a in w1)
        cpu["dask-main"] += m1 - m0  # scheduler and client (and the idle 2-worker cluster's scheduler)
        return wall

    runs = {"cli": run_cli, "py": run_py, "dask": run_dask}
    order = list(runs)
    same = 0
    for k in range(0, len(files), CHUNK):
        chunk = files[k:k + CHUNK]
        r = (k // CHUNK) % len(order)
        for name in order[r:] + order[:r]:
            tot[name] += runs[name](chunk)
        for f in chunk:
            tabs = [tmp / d / f.stem / "table.vtab" for d in ("cli", "py", "dask-overhead")]
            same += all(t.exists() for t in tabs) and len({t.read_bytes() for t in tabs}) == 1
    n = len(files)
    return {k: 1e3 * v / n for k, v in tot.items()}, {k: 1e3 * v / n for k, v in cpu.items()}, same


def main() -> int:
    from distributed import Client

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--overhead-tasks", type=int, default=30, help="tasks of part 1 (own settings); 0 skips it")
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the throughput batch")
    ap.add_argument("--grid", type=int, default=2000, help="throughput batch: planner grid")
    ap.add_argument("--control-points", type=int, default=30, help="throughput batch: B-spline size")
    ap.add_argument("--dask-defaults", action="store_true", help="clusters with Dask's default configuration")
    args = ap.parse_args()
    moves = cell.generate(CELL)
    print(f"{len(moves)} moves in {CELL.relative_to(ROOT)}; load average {loadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        tmp = Path(tmp)
        files = cell.write_tasks(pick(moves, args.tasks), tmp / "tasks")
        if args.dask_defaults:
            from distributed import LocalCluster

            def start(w):
                return LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0")
        else:
            start = batch.local_cluster  # what run_batch starts
        t0 = time.perf_counter()
        c1 = start(1)
        t1 = time.perf_counter()
        c2 = start(2)
        t2 = time.perf_counter()
        clients = {1: Client(c1), 2: Client(c2)}
        print(f"LocalCluster start-up: {t1 - t0:.1f} s (1 worker), {t2 - t1:.1f} s (2 workers)")
        try:
            sub = pick(files, args.overhead_tasks) if args.overhead_tasks > 0 else []
            ms, cpu, same = overhead(sub, tmp, clients[1]) if sub else ({}, {}, 0)
            if sub:
                cli, py, d1 = ms["cli"], ms["py"], ms["dask"]
                m = len(sub)
                print(f"per task, side by side over {m} tasks, their own planner settings (load average {loadavg()}): "
                      f"bare CLI {cli:.1f} ms, Python path {py:.1f} ms, Dask 1 worker {d1:.1f} ms; "
                      f"identical tables {same}/{m}")
                dc = cpu["dask"] + cpu["dask-main"]
                print(f"CPU per task (what the load does not change): bare CLI {cpu['cli']:.1f} ms, Python path "
                      f"{cpu['py']:.1f} ms, Dask {dc:.1f} ms (worker {cpu['dask']:.1f}, scheduler and client "
                      f"{cpu['dask-main']:.1f}): Dask {100 * (dc - cpu['cli']) / cpu['cli']:+.1f} % of the CLI's CPU")
                print(f"Python path overhead against the bare CLI: {py - cli:+.1f} ms per task, {100 * (py - cli) / cli:+.1f} %")
                ovh = (d1 - cli) / cli
                print(f"Dask overhead against the bare CLI: {d1 - cli:+.1f} ms per task, {100 * ovh:+.1f} % "
                      f"(target <= 5 %: {'met' if ovh <= 0.05 else 'NOT met'}); against the Python path a worker "
                      f"runs: {d1 - py:+.1f} ms, {100 * (d1 - py) / py:+.1f} %")

            n = len(files)
            over = {"grid": args.grid, "control_points": args.control_points}
            print(f"throughput: {n} tasks ({sum('-line' in f.stem for f in files)} lines, "
                  f"{sum('-arc' in f.stem for f in files)} arcs), grid {args.grid}, control points {args.control_points}")
            walls = {1: [], 2: []}
            last = None
            for k, w in enumerate((1, 2, 2, 1)):
                cl = clients[w]
                w0, m0 = cl.run(cpu_s), cpu_s()
                r = batch.run_batch(files, tmp / f"dask-{k}", client=cl, progress=False, log=None, **over)
                w1, m1 = cl.run(cpu_s), cpu_s()
                plan_cpu = sum(json.loads((tmp / f"dask-{k}" / row["folder"] / "result.json").read_text())["cpu"]
                               for row in r.rows)
                worker_cpu = sum(w1[a] - w0[a] for a in w1)
                walls[w].append(r.wall)
                last = r
                print(f"  {w} worker{'s' * (w > 1)}: {r.wall:.1f} s, {n / r.wall:.2f} tasks/s ({r.status_counts}); "
                      f"CPU per task: plans {1e3 * plan_cpu / n:.1f} ms, rest of the workers "
                      f"{1e3 * (worker_cpu - plan_cpu) / n:.1f} ms, scheduler and client {1e3 * (m1 - m0) / n:.1f} ms "
                      f"({(m1 - m0) / r.wall:.3f} CPU-s per s); load average {loadavg()}")
            w1_, w2_ = (sum(walls[w]) / len(walls[w]) for w in (1, 2))
            speedup = w1_ / w2_
            print(f"throughput: {n / w1_:.2f} tasks/s on 1 worker, {n / w2_:.2f} tasks/s on 2 workers; "
                  f"speed-up {speedup:.2f}x (target >= 1.8x: {'met' if speedup >= 1.8 else 'NOT met'})")
            print(f"manifest: {len(last.rows)} rows for {n} tasks, each task once: "
                  f"{sorted(r['task'] for r in last.rows) == sorted(map(str, files))}")
        finally:
            for c in clients.values():
                c.close()
            c1.close()
            c2.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
