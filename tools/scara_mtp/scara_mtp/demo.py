"""python -m scara_mtp.demo TASK PLAN_DIR: the Python API in one line (make demo, after scara-plan wrote
PLAN_DIR): scara_mtp.plan of TASK, whether its table is byte-identical to scara-plan's, and
scara_mtp.simulate of it (closed loop through the drive cores for scara-plan's version-2 table).
Exit status 0 when the tables are identical and the simulation passes, else 1."""
import sys
from pathlib import Path

from . import api as sm


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m scara_mtp.demo TASK PLAN_DIR", file=sys.stderr)
        return 1
    task, out = argv
    p = sm.plan(task)
    same = p.files["table.vtab"] == (Path(out) / "table.vtab").read_bytes()
    s = sm.simulate(task, p)
    print(f"python ({sm.library_version()}): scara_mtp.plan({task!r}): tf = {p.tf:.4f} s, worst "
          f"{100 * p.max_violation_dense:+.3f} %, table {p.table.shape[0]} x {p.table.shape[1]} samples, "
          f"byte-identical to scara-plan's: {same}; simulate ({s.loop} loop): max path distance "
          f"{s.max_path_distance * 1e3:.4f} mm, {'PASS' if s.passed() else 'FAIL'}")
    return 0 if same and s.passed() else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
