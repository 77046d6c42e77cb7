"""tools/plot_plan.py on one real plan (thesis_spiral, auto; planned once per pytest run by
conftest.py's `planned`, and copied here so that the shared plan folder stays as planned):
every figure is written into OUTDIR/plots/ and is a real picture (a PNG of plausible size
whose pixels are not all one colour)."""

import shutil
import subprocess
import sys

import matplotlib.image as mpimg
import numpy as np

from conftest import ROOT

PLOT = ROOT / "tools" / "plot_plan.py"
FIGURES = ("path.png", "gamma.png", "joints.png", "tip.png", "torques.png", "currents.png",
           "voltages.png", "voltage_ends.png")


def test_plot_plan_writes_every_figure(planned, tmp_path):
    outdir = tmp_path / "plan"
    shutil.copytree(planned("thesis_spiral"), outdir)
    proc = subprocess.run([sys.executable, str(PLOT), str(outdir), "--task",
                           str(ROOT / "tools" / "tasks" / "thesis_spiral.json")],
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
