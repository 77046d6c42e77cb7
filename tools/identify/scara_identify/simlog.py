"""The simulated plant as the drives log it: a "true" arm drawn around a nominal task, and a
scara-sim (CVODE) run of a voltage table on it turned into LOG_Nn records (candump .log).

Drive log model (what tools/can/scara_canlog.py and firmware/protocol/README.md describe):
one record per tick T (the table period) and joint, from t = 0 (START) through the settle
phase; LogPos = floor(N q cpr / 2 pi) counts of a homed incremental encoder on the motor
(cpr = 4096 lines x 4 = 16384 by default; zero at q = 0); LogVolt = the voltage applied over
the tick [kT, (k+1)T) plus Gaussian noise sigma_u; LogCurr = the armature current sampled at
kT plus Gaussian noise sigma_i; both then quantised by the DBC fields (1 mV, 1 mA). Noise is
drawn from numpy's default_rng(seed).
"""
import copy
import csv
import os
import subprocess
import tempfile
from pathlib import Path

import can
import numpy as np

from . import _paths
from .taskio import base_params_doc, read_doc, write_task
from scara_ref.fileio import write_file

import scara_canlog  # noqa: E402  (tools/can, via _paths)

CPR = 16384
SIGMA_U = 0.01  # V
SIGMA_I = 0.005  # A


def draw_true_doc(doc, task, seed, spread=0.30):
    """A "true" arm: every physical parameter of the nominal task scaled by its own factor drawn
    uniformly in [1 - spread, 1 + spread] (default_rng(seed)); Kt and Kb of one motor share a
    factor (a power-conserving motor keeps Kt = Kb in SI). Geometry, gears, smoothing constants,
    the normal force (only mu fn matters), limits, path and planner are not drawn. Draws whose
    mass matrix is not positive definite for every q2 are redrawn (a physical arm has
    ZZ1R ZZ2 > k^2); returns (document, factors)."""
    rng = np.random.default_rng(seed)
    n = task.robot.n
    for _ in range(100):
        f = lambda: float(rng.uniform(1 - spread, 1 + spread))  # noqa: E731
        out = base_params_doc(doc, task)
        bp, robot = out["robot"]["base_params"], out["robot"]
        factors = {}
        for k in ("ZZ1R", "ZZ2", "l1MX2", "l1MY2"):
            factors[k] = f()
            bp[k] *= factors[k]
        factors["Ia"] = [f() for _ in range(n)]
        bp["Ia"] = [a * s for a, s in zip(bp["Ia"], factors["Ia"])]
        if n == 3:
            factors["m3"] = f()
            robot["m3"] *= factors["m3"]
        fr = robot["friction"]
        factors["viscous"] = [f() for _ in range(n)]
        factors["coulomb"] = [f() for _ in range(n)]
        fr["viscous"] = [v * s for v, s in zip(fr["viscous"], factors["viscous"])]
        fr["coulomb"] = [v * s for v, s in zip(fr["coulomb"], factors["coulomb"])]
        if "contact" in out:
            factors["mu"] = f()
            out["contact"]["mu"] *= factors["mu"]
        factors["motors"] = []
        for m in out["motors"]:
            mf = {"R": f(), "L": f(), "Km": f()}
            m["R"] *= mf["R"]
            m["L"] *= mf["L"]
            m["Kt"] *= mf["Km"]
            m["Kb"] *= mf["Km"]
            factors["motors"].append(mf)
        q2 = np.linspace(-np.pi, np.pi, 721)
        k = bp["l1MX2"] * np.cos(q2) - bp["l1MY2"] * np.sin(q2)
        det = (bp["ZZ1R"] + bp["ZZ2"] + 2 * k + bp["Ia"][0]) * (bp["ZZ2"] + bp["Ia"][1]) - (bp["ZZ2"] + k) ** 2
        if np.all(det > 0) and np.all(bp["ZZ1R"] + bp["ZZ2"] + 2 * k + bp["Ia"][0] > 0):
            out["name"] = f"{doc['name'][:50]}_true{seed}"
            return out, factors
    raise RuntimeError("no positive-definite draw in 100 tries")


def arm_on_path(arm_doc, path_doc):
    """The arm (robot, motors, contact) of arm_doc on the path, limits and planner of path_doc."""
    out = copy.deepcopy(path_doc)
    for k in ("robot", "motors"):
        out[k] = copy.deepcopy(arm_doc[k])
    out.pop("contact", None)
    if "contact" in arm_doc:
        out["contact"] = copy.deepcopy(arm_doc["contact"])
    return out


def run_sim(task_path, table_path, outdir, settle=0.5, closed_loop=True):
    """scara-sim TASK TABLE -o OUTDIR; returns the columns of OUTDIR/sim.csv as arrays, at the
    ticks only (rows at t = k T, k = 0, 1, ...: scara-sim adds none in between without --plan).

    closed_loop: a version-2 table plays through the drive cores (the feedback the drive adds
    is in the applied voltage U, which is what a drive logs); False plays its feed-forward
    alone (--open-loop), as a version-1 drive would."""
    cmd = [_paths.program("scara-sim"), str(task_path), str(table_path), "-o", str(outdir),
           "--settle", repr(float(settle))]
    if not closed_loop:
        cmd.append("--open-loop")
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({res.returncode}): {res.stderr.strip()}")
    with open(Path(outdir) / "sim.csv", newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {h: body[:, i] for i, h in enumerate(head)}


def sim_to_records(sim, task, seed, cpr=CPR, sigma_u=SIGMA_U, sigma_i=SIGMA_I):
    """(t, counts, volts, amps) of the drive log of a scara-sim run (module docstring)."""
    n = task.robot.n
    rng = np.random.default_rng(seed)
    t = sim["t"]
    q = np.stack([sim[f"q{j + 1}"] for j in range(n)], axis=1)
    U = np.stack([sim[f"U{j + 1}"] for j in range(n)], axis=1)
    I = np.stack([sim[f"I{j + 1}"] for j in range(n)], axis=1)
    counts = np.floor(q * task.motors.gear[:n] * cpr / (2 * np.pi)).astype(np.int64)
    volts = U + sigma_u * rng.standard_normal(U.shape)
    amps = I + sigma_i * rng.standard_normal(I.shape)
    return t, counts, volts, amps


def simulate_log(true_path, excite_path, table_path, out_log, seed, cpr=CPR, sigma_u=SIGMA_U,
                 sigma_i=SIGMA_I, settle=0.5, keep_sim=None, closed_loop=True):
    """Play TABLE (planned for the excitation task) on the true arm with scara-sim, in closed
    loop through the drive cores unless closed_loop is False, and write the drive log OUT_LOG
    (suffix .log / .asc / .blf). Returns the number of records per node."""
    true_doc, _ = read_doc(true_path)
    excite_doc, _ = read_doc(excite_path)
    doc = arm_on_path(true_doc, excite_doc)
    with tempfile.TemporaryDirectory() as d:
        task_file = Path(d) / "task.json"
        write_task(task_file, doc)
        _, task = read_doc(task_file)
        sim = run_sim(task_file, table_path, keep_sim or Path(d) / "sim", settle, closed_loop)
    t, counts, volts, amps = sim_to_records(sim, task, seed, cpr, sigma_u, sigma_i)
    write_log(out_log, scara_canlog.encode_run(t, counts, volts, amps))
    return len(t)


LOG_SUFFIXES = (".log", ".asc", ".blf")  # python-can's candump, Vector ASC and BLF writers


def log_format(path):
    """The log format python-can writes for path: its suffix; a special file (/dev/null, a FIFO)
    without one of them gets candump .log. ValueError for a regular file with another suffix."""
    path = Path(path)
    if path.suffix in LOG_SUFFIXES:
        return path.suffix
    if path.exists() and not Path(os.path.realpath(path)).is_file():
        return ".log"
    raise ValueError(f"{path}: unknown log format {path.suffix!r}: name it .log (candump), .asc or .blf")


def write_log(path, messages):
    """Write messages as a drive log, whole or not at all (scara_ref.fileio: a special file is
    written into): python-can's writer for the format (log_format) renders them in a private
    temporary folder first."""
    suffix = log_format(path)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d) / f"run{suffix}"
        with can.Logger(str(tmp)) as writer:
            for m in messages:
                writer.on_message_received(m)
        write_file(path, tmp.read_bytes())
