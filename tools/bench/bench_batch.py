#!/usr/bin/env python3
"""Batch benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_batch.py [--overhead-tasks 30] [--tasks 200]
                                                [--grid 2000] [--control-points 30]
                                                [--dask-defaults]

(the throughput part alone, 200 tasks: --overhead-tasks 0; the overhead part alone: --tasks 0)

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
   ~0.2 s a plan, so that the batches stay within minutes), run three ways side by side in
   the order serial, 1, 2, 2, 1, serial (a linear drift of the machine's load cancels):
   serial (batch.plan_job on every task in this process: the workers' own work, no Dask), a
   batch on a running LocalCluster of 1 and of 2 worker processes (one thread each). For each
   run: the wall, the CPU time used (plans, result.json "cpu"; the rest of the worker
   processes; this process: client, and the LocalCluster's scheduler) and the cores it
   obtained (CPU used / wall). Then, from the means per mode:
     - measured speed-up: wall(1 worker) / wall(2 workers), and serial / 2 workers;
     - cores obtained by each mode: on a machine whose other users take CPU the 2 workers get
       fewer than 2, whatever the batch does;
     - CPU cost of parallelism: CPU(2 workers) / CPU(1 worker), all processes;
     - the idle-machine estimate: each worker's busy time replaced by its plans' CPU time, the
       gaps between its tasks (scheduling, start, tail: measured, so under load pessimistic)
       kept, and no run shorter than its total CPU time over the 2 cores:
         wall_idle = max(max_w (cpu_plans_w + gap_w), cpu_all / 2),
       speed-up = wall_idle(1) / wall_idle(2). This is a model of the run on 2 idle cores, not
       a measurement; the measured ratio on a quiet machine is the figure that counts (the
       command at the end reprints it there).
   Printed apart: the clusters' start-up. --dask-defaults starts the clusters with Dask's own
   configuration instead of scara_mtp.batch.LOCAL_CLUSTER_CONFIG, to see what that costs.

The machine is shared: the load average is printed as it goes; a measured speed-up needs two
idle cores (with a competing job, the kernel shares the cores between sessions, not between
processes), so rerun when the load is high.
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


def run_serial(files, out, over):
    """The workers' work (batch.plan_job) on every task in this thread, no Dask."""
    jobs = batch.make_jobs(files, over)
    t, c = time.perf_counter(), cpu_s()
    recs = [batch.plan_job(j, str(out), over) for j in jobs]
    wall, cpu = time.perf_counter() - t, cpu_s() - c
    plan_cpu = sum(r["cpu"] for r in recs)
    return {"wall": wall, "plans": plan_cpu, "workers": 0.0, "main": cpu - plan_cpu, "statuses": _counts(recs),
            "per_worker": {"this process": (wall - sum(r["wall"] for r in recs), plan_cpu)}, "rows": recs}


def _counts(recs):
    out = {}
    for r in recs:
        out[r["status"]] = out.get(r["status"], 0) + 1
    return out


def run_dask(files, out, client, over):
    w0, m0 = client.run(cpu_s), cpu_s()
    r = batch.run_batch(files, out, client=client, progress=False, log=None, **over)
    w1, m1 = client.run(cpu_s), cpu_s()
    recs = [json.loads((out / row["folder"] / "result.json").read_text()) for row in r.rows]
    plan_cpu = sum(x["cpu"] for x in recs)
    per_worker = {}
    for w in w1:  # every worker, also one that got no task (its gap is the whole wall)
        mine = [x for x in recs if x["worker"] == w]
        per_worker[w] = (r.wall - sum(x["wall"] for x in mine), sum(x["cpu"] for x in mine))
    return {"wall": r.wall, "plans": plan_cpu, "workers": sum(w1[a] - w0[a] for a in w1) - plan_cpu,
            "main": m1 - m0, "statuses": r.status_counts, "per_worker": per_worker, "rows": r.rows}


def idle_wall(run, cores=2):
    """The run on `cores` idle cores (module doc): each worker busy for its plans' CPU plus the
    gaps measured between its tasks, and no shorter than all its CPU over the cores."""
    cpu_all = run["plans"] + run["workers"] + run["main"]
    return max(max(gap + cpu for gap, cpu in run["per_worker"].values()), cpu_all / cores)


def throughput(files, tmp, clients, over):
    n = len(files)
    print(f"throughput: {n} tasks ({sum('-line' in f.stem for f in files)} lines, "
          f"{sum('-arc' in f.stem for f in files)} arcs), grid {over['grid']}, control points {over['control_points']}; "
          f"order serial, 1, 2, 2, 1, serial")
    runs = {"serial": [], 1: [], 2: []}
    label = {"serial": "serial  ", 1: "1 worker", 2: "2 workers"}
    last = None
    for k, mode in enumerate(("serial", 1, 2, 2, 1, "serial")):
        out = tmp / f"throughput-{k}"
        r = run_serial(files, out, over) if mode == "serial" else run_dask(files, out, clients[mode], over)
        cpu_all = r["plans"] + r["workers"] + r["main"]
        runs[mode].append(r)
        if mode != "serial":
            last = r
        print(f"  {label[mode]}: wall {r['wall']:6.1f} s, {n / r['wall']:.2f} tasks/s ({r['statuses']}); CPU used "
              f"{cpu_all:.1f} s (plans {r['plans']:.1f}, rest of the workers {r['workers']:.1f}, this process "
              f"{r['main']:.1f}): {cpu_all / r['wall']:.2f} cores obtained; load average {loadavg()}")

    def mean(mode, f):
        return sum(f(r) for r in runs[mode]) / len(runs[mode])

    wall = {m: mean(m, lambda r: r["wall"]) for m in runs}
    cpu = {m: mean(m, lambda r: r["plans"] + r["workers"] + r["main"]) for m in runs}
    idle = {m: mean(m, idle_wall) for m in runs}
    s12, ss2 = wall[1] / wall[2], wall["serial"] / wall[2]
    print("throughput, means per mode, side by side:")
    print(f"  {'':10s} {'serial':>9s} {'1 worker':>9s} {'2 workers':>9s}")
    print(f"  {'wall s':10s} {wall['serial']:9.1f} {wall[1]:9.1f} {wall[2]:9.1f}")
    print(f"  {'tasks/s':10s} {n / wall['serial']:9.2f} {n / wall[1]:9.2f} {n / wall[2]:9.2f}")
    print(f"  {'CPU s':10s} {cpu['serial']:9.1f} {cpu[1]:9.1f} {cpu[2]:9.1f}")
    print(f"  {'cores got':10s} {cpu['serial'] / wall['serial']:9.2f} {cpu[1] / wall[1]:9.2f} {cpu[2] / wall[2]:9.2f}")
    print(f"  {'idle est s':10s} {idle['serial']:9.1f} {idle[1]:9.1f} {idle[2]:9.1f}")
    print(f"measured speed-up on 2 workers: {s12:.2f}x against 1 worker, {ss2:.2f}x against serial "
          f"(target >= 1.8x: {'met' if s12 >= 1.8 else 'NOT met'} here, with {cpu[2] / wall[2]:.2f} cores obtained "
          f"of 2; load average {loadavg()})")
    print(f"CPU cost of parallelism: CPU(2 workers) / CPU(1 worker) = {cpu[2] / cpu[1]:.3f}; "
          f"idle-machine estimate (a model, module doc): {idle[1] / idle[2]:.2f}x against 1 worker, "
          f"{idle['serial'] / idle[2]:.2f}x against serial")
    print(f"manifest: {len(last['rows'])} rows for {n} tasks, each task once: "
          f"{sorted(r['task'] for r in last['rows']) == sorted(map(str, files))}")
    print(f"rerun on a quiet machine: .venv/bin/python tools/bench/bench_batch.py --overhead-tasks 0 --tasks {n} "
          f"--grid {over['grid']} --control-points {over['control_points']}")


def main() -> int:
    from distributed import Client

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--overhead-tasks", type=int, default=30, help="tasks of part 1 (own settings); 0 skips it")
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the throughput batch; 0 skips it")
    ap.add_argument("--grid", type=int, default=2000, help="throughput batch: planner grid")
    ap.add_argument("--control-points", type=int, default=30, help="throughput batch: B-spline size")
    ap.add_argument("--dask-defaults", action="store_true", help="clusters with Dask's default configuration")
    args = ap.parse_args()
    moves = cell.generate(CELL)
    print(f"{len(moves)} moves in {CELL.relative_to(ROOT)}; load average {loadavg()}")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        tmp = Path(tmp)
        # the overhead part's tasks are taken from the throughput batch's (from the cell without one)
        files = cell.write_tasks(pick(moves, args.tasks if args.tasks > 0 else args.overhead_tasks), tmp / "tasks")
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

            if args.tasks > 0:
                throughput(files, tmp, clients, {"grid": args.grid, "control_points": args.control_points})
        finally:
            for c in clients.values():
                c.close()
            c1.close()
            c2.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
