#!/usr/bin/env python3
"""Batch benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_batch.py [--tasks 200] [--overhead-tasks 100]
                                                [--grid 2000] [--control-points 30] [--full]

The tasks are moves of the example workcell (tools/cells/pallet.json), taken evenly over its
lines and arcs, planned with the given grid and control points (default: coarser than the
tasks' own 5000 / 60, which take ~1.5 s a plan, so that the benchmark stays within minutes;
--full plans with the tasks' own settings).

1. Per-task overhead, side by side: in chunks of 10 tasks, the bare CLI (build/bin/scara-plan
   as a process: start, read, plan, write), the Python path (scara_mtp.plan(...).save(...) in
   this process) and a Dask batch of the chunk on a running 1-worker LocalCluster
   (scara_mtp.batch.run_batch with client=; wall from the first submit to the manifest
   written), the order rotating from chunk to chunk, so that the three share whatever else
   the machine is doing. Overhead = mean per-task time minus the CLI's, relative to the CLI's.
2. Throughput: the whole batch on a running LocalCluster of 1 and of 2 worker processes (one
   thread each), in the order 1, 2, 2, 1 (a linear drift of the machine's load cancels);
   tasks/s from the mean wall per cluster, speed-up = wall(1) / wall(2). The clusters'
   start-up is printed apart; so is the CPU time per task of the plans (result.json "cpu"),
   of the rest of the worker processes, and of this process (scheduler and client).
   --dask-defaults runs the clusters with Dask's own configuration instead of
   scara_mtp.batch.LOCAL_CLUSTER_CONFIG, to see what that costs.
The machine is shared: the load average is printed as it goes; rerun when it is high.
"""
import argparse
import json
import os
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


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def pick(tasks, n):
    """n tasks spread evenly over the list (the cell lists its lines, then its arcs)."""
    if n >= len(tasks):
        return tasks
    return [tasks[(k * len(tasks)) // n] for k in range(n)]


def main() -> int:
    from distributed import Client

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the throughput batch")
    ap.add_argument("--overhead-tasks", type=int, default=100, help="tasks of the side-by-side overhead run")
    ap.add_argument("--grid", type=int, default=2000)
    ap.add_argument("--control-points", type=int, default=30)
    ap.add_argument("--full", action="store_true", help="the tasks' own planner settings (slow)")
    ap.add_argument("--dask-defaults", action="store_true", help="clusters with Dask's default configuration")
    args = ap.parse_args()
    over = {} if args.full else {"grid": args.grid, "control_points": args.control_points}
    flags = [] if args.full else ["--grid", str(args.grid), "--control-points", str(args.control_points)]
    tasks = pick(cell.generate(CELL), args.tasks)
    n = len(tasks)
    print(f"{n} moves of {CELL.relative_to(ROOT)} ({sum(t['path']['type'] == 'line' for t in tasks)} lines, "
          f"{sum(t['path']['type'] == 'arc' for t in tasks)} arcs); planner "
          f"{'the tasks own' if args.full else f'grid {args.grid}, control points {args.control_points}'}; "
          f"load average {loadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        tmp = Path(tmp)
        files = cell.write_tasks(tasks, tmp / "tasks")
        t0 = time.perf_counter()
        if args.dask_defaults:
            from distributed import LocalCluster

            def start(w):
                return LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0")
        else:
            start = batch.local_cluster  # what run_batch starts
        c1 = start(1)
        t1 = time.perf_counter()
        c2 = start(2)
        t2 = time.perf_counter()
        clients = {1: Client(c1), 2: Client(c2)}
        print(f"LocalCluster start-up: {t1 - t0:.1f} s (1 worker), {t2 - t1:.1f} s (2 workers)")
        try:
            # 1. overhead, side by side in chunks
            m = min(args.overhead_tasks, n)
            sub = pick(files, m)
            tot = {"cli": 0.0, "py": 0.0, "dask": 0.0}
            same = 0

            def run_cli(chunk):
                t = time.perf_counter()
                codes = [subprocess.run([str(PLAN), str(f), "-o", str(tmp / "cli" / f.stem), "--quiet", *flags],
                                        capture_output=True).returncode for f in chunk]
                return time.perf_counter() - t, codes

            def run_py(chunk):
                t = time.perf_counter()
                for f in chunk:
                    try:
                        sm.plan(f, **over).save(tmp / "py" / f.stem)
                    except sm.ScaraError:
                        pass
                return time.perf_counter() - t, None

            def run_dask(chunk):
                r = batch.run_batch(chunk, tmp / "dask-overhead", client=clients[1], progress=False, log=None, **over)
                return r.wall, None

            runs = {"cli": run_cli, "py": run_py, "dask": run_dask}
            order = list(runs)
            for k in range(0, m, 10):
                chunk = sub[k:k + 10]
                rot = order[(k // 10) % 3:] + order[:(k // 10) % 3]
                for name in rot:
                    dt, codes = runs[name](chunk)
                    tot[name] += dt
                for f in chunk:
                    a = tmp / "cli" / f.stem / "table.vtab"
                    b, c = tmp / "py" / f.stem / "table.vtab", tmp / "dask-overhead" / f.stem / "table.vtab"
                    same += a.exists() and b.exists() and c.exists() and \
                        a.read_bytes() == b.read_bytes() == c.read_bytes()
            cli_ms, py_ms, d1_ms = (1e3 * tot[x] / m for x in ("cli", "py", "dask"))
            print(f"per task, side by side over {m} tasks (load average {loadavg()}): bare CLI {cli_ms:.1f} ms, "
                  f"Python path {py_ms:.1f} ms, Dask (1 worker) {d1_ms:.1f} ms; identical tables {same}/{m}")
            ovh_py = (py_ms - cli_ms) / cli_ms
            ovh = (d1_ms - cli_ms) / cli_ms
            print(f"Python path overhead against the bare CLI: {py_ms - cli_ms:+.1f} ms per task, {100 * ovh_py:+.1f} %")
            print(f"Dask overhead against the bare CLI: {d1_ms - cli_ms:+.1f} ms per task, {100 * ovh:+.1f} % "
                  f"(target <= 5 %: {'met' if ovh <= 0.05 else 'NOT met'}); against the Python path a worker "
                  f"runs: {d1_ms - py_ms:+.1f} ms, {100 * (d1_ms - py_ms) / py_ms:+.1f} %")

            # 2. throughput, 1 2 2 1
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
                print(f"  batch of {n} on {w} worker{'s' * (w > 1)}: {r.wall:.1f} s, {n / r.wall:.2f} tasks/s "
                      f"({r.status_counts}); CPU per task: plans {1e3 * plan_cpu / n:.1f} ms, rest of the workers "
                      f"{1e3 * (worker_cpu - plan_cpu) / n:.1f} ms, scheduler and client {1e3 * (m1 - m0) / n:.1f} ms "
                      f"({(m1 - m0) / r.wall:.3f} CPU-s per s); load average {loadavg()}")
            w1, w2 = (sum(walls[w]) / len(walls[w]) for w in (1, 2))
            speedup = w1 / w2
            print(f"throughput: {n / w1:.2f} tasks/s on 1 worker, {n / w2:.2f} tasks/s on 2 workers; "
                  f"speed-up {speedup:.2f}x (target >= 1.8x: {'met' if speedup >= 1.8 else 'NOT met'})")
            print(f"manifest rows: {len(last.rows)} for {n} tasks, each once: "
                  f"{sorted(r['task'] for r in last.rows) == sorted(map(str, files))}")
        finally:
            for c in clients.values():
                c.close()
            c1.close()
            c2.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
