"""scara-sim (lib/sim, CVODE): shipped tasks replay their tables within the product's
tolerance, deliberately wrong tables are caught, the energy balances, the CLI contract holds.

Tables come from build/bin/scara-table-from-profile (a slow septic rest-to-rest profile along
the task's path, voltages from the inverse model, interval means by Simpson's rule) until the
planner writes them; SCARA_SIM_BIN overrides the directory of both programs.

Tolerances (named, with reasons):
  PATH_TOL      1e-4 m  the product's acceptance tolerance (0.1 mm), applied to the distance of
                        the tip from the path curve, to the final position and to the
                        time-aligned error against the plan.
  NOMINAL_TOL   2e-5 m  what a nominal replay must reach: the measured worst case is ~1e-5 m
                        (the 1 mV quantisation of the table, thesis_spiral_torque: no viscous
                        friction to damp it); 5x below PATH_TOL so that a regression shows long
                        before the verdict flips.
  ENERGY_REL    1e-6    relative energy residual: the integrals are CVODE states (rtol 1e-9);
                        measured ~4e-9. Dropping the smallest term (contact, 3.6e-3 of the
                        total on thesis_spiral) would be 3600x over.
"""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

from conftest import BUILD, ROOT, TASKS

BIN = pathlib.Path(os.environ.get("SCARA_SIM_BIN", BUILD / "bin"))
SIM = BIN / "scara-sim"
PROFILE = BIN / "scara-table-from-profile"
PATH_TOL = 1e-4
NOMINAL_TOL = 2e-5
ENERGY_REL = 1e-6
TASK_IDS = [t.stem for t in TASKS]


def _need(binary):
    if not binary.exists():
        pytest.fail(f"{binary} missing: run `make all` (it builds tools/cli/scara_*.c)")


def _task(name):
    return ROOT / "tools" / "tasks" / f"{name}.json"


class Tables:
    """Tables and plans made by scara-table-from-profile, cached per argument list."""

    def __init__(self, root):
        self.root, self.made = root, {}

    def get(self, name, *args):
        key = (name, *args)
        if key not in self.made:
            _need(PROFILE)
            stem = "_".join([name, *(a.strip("-").replace(".", "p") for a in args)])
            vtab, plan = self.root / f"{stem}.vtab", self.root / f"{stem}.plan.csv"
            proc = subprocess.run([PROFILE, _task(name), "-o", vtab, "--plan", plan, *args],
                                  capture_output=True, text=True)
            assert proc.returncode == 0, proc.stderr + proc.stdout
            self.made[key] = (vtab, plan)
        return self.made[key]


@pytest.fixture(scope="session")
def tables(tmp_path_factory):
    return Tables(tmp_path_factory.mktemp("sim_tables"))


def run_sim(name, table, outdir, *args, expect=0):
    _need(SIM)
    proc = subprocess.run([SIM, _task(name), table, "-o", outdir, *map(str, args)],
                          capture_output=True, text=True)
    assert proc.returncode == expect, proc.stderr + proc.stdout
    if expect != 0:
        return proc, None
    return proc, json.loads((pathlib.Path(outdir) / "sim.json").read_text())


# ---- nominal replay -------------------------------------------------------------------------


@pytest.mark.parametrize("name", TASK_IDS)
def test_sim_nominal_table_replays_within_tolerance(name, tables, tmp_path):
    vtab, plan = tables.get(name)
    proc, res = run_sim(name, vtab, tmp_path, "--plan", plan)
    assert res["path_distance"]["max_m"] <= NOMINAL_TOL
    assert res["final"]["error_at_tf_m"] <= NOMINAL_TOL
    # after settling: 0 V for scara2r (the drive); the last sample held for scara_rrp
    assert res["final"]["error_after_settle_m"] <= NOMINAL_TOL
    assert res["plan"]["tip_error_max_m"] <= NOMINAL_TOL
    assert res["plan"]["rows_compared"] == res["plan"]["rows"]
    assert res["verdict"]["pass"]
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith("sim: max distance to path ") and line.endswith("PASS (tolerance 0.1 mm)")
    for quantity in ("U", "I", "dI", "qd", "I_rms"):
        assert res["peaks"][quantity]["within"], (quantity, res["peaks"][quantity])
    # the profile ends at rest: the arm must too
    assert max(abs(v) for v in res["final"]["qd_after_settle"]) < 1e-3


@pytest.mark.parametrize("name", TASK_IDS)
def test_sim_energy_balances(name, tables, tmp_path):
    vtab, _ = tables.get(name)
    _, res = run_sim(name, vtab, tmp_path)
    for when in ("at_tf", "at_end"):
        e = res["energy"][when]
        assert abs(e["relative_residual"]) <= ENERGY_REL, e
        assert e["copper_loss_J"] > 0 and e["friction_dissipation_J"] > 0
        assert e["contact_dissipation_J"] >= 0
    if name == "thesis_rrp":  # d goes from 0.12 to 0.20 m: the potential energy -m3 g d falls
        assert res["energy"]["at_tf"]["potential_change_J"] == pytest.approx(-1.0 * 9.81 * 0.08, rel=1e-3)


def test_sim_energy_balance_notices_a_non_conservative_motor(tables, tmp_path):
    """Kt != Kb converts energy that is not there: the balance must show it (so it checks
    something); changing both together (Km) keeps it."""
    vtab, _ = tables.get("thesis_spiral")
    _, res = run_sim("thesis_spiral", vtab, tmp_path / "kt", "--perturb", "Kt=-5%")
    assert abs(res["energy"]["at_tf"]["relative_residual"]) > 1e-3
    _, res = run_sim("thesis_spiral", vtab, tmp_path / "km", "--perturb", "Km=-5%")
    assert abs(res["energy"]["at_tf"]["relative_residual"]) <= ENERGY_REL


# ---- wrong tables are caught ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp", "line"])
@pytest.mark.parametrize("scale", ["1.05", "0.95"])
def test_sim_scaled_table_is_out_of_tolerance(name, scale, tables, tmp_path):
    vtab, _ = tables.get(name, "--scale", scale)
    proc, res = run_sim(name, vtab, tmp_path)
    assert res["path_distance"]["max_m"] > 10 * PATH_TOL
    assert not res["verdict"]["pass"]
    assert proc.stdout.strip().endswith("FAIL (tolerance 0.1 mm)")


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
@pytest.mark.parametrize("shift", ["10", "-10"])
def test_sim_shifted_table_is_caught_by_the_time_aligned_error(name, shift, tables, tmp_path):
    """A table delayed or advanced by 10 samples starts from rest all the same, so the tip
    still follows the curve (the geometric distance cannot see a pure time shift); the
    time-aligned error against the plan does."""
    vtab, _ = tables.get(name, "--shift", shift)
    _, plan = tables.get(name)
    _, res = run_sim(name, vtab, tmp_path, "--plan", plan)
    assert res["plan"]["tip_error_max_m"] > 10 * PATH_TOL
    assert not res["verdict"]["pass"]
    assert res["path_distance"]["max_m"] <= NOMINAL_TOL


def test_sim_interval_means_replay_better_than_point_samples(tables, tmp_path):
    """The planner's sampling rule: the mean of U over each interval (Simpson). A point sample
    at the interval start lags by half a period, which costs > 0.1 mm time-aligned; the
    midpoint sample is as good as the mean at this speed."""
    _, plan = tables.get("thesis_spiral")
    errors = {}
    for how in ("mean", "start", "mid"):
        vtab, _ = tables.get("thesis_spiral", "--sampling", how)
        _, res = run_sim("thesis_spiral", vtab, tmp_path / how, "--plan", plan)
        errors[how] = res["plan"]["tip_error_max_m"]
    assert errors["mean"] <= NOMINAL_TOL
    assert errors["start"] > PATH_TOL
    assert errors["mid"] <= NOMINAL_TOL


def test_sim_rrp_falls_after_the_table_with_zero_volts(tables, tmp_path):
    """scara_rrp's joint 3 carries gravity: with the drive's 0 V after the table it falls; the
    report therefore holds the last sample on that joint only ("auto") and says so."""
    vtab, _ = tables.get("thesis_rrp")
    _, res = run_sim("thesis_rrp", vtab, tmp_path / "zero", "--settle-voltage", "zero")
    assert res["final"]["error_at_tf_m"] <= NOMINAL_TOL
    assert res["final"]["error_after_settle_m"] > 10 * PATH_TOL
    _, res = run_sim("thesis_rrp", vtab, tmp_path / "auto")
    assert res["options"]["settle_voltage"] == ["zero", "zero", "last"]
    assert "not the drive" in res["final"]["settle_voltage"]
    assert res["final"]["error_after_settle_m"] <= NOMINAL_TOL


def test_sim_linear_hold_replays_the_nominal_table(tables, tmp_path):
    vtab, plan = tables.get("thesis_spiral")
    _, res = run_sim("thesis_spiral", vtab, tmp_path, "--hold", "linear", "--plan", plan)
    assert res["options"]["hold"] == "linear"
    assert res["plan"]["tip_error_max_m"] <= NOMINAL_TOL


def test_sim_perturbed_model_reports_a_larger_error(tables, tmp_path):
    vtab, plan = tables.get("thesis_spiral")
    _, nominal = run_sim("thesis_spiral", vtab, tmp_path / "n", "--plan", plan)
    _, off = run_sim("thesis_spiral", vtab, tmp_path / "p", "--plan", plan, "--perturb", "friction=+20%")
    assert off["options"]["perturb"] == "friction=+20%"
    assert off["plan"]["tip_error_max_m"] > 100 * nominal["plan"]["tip_error_max_m"]


# ---- outputs and the command line -----------------------------------------------------------


def test_sim_writes_csv_and_json_and_nothing_else(tables, tmp_path):
    vtab, _ = tables.get("thesis_rrp")
    _, res = run_sim("thesis_rrp", vtab, tmp_path, "--settle", "0.1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.csv", "sim.json"]
    header = (tmp_path / "sim.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "I1", "I2", "I3", "U1", "U2", "U3",
                      "x", "y", "z", "dist", "phase"]
    data = np.loadtxt(tmp_path / "sim.csv", delimiter=",", skiprows=1)
    n = res["table"]["n_samples"]
    assert len(data) == n + 1 + 100  # every boundary, then every period of the settle phase
    assert np.all(np.diff(data[:, 0]) > 0)
    assert data[-1, 0] == pytest.approx(res["table"]["duration_s"] + 0.1)
    cv = res["cvode"]
    for key in ("steps", "rhs_evals", "jac_evals", "err_test_fails", "wall_time_s", "wall_per_sim_s"):
        assert cv[key] >= 0
    assert cv["restarts"] >= 1


def test_sim_cli_exit_codes(tables, tmp_path):
    _need(SIM)
    vtab, _ = tables.get("thesis_spiral")
    rrp_vtab, _ = tables.get("thesis_rrp")

    def sim(*args):
        return subprocess.run([SIM, *map(str, args)], capture_output=True, text=True)

    assert sim("--help").returncode == 0
    assert sim().returncode == 1
    assert sim(_task("thesis_spiral"), vtab).returncode == 1  # no -o
    assert sim(_task("thesis_spiral"), vtab, "-o", tmp_path, "--hold", "cubic").returncode == 1
    bad = sim(_task("thesis_spiral"), vtab, "-o", tmp_path, "--perturb", "mass=+5%")
    assert bad.returncode == 1 and "mass" in bad.stderr
    bad_task = sorted((ROOT / "tests" / "data" / "tasks" / "bad").glob("*.json"))[0]
    assert sim(bad_task, vtab, "-o", tmp_path).returncode == 2
    assert sim(_task("thesis_spiral"), tmp_path / "missing.vtab", "-o", tmp_path).returncode == 6
    assert sim(_task("missing"), vtab, "-o", tmp_path).returncode == 6
    corrupt = tmp_path / "corrupt.vtab"
    data = bytearray(vtab.read_bytes())
    data[100] ^= 1
    corrupt.write_bytes(bytes(data))
    proc = sim(_task("thesis_spiral"), corrupt, "-o", tmp_path)
    assert proc.returncode == 2 and "corrupt.vtab" in proc.stderr
    proc = sim(_task("thesis_spiral"), rrp_vtab, "-o", tmp_path)  # 3 joints for a 2-joint task
    assert proc.returncode == 2 and "joints" in proc.stderr
    bad_plan = tmp_path / "plan.csv"
    bad_plan.write_text("time,gamma\n0,0\n")
    assert sim(_task("thesis_spiral"), vtab, "-o", tmp_path, "--plan", bad_plan).returncode == 2
    proc = sim(_task("thesis_spiral"), vtab, "-o", tmp_path / "fail", "--max-steps", "1")
    assert proc.returncode == 5
    assert "CV_TOO_MUCH_WORK" in proc.stderr
    assert not (tmp_path / "fail" / "sim.json").exists()


def test_sim_plot_writes_three_pngs(tables, tmp_path):
    import sys

    vtab, plan = tables.get("thesis_rrp")
    run_sim("thesis_rrp", vtab, tmp_path / "run", "--plan", plan)
    proc = subprocess.run([sys.executable, ROOT / "tools" / "plot_sim.py", tmp_path / "run", "--plan", plan,
                           "-o", tmp_path / "png"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for name in ("sim_tip.png", "sim_joints.png", "sim_error.png"):
        assert (tmp_path / "png" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
