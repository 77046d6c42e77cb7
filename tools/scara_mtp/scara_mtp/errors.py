"""Exceptions: each carries the C library's status and message."""

from __future__ import annotations

import math


class ScaraError(Exception):
    """A call into the C library failed.

    status: the scara_status_t name ("SCARA_E_INFEASIBLE"); code: its value; message: the
    C library's one-line message (what failed and where).
    """

    def __init__(self, status: str, code: int, message: str):
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message


class TaskError(ScaraError, ValueError):
    """The task reader (lib/task) refused a task: ``field`` is the JSON path of the offending
    value ("motors[1].R", "path.points[3][1]", "$" for errors of no field), ``reason`` why,
    ``file`` the file name (or "<dict>"). ``str()`` is the CLI's line "FILE: FIELD: reason"."""

    def __init__(self, status: str, code: int, message: str, *, file: str, field: str, reason: str):
        super().__init__(status, code, message)
        self.file = file
        self.field = field
        self.reason = reason


class PlanError(ScaraError):
    """The planner found no plan. ``fail_gamma``: where on the path it failed (NaN if nowhere
    in particular)."""

    def __init__(self, status: str, code: int, message: str, *, fail_gamma: float = math.nan):
        super().__init__(status, code, message)
        self.fail_gamma = fail_gamma


class PathRefusedError(PlanError):
    """The path is unreachable, near-singular or unusable (SCARA_E_UNREACHABLE,
    SCARA_E_SINGULAR, SCARA_E_PATH); the CLI's exit code 3."""


class InfeasibleError(PlanError):
    """No motion meets the limits (SCARA_E_INFEASIBLE); the CLI's exit code 4."""


class NotConvergedError(PlanError):
    """No plan passed the check (SCARA_E_NOT_CONVERGED); the CLI's exit code 5."""


class SimulationError(ScaraError):
    """The plant simulation failed: ``failed_call`` (the SUNDIALS call), ``cvode_flag`` and
    ``cvode_flag_name`` (e.g. "CV_TOO_MUCH_WORK"), ``fail_time`` (s)."""

    def __init__(self, status: str, code: int, message: str, *, failed_call: str = "",
                 cvode_flag: int = 0, cvode_flag_name: str = "", fail_time: float = math.nan):
        super().__init__(status, code, message)
        self.failed_call = failed_call
        self.cvode_flag = cvode_flag
        self.cvode_flag_name = cvode_flag_name
        self.fail_time = fail_time
