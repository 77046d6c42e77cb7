"""Closed-loop playback (issue 8): scara-plan's version-2 tables played by the drive cores,
tick by tick, against the CVODE plant (scara-sim, tools/cosim), and scara-sim's edges.

Tolerances (the issue's "done when", each a requirement, not a measured value):
  SINGLE_TOL    1e-4 m  max distance to the path under any single model error of the figures
  COMBINED_TOL  2e-4 m  ... under all of them at once
  NOMINAL_TOL   1e-5 m  nominal closed loop: no worse than the open-loop replay's 0.01 mm
  HOLD_TOL      1e-4 m  thesis_rrp joint 3 during 2 s of hold after the table
Measured (make bench, tools/bench/bench_loop.py): 0.002-0.031 mm single, 0.03-0.06 mm combined,
0.0017 / 0.0056 mm nominal, 0.001 mm hold; open loop the same errors cost 0.3-94 mm.
"""

import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

from conftest import BUILD, ROOT

sys.path.insert(0, str(ROOT / "reference_py"))
from scara_ref import vtab  # noqa: E402

SIM = BUILD / "bin" / "scara-sim"
PLAN = BUILD / "bin" / "scara-plan"
SINGLE_TOL = 1e-4
COMBINED_TOL = 2e-4
NOMINAL_TOL = 1e-5
HOLD_TOL = 1e-4
TASKS = ROOT / "tools" / "tasks"


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    out = {}
    for name in ("thesis_spiral", "thesis_rrp"):
        d = tmp_path_factory.mktemp(name) / "plan"
        p = subprocess.run([PLAN, TASKS / f"{name}.json", "-o", d, "--quiet"], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        out[name] = d
    return out


def sim(name, plan, outdir, *args, expect=0):
    p = subprocess.run([SIM, TASKS / f"{name}.json", plan / "table.vtab", "-o", outdir, "--plan",
                        plan / "trajectory.csv", *map(str, args)], capture_output=True, text=True)
    assert p.returncode == expect, p.stderr + p.stdout
    return json.loads((outdir / "sim.json").read_text()) if expect in (0, 7) else None


def peaks_within_consistent(d):
    """"within" is the planner's judgement: ratio <= 1 + the planner's tolerance (1e-3)."""
    for name, pk in d["peaks"].items():
        if not isinstance(pk, dict) or "ratio" not in pk:
            continue
        assert pk["tolerance"] == 1e-3
        ratios = [r for r in pk["ratio"] if r is not None]
        assert pk["within"] == all(r <= 1 + pk["tolerance"] for r in ratios), name


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
def test_nominal_closed_loop_ShouldBeAsGoodAsTheOpenLoopReplay(plans, tmp_path, name):
    d = sim(name, plans[name], tmp_path)
    assert d["table"]["version"] == 2 and d["loop"]["mode"] == "closed"
    assert d["path_distance"]["max_m"] <= NOMINAL_TOL
    assert d["verdict"]["pass"], d["verdict"]["line"]
    assert d["loop"]["drives_ok"]
    assert all(j["done_crc_matches"] and j["drive_state"] == "RUNNING" for j in d["loop"]["joints"])
    # the drive never applies more than U_max (u_sat of the table)
    assert all(p <= lim * (1 + 1e-9) for p, lim in zip(d["peaks"]["U"]["peak"], d["peaks"]["U"]["limit"]))
    peaks_within_consistent(d)


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
@pytest.mark.parametrize("perturb", ["inertia=+10%", "R=+5%", "friction=-20%"])
def test_a_model_error_ShouldCostCentimetresOpenLoopAndStayWithinTolClosedLoop(plans, tmp_path, name, perturb):
    closed = sim(name, plans[name], tmp_path / "closed", "--perturb", perturb)
    opened = sim(name, plans[name], tmp_path / "open", "--perturb", perturb, "--open-loop")
    assert opened["loop"]["mode"] == "open"
    assert opened["path_distance"]["max_m"] > 10 * SINGLE_TOL  # the loop is what keeps the tip
    assert closed["path_distance"]["max_m"] <= SINGLE_TOL
    assert all(p <= lim * (1 + 1e-9) for p, lim in zip(closed["peaks"]["U"]["peak"],
                                                        closed["peaks"]["U"]["limit"]))


def test_all_errors_at_once_ShouldStayWithinTwiceTheTolerance(plans, tmp_path):
    d = sim("thesis_spiral", plans["thesis_spiral"], tmp_path, "--perturb", "combined")
    assert d["options"]["perturb"] == "combined"
    assert d["path_distance"]["max_m"] <= COMBINED_TOL
    # the voltage the loop may use ends at U_max: saturation, never beyond
    assert all(p <= lim * (1 + 1e-9) for p, lim in zip(d["peaks"]["U"]["peak"], d["peaks"]["U"]["limit"]))
    assert sum(j["saturated_s"] for j in d["loop"]["joints"]) >= 0
    # currents beyond I_max are reported with by how much
    i = d["peaks"]["I"]
    assert all(abs(o - max(r - 1, 0)) < 1e-12 for o, r in zip(i["over_by"], i["ratio"]))


def test_gravity_joint_ShouldHoldWithinTolFor2sAfterTheTable(plans, tmp_path):
    d = sim("thesis_rrp", plans["thesis_rrp"], tmp_path, "--perturb", "combined", "--settle", "2")
    assert d["hold"]["duration_s"] >= 2.0
    assert d["hold"]["joint_error_max"][2] <= HOLD_TOL
    assert d["path_distance"]["max_m"] <= COMBINED_TOL
    j3 = d["loop"]["joints"][2]
    assert j3["safe_state"] == "hold" and abs(j3["u_hold_V"]) > 1.0  # m3 g: 0.52 A x 2 ohm


def test_check_ShouldExit7OnFailAndStillWriteTheOutputs(plans, tmp_path):
    d = sim("thesis_spiral", plans["thesis_spiral"], tmp_path, "--tol-mm", "1e-6", "--check", expect=7)
    assert not d["verdict"]["pass"]
    assert (tmp_path / "sim.csv").stat().st_size > 0
    d = sim("thesis_spiral", plans["thesis_spiral"], tmp_path, "--tol-mm", "1e-6")  # without --check: 0
    assert not d["verdict"]["pass"]


def test_output_set_ShouldBeReplacedWholeOrNotAtAll(plans, tmp_path):
    """Issue 12 item 4: a new sim.json never lands beside an old sim.csv."""
    sim("thesis_spiral", plans["thesis_spiral"], tmp_path, "--settle", "0.1")
    old_json = (tmp_path / "sim.json").read_bytes()
    (tmp_path / "sim.csv").unlink()
    (tmp_path / "sim.csv").mkdir()  # a folder in the way of the second file
    p = subprocess.run([SIM, TASKS / "thesis_spiral.json", plans["thesis_spiral"] / "table.vtab", "-o", tmp_path,
                        "--settle", "0.2"], capture_output=True, text=True)
    assert p.returncode == 6, p.stderr
    assert "sim.csv" in p.stderr
    assert (tmp_path / "sim.json").read_bytes() == old_json
    assert sorted(x.name for x in tmp_path.iterdir()) == ["sim.csv", "sim.json"]


def table_v1(path, period_ns, n=10):
    path.write_bytes(vtab.encode_vtab(np.zeros((2, n), dtype=np.int16), period_ns, [1000, 1000]))


def test_a_1ns_period_ShouldBeBoundedByTheInput(tmp_path):
    """Issue 12 item 5: period_ns = 1 once wrote one row per nanosecond of the settle phase."""
    table = tmp_path / "t.vtab"
    table_v1(table, 1)
    p = subprocess.run([SIM, TASKS / "thesis_spiral.json", table, "-o", tmp_path / "out"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    rows = (tmp_path / "out" / "sim.csv").read_text().count("\n")
    assert rows <= 10 + 5000 + 3  # samples, SETTLE_ROWS_MAX settle rows, header and ends


def test_a_version2_table_the_drives_cannot_tick_ShouldBeRefused(tmp_path):
    loop = [dict(q_lsb_p=1000, q0=0, u_sat_uv=20_000_000, u_hold=0, safe_state=0, kp=1.0, ki=0.0,
                 kd=0.0, tau_d=0.0, e_max=1.0)] * 2
    table = tmp_path / "t.vtab"
    table.write_bytes(vtab.encode_vtab2(np.zeros((2, 10), dtype=np.int16), np.zeros((2, 10), dtype=np.int64),
                                        1, [1000, 1000], loop))
    p = subprocess.run([SIM, TASKS / "thesis_spiral.json", table, "-o", tmp_path / "out"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "whole microseconds" in p.stderr
    assert not (tmp_path / "out").exists()
