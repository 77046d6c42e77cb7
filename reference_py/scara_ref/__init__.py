"""Independent NumPy reference of scara-mtp's model (lib/core/model.md) and task format,
written from the spec only, to catch misreadings of it in the C implementation.

    from scara_ref import load_task, Model
"""

from .model import SINGULAR_TOL, KinematicsError, Model

_TASK_NAMES = {"Task", "TaskError", "load_task"}
__all__ = ["KinematicsError", "Model", "SINGULAR_TOL", *sorted(_TASK_NAMES)]


def __getattr__(name):
    # Imported on first use, so that `python -m scara_ref.task` does not find its own module
    # already imported by the package (runpy warns about that).
    if name in _TASK_NAMES:
        from . import task

        return getattr(task, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
