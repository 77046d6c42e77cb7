#!/usr/bin/env python3
"""Identification on simulated true arms (prints only; not a test). Run by `make bench`, or:

    .venv/bin/python tools/bench/bench_identify.py [--draws 1,2,3] [--quick]

1. thesis_spiral, draws 1..3, the logs played as the drives play the excitation tables:
   closed loop through the drive cores, the excitation's loop at 10 Hz (the default); the
   worst error per group, the excitation's distance to its own path on the true arm, the
   replanned and the nominal tables open loop on the true arm, and the closed-loop comparison
   (python -m scara_identify validate, one or two lines per draw).
2. The same draws with the logs played open loop, and closed loop with the product's 30 Hz
   loop: why the excitation runs closed loop at 10 Hz (tools/identify/README.md).
3. thesis_rrp, draw 1 (its vertical axis's armature faster than the tick), with the
   closed-loop comparison.
--quick: part 1 only.
"""
import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_identify import validate  # noqa: E402

TASKS = ROOT / "tools" / "tasks"


def section(title, task, draws, **kw):
    print(f"-- {title}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_identify.") as d:
        res = validate.run(TASKS / task, d, draws, log=lambda m: print(m, flush=True), **kw)
    ex = res["excite"]
    print(f"   excitation: {len(ex['runs'])} runs, {sum(r['tf'] for r in ex['runs']):.1f} s of motion, "
          f"stacked cond {ex['cond_stacked']:.3g}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", default="1,2,3")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    draws = [int(x) for x in a.draws.split(",")]
    section("thesis_spiral: logs closed loop (10 Hz excitation loop), closed-loop comparison", "thesis_spiral.json",
            draws)
    if a.quick:
        return 0
    section("thesis_spiral: logs open loop", "thesis_spiral.json", draws, log_loop="open", closed_draws=set())
    section("thesis_spiral: logs closed loop with the product's 30 Hz loop", "thesis_spiral.json", draws,
            excite_loop_hz=30.0, closed_draws=set())
    section("thesis_rrp: logs closed loop (10 Hz), closed-loop comparison", "thesis_rrp.json", [draws[0]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
