"""tools/plot_plan.py on real plans (thesis_spiral and thesis_rrp, auto; planned once per
pytest run by conftest.py's `planned`; the PNG test copies its plan first, so that the shared
plan folder stays as planned).

The PNGs: every figure is written into OUTDIR/plots/ and is a real picture (plausible size,
not one colour, coloured curves). The figures (plot_plan.figures, before saving): units follow
the joint (rad for revolute joints, m for scara_rrp's prismatic joint 3, never both on one
axis) and the path parameter; every time figure has the first and last 30 ms in panels of
their own; legends never cover a panel; the current figure shows the held table's dI/dt, and
its peak is the one the planner reports for the table (plan.json dI_hold_peak, computed by
the C planner, while the plot integrates the armature circuit itself); limit and tolerance
lines are where the task and the acceptance tolerance put them; the voltage figure draws the
table as steps, sample for sample the table file's values.
"""

import importlib.util
import json
import shutil
import subprocess
import sys

import matplotlib.image as mpimg
import numpy as np
import pytest

from conftest import ROOT, fail_on_call
from scara_ref.task import load_task
from scara_ref.vtab import read_vtab

PLOT = ROOT / "tools" / "plot_plan.py"
TASKS = ROOT / "tools" / "tasks"
FIGURES = ("path.png", "gamma.png", "joints.png", "tip.png", "torques.png", "currents.png",
           "voltages.png", "voltage_ends.png")
TIME_FIGURES = ("gamma.png", "joints.png", "tip.png", "torques.png", "currents.png", "voltages.png")
# The plot's held-table rate against the planner's (plan.json dI_hold_peak): both solve the
# armature circuit exactly per held period, but the back-EMF between rows differs (linear here,
# as in scara_ref.plancheck; the planner's own profile in the C), by up to 0.3 % of a small
# rate on thesis_rrp. The figure is read against the limit, so the peaks must agree to the
# plan's acceptance tolerance of that limit (0.1 % of dI_max).
END_WINDOW = 0.030


def _load_module():
    spec = importlib.util.spec_from_file_location("plot_plan", PLOT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


plot_plan = _load_module()


@pytest.fixture(scope="module")
def drawn(planned):
    """{task: (outdir, task, figures)} for the two models, each figure drawn once (nothing is
    written into the shared plan folders)."""
    out = {}
    for name in ("thesis_spiral", "thesis_rrp"):
        outdir = planned(name)
        figs = plot_plan.figures(outdir, TASKS / f"{name}.json")
        for f in figs.values():
            f.canvas.draw()
        out[name] = (outdir, load_task(TASKS / f"{name}.json"), figs)
    yield out
    for _, _, figs in out.values():
        for f in figs.values():
            plot_plan.plt.close(f)


def ylabels(fig):
    return [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]


def axes_labelled(fig, label):
    return [ax for ax in fig.axes if ax.get_ylabel() == label]


def data_lines(ax):
    return [ln for ln in ax.get_lines() if not (len(ln.get_xdata()) == 2 and list(ln.get_xdata()) == [0, 1])]


def hlines(ax):
    return sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines()
                  if len(ln.get_xdata()) == 2 and list(ln.get_xdata()) == [0, 1])


def test_plot_plan_writes_every_figure(planned, tmp_path):
    outdir = tmp_path / "plan"
    shutil.copytree(planned("thesis_spiral"), outdir)
    proc = subprocess.run([sys.executable, str(PLOT), str(outdir), "--task", str(TASKS / "thesis_spiral.json")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in FIGURES:
        png = outdir / "plots" / name
        assert png.exists(), f"{name} not written"
        assert png.stat().st_size > 20_000, f"{name} is only {png.stat().st_size} bytes"
        img = mpimg.imread(png)
        assert img.shape[0] >= 300 and img.shape[1] >= 400, (name, img.shape)
        gray = img[..., :3].mean(axis=-1)
        assert np.std(gray) > 0.02, f"{name} is nearly blank"
        # something drawn besides the white background and black text: coloured lines
        coloured = np.ptp(img[..., :3], axis=-1) > 0.3
        assert coloured.mean() > 0.002, f"{name} has no coloured curves"
    assert sorted(p.strip() for p in proc.stdout.splitlines()) == sorted(
        str(outdir / "plots" / n) for n in FIGURES)


def test_plot_plan_writes_into_a_fifo_among_its_figures(planned, tmp_path):
    """A special file among the outputs is written into, never renamed over (plot_plan writes
    its figures as one set through scara_ref.fileio)."""
    import os
    import stat
    import threading

    outdir = tmp_path / "plan"
    shutil.copytree(planned("thesis_spiral"), outdir)
    (outdir / "plots").mkdir(exist_ok=True)
    fifo = outdir / "plots" / "joints.png"
    os.mkfifo(fifo)
    got = {}
    reader = threading.Thread(target=lambda: got.update(data=fifo.read_bytes()), daemon=True)
    reader.start()
    paths = plot_plan.plot_plan(outdir, TASKS / "thesis_spiral.json")
    reader.join(timeout=120)
    assert got["data"].startswith(b"\x89PNG") and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in (outdir / "plots").iterdir()) == sorted(FIGURES) == sorted(p.name for p in paths)
    assert all((outdir / "plots" / n).read_bytes().startswith(b"\x89PNG") for n in FIGURES if n != "joints.png")


def test_plot_plan_figures_are_one_set_when_a_write_fails(drawn, tmp_path, monkeypatch):
    """A failure while the figures are swapped in leaves the old ones, and no temporaries."""
    import os

    _, _, figs = drawn["thesis_spiral"]
    for name in FIGURES:
        (tmp_path / name).write_text("old")
    fail_on_call(monkeypatch, os, "replace", 4)
    with pytest.raises(OSError):
        plot_plan.save_all({tmp_path / name: figs[name] for name in FIGURES})
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(FIGURES)
    assert all((tmp_path / name).read_text() == "old" for name in FIGURES)


def test_plot_units_follow_the_joint_kind_on_a_2r_arm(drawn):
    _, _, figs = drawn["thesis_spiral"]
    labels = ylabels(figs["joints.png"]) + ylabels(figs["torques.png"])
    assert {"q [rad]", "q̇ [rad/s]", "q̈ [rad/s²]", "q⃛ [rad/s³]"} <= set(labels)
    assert {"τ [N·m]", "τ̇ [N·m/s]"} <= set(labels)
    assert not [lab for lab in labels if "m]" in lab.replace("N·m]", "") or "(" in lab], labels
    assert "γ [rad]" in ylabels(figs["gamma.png"])  # the spiral's parameter is an angle


def test_plot_units_follow_the_joint_kind_on_scara_rrp(drawn):
    _, _, figs = drawn["thesis_rrp"]
    labels = ylabels(figs["joints.png"]) + ylabels(figs["torques.png"])
    for unit_rad, unit_m in (("q [rad]", "q [m]"), ("q̇ [rad/s]", "q̇ [m/s]"), ("q̈ [rad/s²]", "q̈ [m/s²]"),
                             ("q⃛ [rad/s³]", "q⃛ [m/s³]"), ("τ [N·m]", "τ [N]"), ("τ̇ [N·m/s]", "τ̇ [N/s]")):
        assert unit_rad in labels and unit_m in labels, (unit_rad, unit_m, labels)
    assert not [lab for lab in labels if "(" in lab], labels
    # joint 3 (green) only on the metre axes, joints 1 and 2 only on the radian ones
    green = plot_plan.JOINT_COLORS[2]
    for ax in axes_labelled(figs["joints.png"], "q [m]") + axes_labelled(figs["joints.png"], "q [rad]"):
        colours = {ln.get_color() for ln in data_lines(ax)}
        assert (green in colours) == ax.get_ylabel().endswith("[m]"), (ax.get_ylabel(), colours)
    assert "γ [m]" in ylabels(figs["gamma.png"])  # a spline's parameter is chord length


@pytest.mark.parametrize("task", ["thesis_spiral", "thesis_rrp"])
def test_plot_shows_both_end_transients_in_panels_of_their_own(drawn, task):
    _, _, figs = drawn[task]
    for name in TIME_FIGURES:
        fig = figs[name]
        titles = [ax.get_title() for ax in fig.axes]
        assert "first 30 ms" in titles and "last 30 ms" in titles, (name, titles)
        n_rows = len(fig.axes) // 3
        widths = sorted(np.diff(ax.get_xlim())[0] for ax in fig.axes)
        assert widths[2 * n_rows - 1] <= 1.1 * END_WINDOW + 1e-12, (name, widths)  # two narrow per row


@pytest.mark.parametrize("task", ["thesis_spiral", "thesis_rrp"])
def test_plot_legends_stay_off_every_panel(drawn, task):
    _, _, figs = drawn[task]
    for name, fig in figs.items():
        renderer = fig.canvas.get_renderer()
        legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
        assert legends or name == "gamma.png", f"{name} has no legend"  # gamma: one curve per panel
        for leg in legends:
            box = leg.get_window_extent(renderer)
            for ax in fig.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), f"{name}: legend over a panel"


@pytest.mark.parametrize("task", ["thesis_spiral", "thesis_rrp"])
def test_plot_shows_the_held_table_current_rate_the_planner_limits(drawn, task):
    outdir, t, figs = drawn[task]
    plan = json.loads((outdir / "plan.json").read_text())
    tol = plot_plan.acceptance_tolerance(plan)
    held_axes = axes_labelled(figs["currents.png"], "İ as played [A/s]")
    assert len(held_axes) == 1
    main = held_axes[0]
    lines = data_lines(main)
    for j in range(t.robot.n):
        held = [k for k, ln in enumerate(lines) if ln.get_color() == plot_plan.JOINT_COLORS[j]]
        assert len(held) == 1
        ys = np.abs(lines[held[0]].get_ydata())
        peak = float(np.nanmax(ys))
        assert abs(peak - plan["dI_hold_peak"][j]) <= tol * t.motors.dI_max[j], (j, peak, plan["dI_hold_peak"])
        # and it is the held curve, not the smooth one drawn after it (grey): the held rate
        # jumps by dU/L at every sample, so the two differ by far more than the tolerance
        # somewhere, even where a plan holds both peaks at the limit (their peaks then agree
        # to a few %, and comparing peaks would not tell them apart)
        smooth = lines[held[0] + 1]
        assert smooth.get_color() == "0.2"
        sx, sy = np.asarray(smooth.get_xdata(), float), np.asarray(smooth.get_ydata(), float)
        hx, hy = np.asarray(lines[held[0]].get_xdata(), float), np.asarray(lines[held[0]].get_ydata(), float)
        ok = np.isfinite(hy)
        gap = float(np.max(np.abs(hy[ok] - np.interp(hx[ok], sx, sy))))
        assert gap > 0.05 * float(np.max(np.abs(sy))), ("the held rate is the smooth one", j, gap)
    # the start panel of that row draws every dI_max at +-limit and +-limit (1 + tol)
    start = figs["currents.png"].axes[figs["currents.png"].axes.index(main) + 1]
    want = sorted(v * s * f for v in set(t.motors.dI_max) for s in (1, -1) for f in (1, 1 + tol))
    assert sorted(set(hlines(start))) == pytest.approx(want)


def test_plot_draws_the_table_as_its_held_steps(drawn):
    outdir, t, figs = drawn["thesis_spiral"]
    header, samples = read_vtab(outdir / "table.vtab")
    volts = samples * (np.array(header["lsb_uv"])[:, None] * 1e-6)
    fig = figs["voltages.png"]
    for ax in fig.axes:  # whole motion and both ends
        steps = [ln for ln in ax.get_lines() if ln.get_drawstyle() == "steps-post"]
        assert len(steps) == t.robot.n
        for j, ln in enumerate(steps):
            y = np.asarray(ln.get_ydata())
            np.testing.assert_allclose(y[: header["n_samples"]], volts[j], rtol=0, atol=1e-12)
            assert np.all(y[header["n_samples"]:] == 0.0), "0 V after the table"
    start = fig.axes[1]
    x = np.asarray([ln for ln in start.get_lines() if ln.get_drawstyle() == "steps-post"][0].get_xdata())
    a, b = start.get_xlim()
    assert np.sum((x >= a) & (x <= b)) >= 25, "the steps of the first 30 ms are resolved"
    assert sorted(set(hlines(fig.axes[0]))) == pytest.approx(
        sorted(v * s * f for v in set(t.motors.U_max) for s in (1, -1)
               for f in (1, 1 + plot_plan.acceptance_tolerance({}))))
