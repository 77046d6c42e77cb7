"""scara_mtp: the scara-mtp C planner from Python (cffi), and batches of tasks on Dask.

    import scara_mtp as sm
    p = sm.plan("tools/tasks/line.json")          # or a dict in the scara-task/1 form
    p.tf, p.max_violation_dense, p.table.shape    # figures, NumPy arrays
    p.save("out/line")                            # exactly scara-plan's files
    sm.simulate("tools/tasks/line.json", p, perturb="inertia=+10%").max_path_distance
    sm.check("tools/tasks/line.json", p)["ok"]    # the NumPy reference's re-check

Batches: scara_mtp.batch.run_batch (the `scara-batch` program); workcells:
scara_mtp.cell (the `scara-cell` program).
"""

from .api import (METHODS, Plan, Progress, Simulation, Task, TaskLike, check, library_version, load_task,
                  load_task_text, path_margins, plan, plan_control_points, plan_gap, simulate, task_json,
                  vtab_volts)
from .errors import (InfeasibleError, NotConvergedError, PathRefusedError, PlanError, ScaraError,
                     SimulationError, TaskError)

__version__ = "0.1.0"

__all__ = ["METHODS", "Plan", "Progress", "Simulation", "Task", "TaskLike", "check", "library_version", "load_task",
           "load_task_text", "path_margins", "plan", "plan_control_points", "plan_gap", "simulate", "task_json", "vtab_volts", "InfeasibleError",
           "NotConvergedError", "PathRefusedError", "PlanError", "ScaraError", "SimulationError",
           "TaskError", "__version__"]
