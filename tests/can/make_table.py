#!/usr/bin/env python3
"""make_table.py OUT.vtab [--joints 2] [--samples 15000]: the CAN test table.

Sample k of joint j is the pattern of tests/firmware/fw_sim.c (sim_make_table): a ramp that
folds over +-20000 LSB of 1 mV, 0 at both ends, every byte value and both signs exercised."""
import argparse

import numpy as np
from scara_ref import vtab


def pattern_columns(n_joints, n_samples):
    k = np.arange(n_samples, dtype=np.int64)
    cols = np.array([(k * (37 + 11 * j) + 977 * j) % 40001 - 20000 for j in range(n_joints)])
    cols[:, 0] = 0
    cols[:, -1] = 0
    return cols.astype(np.int16)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--joints", type=int, default=2)
    ap.add_argument("--samples", type=int, default=15000)
    a = ap.parse_args()
    data = vtab.encode_vtab(pattern_columns(a.joints, a.samples), 1_000_000, [1000] * a.joints)
    with open(a.out, "wb") as f:
        f.write(data)
