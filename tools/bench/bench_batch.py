#!/usr/bin/env python3
"""Batch benchmark (prints only; not a test). Run by `make bench`, or directly:

    .venv/bin/python tools/bench/bench_batch.py [--overhead-tasks 30] [--overhead-reps 3]
                                                [--tasks 200] [--grid 2000] [--control-points 30]
                                                [--dask-defaults] [--idle ROUNDS]

(the throughput part alone, 200 tasks: --overhead-tasks 0; the overhead part alone: --tasks 0;
--idle ROUNDS: only the idle cluster's CPU a second with run_batch's settings, without the five
that drop periodic work, and with Dask's defaults)

The tasks are moves of the example workcell (tools/cells/pallet.json), taken evenly over its
lines and arcs.

1. Per-task overhead, side by side, with the tasks' own planner settings (grid 5000, 60
   control points: what a cell really runs, ~0.15-0.4 s a plan): --overhead-tasks tasks in
   chunks of CHUNK = 10, every chunk through the three paths, --overhead-reps times, the order
   rotating from chunk round to chunk round (and each chunk's from repetition to repetition) so
   that the three share whatever else the machine is doing:
     - bare CLI: build/bin/scara-plan as a process per task (start, read, plan, render, write);
     - Python path: scara_mtp.plan(...).save(...) in this process;
     - Dask: a batch of the chunk (scara_mtp.batch.run_batch with client=) on a running
       1-worker LocalCluster, the only cluster while this part runs; each chunk is a batch, so
       it pays a batch's fixed costs (jobs, hashes, resume check, manifest) once per 10 tasks.
   Each path's CPU time and the part of it spent inside scara_plan_solve are measured in the
   same run:
     - CLI: the process's CPU from wait4; its solve's CPU from plan.json "cpu_s" (the planning
       thread's CPU time inside scara_plan_solve, which the library measures itself);
     - Python: this thread's CPU around plan + save, and Plan.solve_cpu (thread CPU around the
       scara_plan_solve call);
     - Dask: the worker process's CPU (/proc, clock ticks) plus this process's (getrusage: the
       scheduler, the nanny and the client run here, and run_batch itself), and the solves' CPU
       from each result.json's "solve_cpu".
   The rest of a path = its CPU minus its solves'. It holds all that differs between the paths
   (process start, the Python layer, render's conversions, writing, Dask's scheduler, client,
   worker, their messages and their periodic work during the batch) and the render, the same C
   in all three.
   **Dask overhead, CPU reading** (the figure for "Dask overhead <= 5 % of the bare CLI's per-task
   time"): (rest of Dask per task - rest of the CLI per task) / the CLI's CPU per task. The
   solves are the same code on the same tasks (the tables are byte-identical, counted), so the
   two paths' true costs differ by their rests alone; taking the difference of the rests, not of
   the totals, leaves out the solves' CPU, which varies +-25 % on this shared machine (printed as
   "planning noise") while the rests are a few per cent of it. It is printed over all tasks and
   per chunk round (median, min .. max). On an idle machine a path's CPU and its wall agree
   within the waits for I/O, so the CLI's CPU per task is its per-task time there.
   **Wall reading**: per chunk round, Dask's wall per task / the CLI's - 1 (median, min .. max),
   and over all: the direct figure, as noisy as the machine.
   The same two readings for the Python path. Printed apart: Dask's CPU split (worker processes,
   the client's process, a batch's fixed cost: the chunk run again with every task skipped).
   And Dask's periodic work (heartbeats, monitors, timers: the idle cluster's CPU a second,
   measured for 10 s before the runs), which the CPU reading charges to each task for its wall
   time: under load a task's wall grows and so does that part; the estimate with a task's wall
   on an idle machine (the CLI's CPU per task) is printed beside it, as a model.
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
CLK_TCK = os.sysconf("SC_CLK_TCK")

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


def run_process(cmd, plan_json=None):
    """Run cmd; (status, wall s, CPU s of the process from wait4, and with plan_json the solve's
    CPU s that the plan records, "cpu_s")."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    solve = None
    if plan_json is not None and proc.returncode == 0:
        solve = json.loads(plan_json.read_text())["cpu_s"]
    return proc.returncode, wall, ru.ru_utime + ru.ru_stime, solve


def proc_cpu(pid):
    """CPU s of a process (every thread, also exited ones), from /proc (clock ticks)."""
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / CLK_TCK


def idle_rate(client, seconds=10.0):
    """CPU s per s of the idle cluster: (this process: scheduler, nanny, client; the workers)."""
    pids = list(client.run(os.getpid).values())
    w0, m0 = sum(proc_cpu(p) for p in pids), cpu_s()
    time.sleep(seconds)
    return (cpu_s() - m0) / seconds, (sum(proc_cpu(p) for p in pids) - w0) / seconds


def idle_configs(rounds, seconds=20.0):
    """--idle: the idle 1-worker cluster's CPU a second under three configurations, interleaved:
    run_batch's (batch.LOCAL_CLUSTER_CONFIG and LOCAL_CLUSTER_KWARGS), the same without the
    settings that drop periodic work (the five after the monitors' intervals), Dask's defaults."""
    import dask
    from distributed import Client, LocalCluster

    cut = ("distributed.admin.system-monitor.disk", "distributed.scheduler.active-memory-manager.start",
           "distributed.client.scheduler-info-interval")
    configs = {
        "run_batch's": (batch.LOCAL_CLUSTER_CONFIG, batch.LOCAL_CLUSTER_KWARGS),
        "without the five": ({k: v for k, v in batch.LOCAL_CLUSTER_CONFIG.items() if k not in cut}, {}),
        "Dask's defaults": ({}, {}),
    }
    got = {k: [] for k in configs}
    for _ in range(rounds):
        for name, (conf, kw) in configs.items():
            with dask.config.set(conf):
                with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  **kw) as c, Client(c) as client:
                    time.sleep(2)  # past the start
                    got[name].append(idle_rate(client, seconds))
    print(f"idle 1-worker LocalCluster, CPU ms a second ({rounds} rounds of {seconds:.0f} s, interleaved; "
          f"load average {loadavg()}):")
    for name, xs in got.items():
        print(f"  {name:18s} client's process (scheduler, nanny, client) "
              + ", ".join(f"{1e3 * m:.1f}" for m, _ in xs) + "; worker " + ", ".join(f"{1e3 * w:.1f}" for _, w in xs))


def overhead(files, tmp, client, reps):
    """Part 1 (module doc): every chunk of CHUNK tasks through the three paths, the order rotating,
    `reps` times. Returns the per-chunk measurements {path: [dict(wall, cpu, solve, n)]}, the
    chunk-rounds aligned, and how many tables were byte-identical in all three paths."""
    worker_pids = list(client.run(os.getpid).values())
    meas = {"cli": [], "py": [], "dask": []}
    same = 0

    def run_cli(chunk, out):
        m = {"wall": 0.0, "cpu": 0.0, "solve": 0.0, "n": 0}
        for f in chunk:
            code, wall, cpu, solve = run_process([str(PLAN), str(f), "-o", str(out / f.stem), "--quiet"],
                                                 out / f.stem / "plan.json")
            m["wall"] += wall
            m["cpu"] += cpu
            m["solve"] += solve or 0.0
            m["n"] += code == 0
        return m

    def run_py(chunk, out):
        m = {"wall": 0.0, "cpu": 0.0, "solve": 0.0, "n": 0}
        for f in chunk:
            t, c = time.perf_counter(), time.thread_time()  # the plan runs on this thread
            try:
                p = sm.plan(f)
                p.save(out / f.stem)
                m["n"] += 1
                m["solve"] += p.solve_cpu
            except sm.ScaraError:
                pass
            m["cpu"] += time.thread_time() - c
            m["wall"] += time.perf_counter() - t
        return m

    def run_dask(chunk, out):
        w0, m0 = [proc_cpu(p) for p in worker_pids], cpu_s()
        r = batch.run_batch(chunk, out, client=client, progress=False, log=None)
        w1, m1 = [proc_cpu(p) for p in worker_pids], cpu_s()
        recs = [json.loads((out / row["folder"] / "result.json").read_text()) for row in r.rows]
        ok = [x for x in recs if x["status"] == "ok"]
        # the same batch again, every task skipped: its fixed cost without Dask (jobs, hashes, resume, manifest)
        f0 = cpu_s()
        batch.run_batch(chunk, out, client=client, progress=False, log=None)
        return {"wall": r.wall, "cpu": sum(w1) - sum(w0) + m1 - m0, "solve": sum(x["solve_cpu"] for x in ok),
                "n": len(ok), "workers": sum(w1) - sum(w0), "client": m1 - m0, "fixed": cpu_s() - f0}

    runs = {"cli": run_cli, "py": run_py, "dask": run_dask}
    order = list(runs)
    for rep in range(reps):
        for k in range(0, len(files), CHUNK):
            chunk = files[k:k + CHUNK]
            r = (rep + k // CHUNK) % len(order)  # each chunk in every order over the repetitions
            for name in order[r:] + order[:r]:
                out = tmp / f"overhead-{name}-{rep}"
                m = runs[name](chunk, out)
                if m["n"] != len(chunk):
                    raise RuntimeError(f"{name}: {len(chunk) - m['n']} of {len(chunk)} tasks did not plan")
                meas[name].append(m)
            for f in chunk:
                tabs = [tmp / f"overhead-{d}-{rep}" / f.stem / "table.vtab" for d in order]
                same += all(t.exists() for t in tabs) and len({t.read_bytes() for t in tabs}) == 1
    return meas, same


def _q(xs):
    """median, min, max"""
    xs = sorted(xs)
    n = len(xs)
    med = xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])
    return med, xs[0], xs[-1]


def report_overhead(meas, same, ntasks, reps, idle):
    """Print part 1's figures (module doc) and return the CPU reading's median (a fraction)."""
    n = sum(m["n"] for m in meas["cli"])

    def per_task(name, key):
        return 1e3 * sum(m[key] for m in meas[name]) / n

    def rest(m, name):  # CPU per task that is not the solve, s
        return (m["cpu"] - m["solve"]) / m["n"]

    print(f"per task, side by side: {ntasks} tasks x {reps} repetitions in chunks of {CHUNK} "
          f"({len(meas['cli'])} chunk rounds, the order of the three rotating), their own planner settings; "
          f"identical tables {same}/{n}; load average {loadavg()}")
    print(f"  {'ms per task':24s} {'bare CLI':>9s} {'Python':>9s} {'Dask':>9s}")
    for key, label in (("wall", "wall"), ("cpu", "CPU, all of the path"), ("solve", "  of it scara_plan_solve")):
        print(f"  {label:24s} {per_task('cli', key):9.1f} {per_task('py', key):9.1f} {per_task('dask', key):9.1f}")
    r = {k: 1e3 * sum(rest(m, k) * m["n"] for m in meas[k]) / n for k in meas}
    print(f"  {'  the rest (not solve)':24s} {r['cli']:9.1f} {r['py']:9.1f} {r['dask']:9.1f}")
    dw, dc, df = (per_task("dask", k) for k in ("workers", "client", "fixed"))
    print(f"  Dask's CPU: worker processes {dw:.1f} ms per task (the solves {per_task('dask', 'solve'):.1f} of it), "
          f"the client's process (scheduler, nanny, client, run_batch) {dc:.1f}, of which the batch's fixed "
          f"cost (a rerun with every task skipped) {1e3 * sum(m['fixed'] for m in meas['dask']) / len(meas['dask']):.0f} ms "
          f"per batch of {CHUNK} = {df:.1f} ms per task")
    rate = idle[0] + idle[1]
    periodic = 1e3 * rate * per_task("dask", "wall") * 1e-3
    periodic_idle = 1e3 * rate * per_task("cli", "cpu") * 1e-3
    model = (r["dask"] - periodic + periodic_idle - r["cli"]) / per_task("cli", "cpu")
    print(f"  Dask's periodic work: the idle cluster used {1e3 * idle[0]:.1f} ms a second in the client's process and "
          f"{1e3 * idle[1]:.1f} in the worker (measured before), charged to every task for its wall: ~{periodic:.1f} ms "
          f"of Dask's rest here; with the wall of a task on an idle machine (the CLI's CPU, a model): ~{periodic_idle:.1f} ms, "
          f"Dask overhead {100 * model:+.2f} %")
    noise = [m["solve"] / c["solve"] - 1 for m, c in zip(meas["dask"] + meas["py"], meas["cli"] + meas["cli"])]
    med, lo, hi = _q(noise)
    print(f"  planning noise: the same solves' CPU in the Python or Dask path against the CLI's, chunk by chunk: "
          f"median {100 * med:+.1f} %, {100 * lo:+.1f} .. {100 * hi:+.1f} % (what a ratio of totals would carry)")
    out = None
    for name, label in (("py", "Python path"), ("dask", "Dask (1 worker)")):
        cpu = [(rest(m, name) - rest(c, "cli")) / (c["cpu"] / c["n"]) for m, c in zip(meas[name], meas["cli"])]
        wall = [(m["wall"] / m["n"]) / (c["wall"] / c["n"]) - 1 for m, c in zip(meas[name], meas["cli"])]
        (cm, cl, ch), (wm, wl, wh) = _q(cpu), _q(wall)
        tot = (r[name] - r["cli"]) / per_task("cli", "cpu")
        print(f"{label} overhead against the bare CLI, CPU reading (rest - CLI's rest) / CLI's CPU: "
              f"{r[name] - r['cli']:+.1f} ms per task, {100 * tot:+.2f} % over all; per chunk round median "
              f"{100 * cm:+.2f} %, {100 * cl:+.2f} .. {100 * ch:+.2f} %")
        print(f"{label} overhead against the bare CLI, wall reading (wall / CLI's wall - 1): per chunk round "
              f"median {100 * wm:+.1f} %, {100 * wl:+.1f} .. {100 * wh:+.1f} %; over all "
              f"{100 * (per_task(name, 'wall') / per_task('cli', 'wall') - 1):+.1f} %")
        if name == "dask":
            out = cm
    print(f"Dask overhead target <= 5 % of the bare CLI's per-task time (CPU reading, median): "
          f"{'met' if out <= 0.05 else 'NOT met'}")
    return out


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
    ap.add_argument("--overhead-reps", type=int, default=3, help="part 1: times every chunk runs through each path")
    ap.add_argument("--tasks", type=int, default=200, help="tasks of the throughput batch; 0 skips it")
    ap.add_argument("--grid", type=int, default=2000, help="throughput batch: planner grid")
    ap.add_argument("--control-points", type=int, default=30, help="throughput batch: B-spline size")
    ap.add_argument("--dask-defaults", action="store_true", help="clusters with Dask's default configuration")
    ap.add_argument("--idle", type=int, default=0, metavar="ROUNDS",
                    help="only the idle cluster's CPU a second under three configurations, ROUNDS times")
    args = ap.parse_args()
    if args.idle:
        idle_configs(args.idle)
        return 0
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
            connect = Client
        else:
            start, connect = batch.local_cluster, batch.local_client  # what run_batch starts
        clusters, clients = {}, {}

        def cluster(w):
            if w in clients:
                return clients[w]
            t0 = time.perf_counter()
            clusters[w] = start(w)
            clients[w] = connect(clusters[w])
            print(f"LocalCluster of {w} worker{'s' if w > 1 else ''}: started in {time.perf_counter() - t0:.1f} s")
            return clients[w]

        try:
            sub = pick(files, args.overhead_tasks) if args.overhead_tasks > 0 else []
            if sub:
                client = cluster(1)  # alone: another, idle, cluster would charge its ticking to this one
                batch.run_batch(sub[:2], tmp / "warm-up", client=client, progress=False, log=None)  # imports
                idle = idle_rate(client)
                meas, same = overhead(sub, tmp, client, args.overhead_reps)
                report_overhead(meas, same, len(sub), args.overhead_reps, idle)
            if args.tasks > 0:
                throughput(files, tmp, {1: cluster(1), 2: cluster(2)}, {"grid": args.grid, "control_points": args.control_points})
        finally:
            for c in list(clients):
                clients.pop(c).close()
                clusters.pop(c).close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
