"""The reference model against the golden samples of a third, independent implementation
(tests/data/golden_thesis_spiral.json, model.md §8's thesis_spiral)."""

import json
from pathlib import Path

import numpy as np
import pytest

from scara_ref import Model, load_task

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = json.loads((ROOT / "tests" / "data" / "golden_thesis_spiral.json").read_text())
KEYS = ("r", "q", "qd", "qdd", "tau", "I", "dI", "U")
# The golden file's own statement: agreement to ~1e-9 relative.
RTOL = 1e-9
TASKS = [p for p in (ROOT / "tools" / "tasks" / "thesis_spiral.json",
                     ROOT / "tests" / "data" / "reference" / "thesis_spiral.json") if p.exists()]


@pytest.mark.parametrize("task_file", TASKS, ids=lambda p: f"{p.parent.name}/{p.name}")
@pytest.mark.parametrize("sample", GOLDEN["samples"], ids=lambda s: f"gamma={s['gamma']}")
def test_golden_sample(task_file, sample):
    """Each value to RTOL relative. A golden value of exactly 0 occurs only where every rate
    is 0 (the sample at rest), so it is an exact consequence of the model (every term is
    multiplied by a zero rate, and tanh(0) = 0): it must come out exactly 0 (either sign)."""
    out = Model(load_task(task_file)).evaluate(sample["gamma"], sample["gamma_d"],
                                               sample["gamma_dd"], sample["gamma_ddd"])
    for key in KEYS:
        expected = np.array(sample[key])
        ours = out[key][0, : len(expected)]
        tol = RTOL * np.abs(expected)  # 0 where the golden value is 0: exact
        assert np.all(np.abs(ours - expected) <= tol), f"{key}: {ours} vs {expected}"
    assert np.all(out["r"][0, 2:] == 0), "the spiral is planar"
