#!/usr/bin/env python3
"""make_table.py OUT.vtab [--joints 2] [--samples 15000]: the CAN test table."""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "can"))
import scara_canlib as lib  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("out")
ap.add_argument("--joints", type=int, default=2)
ap.add_argument("--samples", type=int, default=15000)
a = ap.parse_args()
lib.write_vtab(a.out, lib.test_columns(a.joints, a.samples))
