"""tools/plot_sim.py on real replays (scara-sim of the planned thesis_spiral and thesis_rrp
tables, planned once per pytest run by conftest.py's `planned`; the replays go to their own
folders).

The joint figure: units follow the joint kind (rad, m for scara_rrp's joint 3, never both on
one axis); the first 30 ms and the end of the table have panels of their own; the current rate
as the replayed table makes it has the peak scara-sim reports (sim.json peaks.dI, computed in
C from CVODE's states, while the plot recomputes it from sim.csv); its limit lines are the
task's. The error figure carries the verdict's tolerance line. No legend covers a panel.
"""

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import BUILD, ROOT
from scara_ref.task import load_task

TOOLS = ROOT / "tools"
# sim.csv prints I and qd with 12-15 significant digits and U exactly (whole mV); the rate
# (U - R I - Kb N qd) / L then carries a relative rounding error of about 1e-9 of its terms.
# 1e-6 of the peak is far above that and far below any difference the figure could show.
RATE_RTOL = 1e-6


def _module(name):
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # plot_sim imports plot_plan by name
    spec.loader.exec_module(mod)
    return mod


plot_plan = _module("plot_plan")
plot_sim = _module("plot_sim")


@pytest.fixture(scope="module")
def replays(planned, tmp_path_factory):
    out = {}
    for name in ("thesis_spiral", "thesis_rrp"):
        plan_dir = planned(name)
        sim_dir = tmp_path_factory.mktemp(f"sim_{name}")
        task_file = TOOLS / "tasks" / f"{name}.json"
        proc = subprocess.run([str(BUILD / "bin" / "scara-sim"), str(task_file), str(plan_dir / "table.vtab"),
                               "-o", str(sim_dir), "--plan", str(plan_dir / "trajectory.csv")],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        meta = json.loads((sim_dir / "sim.json").read_text())
        sim = plot_sim._read_csv(sim_dir / "sim.csv")
        plan = plot_sim._read_csv(plan_dir / "trajectory.csv")
        task = load_task(task_file)
        n = task.robot.n
        fig = plot_sim.fig_joints(task, meta, sim, plan, plot_plan.derived(task, plan)[1],
                                  plot_plan.acceptance_tolerance({}), n)
        fig.canvas.draw()
        out[name] = (task, meta, sim_dir, plan_dir, fig)
    yield out
    for *_, fig in out.values():
        plot_plan.plt.close(fig)


def test_sim_plot_units_follow_the_joint_kind(replays):
    labels = [ax.get_ylabel() for ax in replays["thesis_spiral"][-1].axes if ax.get_ylabel()]
    assert labels[:2] == ["q [rad]", "q̇ [rad/s]"] and not [lab for lab in labels if "[m" in lab]
    labels = [ax.get_ylabel() for ax in replays["thesis_rrp"][-1].axes if ax.get_ylabel()]
    assert labels[:4] == ["q [rad]", "q [m]", "q̇ [rad/s]", "q̇ [m/s]"], labels


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
def test_sim_plot_shows_the_replayed_current_rate_with_its_limits(replays, name):
    task, meta, *_, fig = replays[name]
    main = [ax for ax in fig.axes if ax.get_ylabel() == "İ as replayed [A/s]"][0]
    for j in range(task.robot.n):
        lines = [ln for ln in main.get_lines() if ln.get_color() == plot_plan.JOINT_COLORS[j]
                 and not list(ln.get_xdata()) == [0, 1]]
        assert len(lines) == 1
        peak = float(np.nanmax(np.abs(lines[0].get_ydata())))
        assert peak == pytest.approx(meta["peaks"]["dI"]["peak"][j], rel=RATE_RTOL)
    start = fig.axes[fig.axes.index(main) + 1]
    tol = plot_plan.acceptance_tolerance({})
    limits = sorted({float(ln.get_ydata()[0]) for ln in start.get_lines() if list(ln.get_xdata()) == [0, 1]})
    assert limits == pytest.approx(sorted(v * s * f for v in set(task.motors.dI_max) for s in (1, -1)
                                          for f in (1, 1 + tol)))


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
def test_sim_plot_has_end_panels_and_legends_off_the_panels(replays, name):
    *_, fig = replays[name]
    titles = [ax.get_title() for ax in fig.axes]
    assert "first 30 ms" in titles and "last 30 ms" in titles
    renderer = fig.canvas.get_renderer()
    assert fig.legends
    for leg in fig.legends:
        for ax in fig.axes:
            assert not leg.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))


def test_sim_plot_writes_every_figure(replays, tmp_path):
    task, meta, sim_dir, plan_dir, _ = replays["thesis_rrp"]
    proc = subprocess.run([sys.executable, str(TOOLS / "plot_sim.py"), str(sim_dir), "--plan",
                           str(plan_dir / "trajectory.csv"), "-o", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for png in ("sim_tip.png", "sim_joints.png", "sim_error.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, png
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim_error.png", "sim_joints.png", "sim_tip.png"]


def test_sim_plot_writes_into_a_fifo_and_keeps_the_old_set_when_it_fails(replays, tmp_path):
    """The three figures are one set (scara_ref.fileio): a FIFO among them is written into,
    never renamed over; a set that cannot be written whole leaves the old files."""
    import os
    import stat
    import threading

    _, _, sim_dir, plan_dir, _ = replays["thesis_rrp"]
    fifo = tmp_path / "sim_joints.png"
    os.mkfifo(fifo)
    got = {}
    reader = threading.Thread(target=lambda: got.update(data=fifo.read_bytes()), daemon=True)
    reader.start()
    proc = subprocess.run([sys.executable, str(TOOLS / "plot_sim.py"), str(sim_dir), "-o", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    reader.join(timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert got["data"][:8] == b"\x89PNG\r\n\x1a\n" and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim_error.png", "sim_joints.png", "sim_tip.png"]
    # a folder where sim_error.png should go: nothing of the set is replaced
    old = tmp_path / "old"
    old.mkdir()
    (old / "sim_tip.png").write_text("old")
    (old / "sim_joints.png").write_text("old")
    (old / "sim_error.png").mkdir()
    proc = subprocess.run([sys.executable, str(TOOLS / "plot_sim.py"), str(sim_dir), "-o", str(old)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 6 and "is a directory: nothing written" in proc.stderr and "Traceback" not in proc.stderr
    assert (old / "sim_tip.png").read_text() == "old" and (old / "sim_joints.png").read_text() == "old"
    assert sorted(p.name for p in old.iterdir()) == ["sim_error.png", "sim_joints.png", "sim_tip.png"]


@pytest.mark.parametrize("name", ["thesis_spiral", "thesis_rrp"])
def test_sim_error_plot_draws_the_verdict_tolerance(replays, name):
    task, meta, sim_dir, plan_dir, _ = replays[name]
    from scara_ref.model import Model

    sim = plot_sim._read_csv(sim_dir / "sim.csv")
    plan = plot_sim._read_csv(plan_dir / "trajectory.csv")
    fig = plot_sim.fig_error(meta, Model(task), sim, plan, task.robot.n == 2, meta["table"]["duration_s"])
    try:
        ax = fig.axes[0]
        tol = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [0, 1] and "tolerance" in ln.get_label()]
        assert len(tol) == 1 and tol[0].get_ydata()[0] == pytest.approx(meta["verdict"]["tolerance_m"] * 1e3)
        assert ax.get_ylim()[1] >= meta["verdict"]["tolerance_m"] * 1e3, "the tolerance is in view"
        assert ax.get_ylabel() == "error [mm]"
    finally:
        plot_plan.plt.close(fig)
