"""Constraint-sample evaluations per second: the C kernel against the NumPy reference, in one run.

Both evaluate every constrained quantity (U, I, dI, q, qd, qdd, qddd, tip) at the same kind of
random samples on thesis_spiral; the C kernel also with its four partial derivatives. Wall
times are best of 5 on this (shared, noisy) machine; the ratio is what to read.
"""

import pathlib
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "reference_py"))
from scara_ref.model import Model  # noqa: E402
from scara_ref.task import load_task  # noqa: E402

TASK = ROOT / "tools" / "tasks" / "thesis_spiral.json"
N = 200_000


def numpy_rate():
    model = Model(load_task(TASK))
    rng = np.random.default_rng(42)
    x = [rng.uniform(0, model.task.path.gamma_f, N), rng.uniform(0, 1.5, N), rng.uniform(-5, 5, N),
         rng.uniform(-50, 50, N)]
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        model.evaluate(*x)
        best = min(best, time.perf_counter() - t0)
    return N / best


def main():
    out = subprocess.run([str(ROOT / "build" / "bench" / "scara-bench-eval"), str(TASK), str(N)],
                         capture_output=True, text=True, check=True).stdout
    rates = {line.split()[0]: float(line.split()[2]) for line in out.splitlines()}
    py = numpy_rate()
    print(f"constraint samples per second on thesis_spiral ({N} samples, best of 5, one core):")
    for name, rate in rates.items():
        print(f"  {name:28s} {rate / 1e6:8.3f} M/s   {rate / py:6.1f} x NumPy")
    print(f"  {'numpy_reference_values':28s} {py / 1e6:8.3f} M/s")


if __name__ == "__main__":
    main()
