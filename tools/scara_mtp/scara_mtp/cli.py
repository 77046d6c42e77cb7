"""The programs scara-batch and scara-cell (entry points of the package). Exit codes follow the
scheme of the C programs (tools/cli/cli_exit.h)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_USAGE, EXIT_INVALID, EXIT_REFUSED, EXIT_IO, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 6, 7, 130


class _Parser(argparse.ArgumentParser):
    """argparse with the scheme's usage code (argparse's own is 2, "invalid input" here)."""

    def error(self, message: str):  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: {message}\n")


def batch_main(argv: list[str] | None = None) -> int:
    ap = _Parser(
        prog="scara-batch",
        description="Plan many tasks in parallel on Dask: one folder per task in OUTDIR (the plan's files, "
        "task.json, result.json) and OUTDIR/manifest.csv and manifest.parquet (task, hash, status, tf, wall, "
        "worst violation, message). A re-run skips the tasks already planned from the same task text.",
        epilog="exit codes (tools/cli/cli_exit.h): 0 every task planned, 1 usage, 2 invalid cell file, 6 OUTDIR "
        "not writable or in use by another batch, 7 the batch ran and wrote its manifest but some tasks did not "
        "plan (their status and message are in it), 130 interrupted")
    ap.add_argument("tasks", nargs="*", metavar="TASK.json", help="scara-task/1 files")
    ap.add_argument("-o", "--outdir", required=True, metavar="OUTDIR")
    ap.add_argument("--cell", action="append", default=[], metavar="CELL.json",
                    help="also plan every move of this workcell (scara-cell/1; repeatable)")
    ap.add_argument("--scheduler", metavar="ADDR", help="a running Dask scheduler (tcp://host:8786); "
                    "default: a LocalCluster on this machine")
    ap.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: CPU count)")
    ap.add_argument("--method", choices=("auto", "thesis"), help="override every task's planner method")
    ap.add_argument("--grid", type=int, metavar="M", help="override every task's grid (10..200000)")
    ap.add_argument("--control-points", type=int, metavar="K", help="B-spline size of the auto method")
    ap.add_argument("--retry-failed", action="store_true", help="plan failed tasks again even if unchanged")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        ap.error("--workers must be >= 1")
    from .batch import run_batch
    from .cell import CellError, generate

    tasks: list = list(args.tasks)
    try:
        for c in args.cell:
            tasks += generate(c)
    except CellError as err:
        print(f"scara-batch: {err}", file=sys.stderr)
        return EXIT_INVALID
    if not tasks:
        ap.error("no tasks (give TASK.json files or --cell)")
    try:
        res = run_batch(tasks, args.outdir, scheduler=args.scheduler, workers=args.workers, method=args.method,
                        grid=args.grid, control_points=args.control_points, progress=not args.no_progress,
                        retry_failed=args.retry_failed)
    except ValueError as err:
        print(f"scara-batch: {err}", file=sys.stderr)
        return EXIT_USAGE
    except (RuntimeError, OSError) as err:
        print(f"scara-batch: {err}", file=sys.stderr)
        return EXIT_IO
    except KeyboardInterrupt:
        print("scara-batch: interrupted; the manifest lists what is missing, and a re-run plans only that",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if res.ok else EXIT_FAILED


def cell_main(argv: list[str] | None = None) -> int:
    ap = _Parser(
        prog="scara-cell",
        description="Write the scara-task/1 tasks of every move of a workcell (scara-cell/1, tools/cells/README.md) "
        "into TASKDIR (replaced as one set), one NAME.json per move.",
        epilog="exit codes (tools/cli/cli_exit.h): 0 written, 1 usage, 2 invalid cell file, 3 --check found a "
        "path the arm cannot follow, 6 TASKDIR not writable")
    ap.add_argument("cell", metavar="CELL.json")
    ap.add_argument("-o", "--outdir", metavar="TASKDIR", help="where to write the tasks (omit with --check to "
                    "only check)")
    ap.add_argument("--check", action="store_true",
                    help="check with the C library that the arm can follow every path (IK along it)")
    args = ap.parse_args(argv)
    from .cell import CellError, generate, reach, write_tasks

    try:
        tasks = generate(args.cell)
    except CellError as err:
        print(f"scara-cell: {err}", file=sys.stderr)
        return EXIT_INVALID
    code = EXIT_OK
    if args.check:
        margins = [reach(t) for t in tasks]
        bad = [(t["name"], m) for t, m in zip(tasks, margins) if not m["ok"]]
        for name, m in bad:
            print(f"scara-cell: {name}: path refused at gamma = {m['fail_gamma']:.6f} ({m['status']})",
                  file=sys.stderr)
        good = [m for m in margins if m["ok"]]
        if good:
            print(f"scara-cell: {len(good)} of {len(tasks)} paths followable; min |sin q2| "
                  f"{min(m['min_abs_sin_q2'] for m in good):.3f}, reach {min(m['min_reach'] for m in good):.3f} .. "
                  f"{max(m['max_reach'] for m in good):.3f} m")
        code = EXIT_REFUSED if bad else EXIT_OK
    if args.outdir:
        try:
            files = write_tasks(tasks, args.outdir)
        except OSError as err:
            print(f"scara-cell: {err}", file=sys.stderr)
            return EXIT_IO
        print(f"scara-cell: {len(files)} tasks in {Path(args.outdir)}")
    elif not args.check:
        ap.error("give -o TASKDIR or --check")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(batch_main())
