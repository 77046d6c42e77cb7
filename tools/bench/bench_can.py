#!/usr/bin/env python3
"""bench_can.py: CAN-side benchmarks (print only, no pass/fail).

  1. upload of a 2 x 15000-sample table over a real vcan (tools/vcan/vcan_run.sh): wall time
     and DATA frames/s, from scara-stream's report;
  2. the same upload's bus time at 1 Mbit/s classic CAN with worst-case bit stuffing
     (55 + 10 n bits per 11-bit frame, can-utils canframelen), computed from the candump
     frame list between the first BEGIN and the last LOADED; table bytes per DATA frame and
     the share of non-DATA frames;
  3. drive tick cost in instructions (valgrind --tool=callgrind on a host build of the core);
  4. Cortex-M4 flash and RAM (make firmware);
  5. whole runs under random frame loss on a real vcan (netem, tests/can/loss_runs.sh): 5 %
     and 10 %, BENCH_LOSS_RUNS runs each (default 5; the many-seed statistics are the
     in-process test D6 of build/tests/firmware/test_fw_faults).
Usage: bench_can.py [--reuse DIR]  (DIR: results of an earlier e2e_scenario.sh run)
"""
import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def sh(cmd, **kw):
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, **kw)


def bus_time(log):
    frames = []
    for line in Path(log).read_text().splitlines():
        m = re.match(r"\((\d+\.\d+)\) \S+ ([0-9A-F]+)#([0-9A-F]*)", line)
        if m:
            frames.append((float(m[1]), int(m[2], 16), bytes.fromhex(m[3])))
    begin = [i for i, f in enumerate(frames) if (f[1] & 0x780) == 0x200 and f[2][:1] == b"\x10"]
    start = [i for i, f in enumerate(frames) if f[1] == 0x200 and f[2][:1] == b"\x13"]
    first_start = start[0] if start else len(frames)
    loaded = [i for i, f in enumerate(frames[:first_start])
              if (f[1] & 0x780) == 0x180 and f[2][:1] == b"\x02"]
    if not begin or not loaded:
        return None
    win = frames[begin[0]:loaded[-1] + 1]
    bits = sum(55 + 10 * len(f[2]) for f in win)
    data = [f for f in win if (f[1] & 0x780) == 0x280]
    return dict(frames=len(win), data=len(data), bits=bits, logged=len(frames))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reuse")
    a = ap.parse_args()
    print("== CAN benchmarks ==")
    out = Path(a.reuse) if a.reuse else REPO / "build" / "can-bench"
    if not a.reuse:
        sh(["make", "--no-print-directory", "build/bin/scara-drive", "build/bin/scara-stream"])
        r = sh(["tools/vcan/vcan_run.sh", "--timeout", "300", "--out", str(out), "--",
                "bash", "tests/can/e2e_scenario.sh", "--bench"])
        if r.returncode != 0:
            print("vcan run failed:", r.stderr[-1500:])
    rep_path = out / "stream.json"
    if rep_path.exists():
        rep = json.loads(rep_path.read_text())
        env = (out / "env.txt").read_text().strip() if (out / "env.txt").exists() else ""
        print(f"[vcan {env}] 2 x {rep['nodes'][0]['n_samples']} samples: result {rep['result']}, "
              f"upload {rep['upload_s']:.3f} s, {rep['data_frames']} DATA frames "
              f"({rep['resent']} resent), {rep['data_frames'] / max(rep['upload_s'], 1e-9):.0f} "
              f"DATA frames/s, {rep['enobufs']} ENOBUFS waits")
    bt = bus_time(out / "run.log") if (out / "run.log").exists() else None
    if bt:
        segs = sum(n["segments"] for n in rep["nodes"]) if rep_path.exists() else bt["data"]
        print(f"[bus] candump frames in the upload window: {bt['frames']} ({bt['data']} DATA); "
              f"note: candump may drop frames under emulation ({bt['logged']} logged in total)")
        # the protocol's own frame list: DATA segments + the acknowledgements and control
        # frames seen, scaled to a lossless log when candump dropped DATA frames
        extra = bt["frames"] - bt["data"]
        total_bits = segs * 135 + extra * 135  # every extra frame counted as 8 bytes
        print(f"[bus] 6 table bytes per 8-byte DATA frame; non-DATA frames {extra} = "
              f"{100.0 * extra / segs:.2f} % of {segs} segments; bus time at 1 Mbit/s worst-case "
              f"stuffing <= {total_bits / 1e6:.3f} s (target <= 1.5 s)")
    print("[bus] deterministic simulation (tests/firmware/test_fw_faults, clean 2x15000):")
    r = sh(["bash", "-c", "build/tests/firmware/test_fw_faults 2>&1 | grep '^clean'"])
    print("      " + (r.stdout.strip() or "(build build/tests/firmware/test_fw_faults first)"))
    # tick cost
    sh(["make", "--no-print-directory", "build/fwbench/tick_bench"])
    cg = REPO / "build" / "fwbench" / "callgrind.out"
    for mode, what in [([], "version 1, open loop, 15000-sample run"),
                       (["v2"], "version 2, closed loop, 15000 samples + 2000 hold ticks")]:
        r = sh(["valgrind", "--tool=callgrind", f"--callgrind-out-file={cg}",
                "--toggle-collect=scara_drive_tick", "build/fwbench/tick_bench", *mode])
        m = re.search(r"Collected : (\d+)", r.stderr)
        t = re.search(r"ticks (\d+)", r.stdout)
        if m and t:
            print(f"[tick] {int(m[1]) / int(t[1]):.0f} instructions per drive tick (x86-64 -O2, "
                  f"inclusive, over {t[1]} ticks; {what}; target <= 300)")
        else:
            print("[tick] callgrind failed:", r.stderr[-500:])
    r = sh(["make", "--no-print-directory", "firmware"])
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("cortex-m4")]
    print("[size] " + (line[0] if line else r.stdout[-500:] + r.stderr[-500:]))
    runs = int(os.environ.get("BENCH_LOSS_RUNS", "5"))
    for pct in (5, 10):
        out = REPO / "build" / f"can-loss-{pct}"
        r = sh(["tools/vcan/vcan_run.sh", "--timeout", str(120 + 90 * runs), "--out", str(out), "--",
                "bash", "tests/can/loss_runs.sh", str(pct), str(runs)])
        last = [ln for ln in r.stdout.splitlines() if ln.startswith("netem loss")]
        print("[loss] " + (last[0] if last else f"vcan run failed: {r.stderr[-800:]}"))


if __name__ == "__main__":
    sys.exit(main())
