"""The planner, the plant simulation and the independent re-check, from Python.

Every call goes through the C library (libscara: lib/task, lib/plan, lib/sim) by cffi; the GIL
is released while C runs (cffi releases it around every call of the extension), so plans in
threads run in parallel. Errors are exceptions carrying the C status and message
(scara_mtp.errors).
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple, Union

import numpy as np

from . import files as _files
from ._native import cstr, ffi, lib, status_name
from .errors import (InfeasibleError, NotConvergedError, PathRefusedError, PlanError, ScaraError,
                     SimulationError, TaskError)

TaskLike = Union[str, "os.PathLike[str]", Mapping[str, Any], "Task"]
"""A task: a scara-task/1 file's path, the same content as a dict, or a loaded Task."""

METHODS = {"auto": lib.SCARA_METHOD_AUTO, "thesis": lib.SCARA_METHOD_THESIS}
LIMIT_NAMES = tuple(ffi.string(lib.scara_limit_str(k)).decode() for k in range(lib.SCARA_LIM_COUNT))
GRID_RANGE = (10, 200000)  # as scara-plan --grid
MATCH_EPS = 1e-9  # s: a plan row and a simulation output point at the same time (as scara-sim)


def library_version() -> str:
    """The C library this process runs: "0.1.0+3f5c0e2a9b7d41c6", its release and its build
    identity (scara_version_str, lib/core/scara_version.h: a hash of lib/'s sources, the
    compiler, the flags and the external libraries' versions)."""
    return ffi.string(lib.scara_version_str()).decode()


def _jsonable(obj: Any) -> Any:
    """json.dumps fallback: NumPy scalars and arrays, as notebooks produce them."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def task_json(task: Mapping[str, Any]) -> bytes:
    """The JSON text of a task dict, as plan(), scara-batch and scara-cell write it (indented,
    one final newline), so that a task has one text, and one batch hash, however it came."""
    return (json.dumps(task, indent=1, default=_jsonable) + "\n").encode()


class Task:
    """A task read and validated by the C task reader (lib/task, scara_task_load_file or
    scara_task_parse): exactly what scara-plan reads. Immutable from Python."""

    def __init__(self, c: Any, source: str, path: Path | None, text: bytes | None):
        self._c = c
        self.source = source
        """The file name, or "<dict>"."""
        self.path = path
        """The file, when the task was read from one."""
        self._text = text

    @property
    def name(self) -> str:
        return cstr(self._c.name)

    @property
    def n_joints(self) -> int:
        return int(self._c.problem.robot.n_joints)

    @property
    def model(self) -> str:
        """"scara2r" or "scara_rrp"."""
        return "scara_rrp" if self._c.problem.robot.model == lib.SCARA_MODEL_RRP else "scara2r"

    @property
    def gamma_f(self) -> float:
        return float(self._c.problem.path.gamma_f)

    @property
    def method(self) -> str:
        """The planner section's method."""
        return "thesis" if self._c.problem.settings.method == lib.SCARA_METHOD_THESIS else "auto"

    @property
    def text(self) -> bytes:
        """The JSON text the task was read from."""
        if self._text is None:
            assert self.path is not None
            self._text = self.path.read_bytes()
        return self._text

    def _copy(self) -> Any:
        c = ffi.new("scara_task_t *")
        c[0] = self._c[0]
        return c

    def __repr__(self) -> str:
        return f"Task({self.name!r}, {self.model}, source={self.source!r})"


def _task_error(st: int, err: Any, file: str | None) -> TaskError:
    buf = ffi.new("char[]", 512)
    lib.scara_task_error_format(err, file.encode() if file is not None else ffi.NULL, buf, len(buf))
    return TaskError(status_name(st), st, ffi.string(buf).decode("utf-8", "replace"),
                     file=file if file is not None else "<dict>", field=cstr(err.field),
                     reason=cstr(err.reason))


def load_task(task: TaskLike) -> Task:
    """Read and validate a task: a path (scara_task_load_file, as the CLIs) or a dict in the
    scara-task/1 form (serialised to JSON and read by scara_task_parse, the same reader).
    Raises TaskError with the field path and reason."""
    if isinstance(task, Task):
        return task
    if isinstance(task, Mapping):
        return load_task_text(task_json(task))
    if isinstance(task, (str, os.PathLike)):
        c = ffi.new("scara_task_t *")
        err = ffi.new("scara_task_error_t *")
        path = os.fspath(task)
        st = lib.scara_task_load_file(os.fsencode(path), c, err)
        if st != lib.SCARA_OK:
            raise _task_error(st, err, path)
        return Task(c, path, Path(path), None)
    raise TypeError(f"a task is a path, a dict or a Task, not {type(task).__name__}")


def load_task_text(text: bytes | str, source: str | None = None) -> Task:
    """Read a task from its JSON text (scara_task_parse, the reader of task files); source
    names the file in the error message (None: "FIELD: reason"). Raises TaskError."""
    data = text.encode() if isinstance(text, str) else bytes(text)
    c = ffi.new("scara_task_t *")
    err = ffi.new("scara_task_error_t *")
    st = lib.scara_task_parse(data, len(data), c, err)
    if st != lib.SCARA_OK:
        raise _task_error(st, err, source)
    return Task(c, source if source is not None else "<dict>", None, data)


class Progress(NamedTuple):
    """The planner's progress report (scara_plan_progress_t)."""
    iteration: int
    round: int
    tf: float
    worst_violation: float


class _ProgressHolder:
    def __init__(self, callback: Callable[[Progress], Any]):
        self.callback = callback
        self.error: BaseException | None = None


@ffi.def_extern()
def _scara_py_progress(ctx: Any, p: Any) -> None:
    holder = ffi.from_handle(ctx)
    if holder.error is not None:
        return
    try:
        holder.callback(Progress(int(p.iteration), int(p.round), float(p.tf), float(p.worst_violation)))
    except BaseException as exc:  # noqa: BLE001 - kept and raised after the solve returns
        holder.error = exc


_PLAN_ERRORS = {
    lib.SCARA_E_UNREACHABLE: PathRefusedError, lib.SCARA_E_SINGULAR: PathRefusedError,
    lib.SCARA_E_PATH: PathRefusedError, lib.SCARA_E_INFEASIBLE: InfeasibleError,
    lib.SCARA_E_NOT_CONVERGED: NotConvergedError,
}

_SETTINGS = ("table_dt", "degree", "min_power", "tf_init", "u_headroom", "i_headroom", "table_version",
             "loop_bandwidth_hz", "loop_phase_margin_deg",
             "dense_factor", "tolerance", "max_eval", "max_rounds", "adapt_rounds")


def _apply_settings(s: Any, method: str | None, grid: int | None, control_points: int | None,
                    extra: Mapping[str, Any]) -> None:
    if method is not None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
        s.method = METHODS[method]
    if grid is not None:
        if not (isinstance(grid, int) and GRID_RANGE[0] <= grid <= GRID_RANGE[1]):
            raise ValueError(f"grid must be an integer in {GRID_RANGE[0]}..{GRID_RANGE[1]}, not {grid!r}")
        s.grid = grid
    if control_points is not None:
        if not (isinstance(control_points, int) and 10 <= control_points <= lib.SCARA_PLAN_MAX_COEF):
            raise ValueError(f"control_points must be an integer in 10..{lib.SCARA_PLAN_MAX_COEF}")
        s.control_points = control_points
        s.control_points_fixed = 1  # exactly this many (scara_plan_settings_t; else the automatic count)
    for key, value in extra.items():
        if key not in _SETTINGS:
            raise TypeError(f"plan() got an unexpected keyword argument {key!r}")
        if value is not None:
            setattr(s, key, value)


def plan(task: TaskLike, method: str | None = None, *, grid: int | None = None,
         control_points: int | None = None, progress: Callable[[Progress], Any] | None = None,
         **settings: Any) -> "Plan":
    """Plan the minimum-time motion along the task's path and render its files, in one C call
    (scara_plan_solve_render: scara_plan_solve then scara_plan_render, the table sampled once).

    method ("auto" or "thesis"), grid and control_points override the task as scara-plan's
    --method, --grid and --control-points do (same ranges); further keywords set the
    scara_plan_settings_t field of that name: table_dt, degree, min_power, tf_init,
    u_headroom, i_headroom, table_version, loop_bandwidth_hz, loop_phase_margin_deg,
    dense_factor, tolerance, max_eval, max_rounds, adapt_rounds.
    progress(Progress) is called on this thread during the solve (it takes the GIL each
    time; without it the solve runs entirely without the GIL); an exception it raises is
    raised after the solve.

    Raises TaskError (invalid task), PathRefusedError, InfeasibleError, NotConvergedError
    (each a PlanError with the planner's message and fail_gamma), ScaraError (other
    statuses, rendering), ValueError / TypeError (bad arguments).
    """
    t = load_task(task)
    c = t._copy()
    s = c.problem.settings
    _apply_settings(s, method, grid, control_points, settings)
    holder = None
    if progress is not None:
        holder = _ProgressHolder(progress)
        handle = ffi.new_handle(holder)
        s.progress = lib._scara_py_progress
        s.progress_ctx = handle
    res = ffi.new("scara_plan_result_t *")
    fs = ffi.new("scara_plan_files_t *")
    t0 = time.monotonic()
    st = lib.scara_plan_solve_render(c.name, ffi.addressof(c, "problem"), res, fs)
    t1 = time.monotonic()
    s.progress = ffi.NULL
    s.progress_ctx = ffi.NULL
    if holder is not None and holder.error is not None:
        lib.scara_plan_files_free(fs)
        raise holder.error
    if res.status != lib.SCARA_OK:
        lib.scara_plan_files_free(fs)
        cls = _PLAN_ERRORS.get(st, PlanError)
        raise cls(status_name(st), st, cstr(res.message), fail_gamma=float(res.fail_gamma))
    try:
        if st != lib.SCARA_OK:
            raise ScaraError(status_name(st), st, cstr(fs.message))
        data = {ffi.string(fs.file[i].name).decode(): ffi.unpack(fs.file[i].data, fs.file[i].len)
                for i in range(lib.SCARA_PLAN_N_FILES)}
        warnings = [cstr(fs.warnings[w]) for w in range(fs.n_warnings)]
        qerr = np.array([fs.quantisation_error[j] for j in range(c.problem.robot.n_joints)])
        loop_fields = ("j", "bandwidth_hz", "kp", "ki", "kd", "tau_d", "phase_margin_deg", "gain_margin_db",
                       "u_sat", "u_hold", "safe_hold", "q_lsb", "q_quantisation")
        loop = ([{k: getattr(fs.loop[j], k) for k in loop_fields} for j in range(c.problem.robot.n_joints)]
                if fs.table_version == 2 else [])
        table_version = int(fs.table_version)
    finally:
        lib.scara_plan_files_free(fs)
    p = Plan(Task(c, t.source, t.path, t._text), res, data, warnings, qerr, (t0, t1))
    p.table_version = table_version
    p.loop = loop
    return p


class Plan:
    """A finished plan: the planner's figures, its files (as scara-plan writes them) and the
    trajectory and table as NumPy arrays.

    Attributes (SI units): tf, tf_start, method, status ("ok"), iterations, rounds, wall_s
    (the planner's own), grid and dense_grid (intervals of the optimisation and the check
    grid), dense_dt_max (the check grid's largest spacing in t, s), max_violation_grid / max_violation_dense / max_violation_hold (|value| / limit - 1,
    worst over the grid, the check grid and the held table; -inf when nothing is limited),
    worst (limit, joint from 1, t), peaks and limits (limit name -> per-joint array, as in
    plan.json), excess (limit name -> per-joint worst |value| / limit - 1 on the check grid,
    -inf when not enforced), solves (NLopt's record of every SLSQP run: nlopt_result,
    evaluations, round, grid, constraints, tf), newton_steps (the log-barrier solve's Newton
    steps where joint speeds are the only limits and it replaces SLSQP; 0 otherwise),
    refine_steps, tf_refine_in, tf_refine_out (the refine after SLSQP, lib/plan/plan_refine.c:
    its Newton steps, t_f on the optimisation grid before and after it; 0 where it did not run),
    warm_from, warm_tf_from, warm_kept (the warm start at finer knots, lib/plan/plan_warm.c:
    the coefficients it started from, that plan's t_f on the task's grid, whether the finer
    plan replaced it; 0, 0.0, False where it did not run),
    peak_di_hold, spans (binding limits: t0 and t1 their first and last binding point),
    warnings, quantisation_error (V per joint), table_version (1 or 2), loop (version 2: per
    joint the drive loop the render designed: j, bandwidth_hz, kp, ki, kd, tau_d,
    phase_margin_deg, gain_margin_db, u_sat, u_hold, safe_hold, q_lsb, q_quantisation), files
    (name -> bytes), solve_interval (time.monotonic() at entry to and return
    from scara_plan_solve_render, the C call that solves and renders), solve_cpu (s: the CPU time of the calling thread in
    scara_plan_solve, the result's cpu_s, plan.json "cpu_s"; with a progress callback it
    includes the callback's).
    """

    def __init__(self, task: Task, res: Any, data: dict[str, bytes], warnings: list[str],
                 quantisation_error: np.ndarray, solve_interval: tuple[float, float]):
        n = task.n_joints
        self.task = task
        self.files = data
        self.status = "ok"
        self.method = task.method
        self.tf = float(res.profile.tf)
        self.tf_start = float(res.tf_start)
        self.iterations = int(res.iterations)
        self.rounds = int(res.rounds)
        self.wall_s = float(res.wall_s)
        self.grid = int(res.grid)
        self.dense_grid = int(res.dense_grid)
        self.dense_dt_max = float(res.dense_dt_max)
        self.max_violation_grid = float(res.max_violation_grid)
        self.max_violation_dense = float(res.max_violation_dense)
        self.max_violation_hold = float(res.max_violation_hold)
        self.peak_di_hold = np.array([res.peak_di_hold[j] for j in range(n)])
        self.worst = {"limit": LIMIT_NAMES[res.worst_limit], "joint": int(res.worst_joint) + 1,
                      "t": float(res.worst_t)}
        self.peaks = {LIMIT_NAMES[k]: np.array([res.peak[k][j] for j in range(n)])
                      for k in range(lib.SCARA_LIM_COUNT)}
        self.limits = {LIMIT_NAMES[k]: np.array([res.limit[k][j] for j in range(n)])
                       for k in range(lib.SCARA_LIM_COUNT)}
        self.excess = {LIMIT_NAMES[k]: np.array([res.excess[k][j] for j in range(n)])
                       for k in range(lib.SCARA_LIM_COUNT)}
        self.solves = [{"nlopt_result": int(r.nlopt_result), "evaluations": int(r.evaluations),
                        "round": int(r.round), "grid": int(r.grid), "constraints": int(r.constraints),
                        "tf": float(r.tf)}
                       for r in (res.solves[i] for i in range(min(res.n_solves, lib.SCARA_PLAN_MAX_SOLVES)))]
        self.newton_steps = int(res.newton_steps)
        self.refine_steps = int(res.refine_steps)
        self.tf_refine_in = float(res.tf_refine_in)
        self.tf_refine_out = float(res.tf_refine_out)
        self.warm_from = int(res.warm_from)
        self.warm_tf_from = float(res.warm_tf_from)
        self.warm_kept = bool(res.warm_kept)
        self.spans = [{"limit": LIMIT_NAMES[sp.limit], "joint": int(sp.joint) + 1,
                       "t0": float(sp.t0), "t1": float(sp.t1)}
                      for sp in (res.spans[i] for i in range(res.n_spans))]
        self.warnings = warnings
        self.quantisation_error = quantisation_error
        self.solve_interval = solve_interval
        self.solve_cpu = float(res.cpu_s)

    @cached_property
    def table_period(self) -> float:
        """The table's sample period, s."""
        return _vtab_header(self.files["table.vtab"]).period_ns * 1e-9

    @cached_property
    def table(self) -> np.ndarray:
        """The voltage table as the drive plays it: volts[joint, sample] (n_joints x n_samples;
        sample k held during [k T, (k + 1) T)), decoded from table.vtab."""
        return vtab_volts(self.files["table.vtab"])[0]

    @cached_property
    def trajectory(self) -> np.ndarray:
        """trajectory.csv as a structured array: fields t, gamma, gamma_d, gamma_dd,
        gamma_ddd, q1.., qd1.., qdd1.., U1.., I1.. (one row per table period, t = 0 .. N T)."""
        return _csv_array(self.files["trajectory.csv"])

    def save(self, outdir: str | os.PathLike[str]) -> Path:
        """Write plan.json, table.vtab, table.csv and trajectory.csv into outdir, the same bytes
        scara-plan writes (both render with scara_plan_render). The four are replaced as one
        set (scara_mtp.files): afterwards outdir holds all four new files or, on failure, what
        it held before; its other entries are kept. Returns the directory."""
        return _files.write_file_set(outdir, self.files, keep_others=True)

    def summary(self) -> str:
        """One line, as scara-plan prints it."""
        return (f"{self.task.name}: {self.method}: tf = {self.tf:.4f} s (start {self.tf_start:.4f} s), "
                f"{self.iterations} iterations, {self.wall_s:.3f} s; check grid {self.dense_grid}: "
                f"worst {100 * self.max_violation_dense:+.3f} %; table {self.task.n_joints} x "
                f"{self.table.shape[1]} samples at {self.table_period:.4g} s")

    def __repr__(self) -> str:
        return f"<Plan {self.task.name} {self.method} tf={self.tf:.6g} s>"


def _csv_array(text: bytes) -> np.ndarray:
    header = text[: text.index(b"\n")].decode().split(",")
    data = np.loadtxt(io.BytesIO(text), delimiter=",", skiprows=1, ndmin=2)
    return np.ascontiguousarray(data).view(np.dtype([(h, "f8") for h in header]))[:, 0]


def _vtab_header(data: bytes) -> Any:
    hdr = ffi.new("scara_vtab_header_t *")
    st = lib.scara_vtab_check(ffi.from_buffer("uint8_t[]", data), len(data), hdr)
    if st != lib.SCARA_OK:
        raise ScaraError(status_name(st), st, f"not a valid voltage table: {ffi.string(lib.scara_status_str(st)).decode()}")
    return hdr


def vtab_volts(data: bytes) -> tuple[np.ndarray, float]:
    """A .vtab file's content (checked by scara_vtab_check) as (volts[joint, sample], period
    in s). Raises ScaraError for a table the reader refuses."""
    hdr = _vtab_header(data)
    volts = np.empty((hdr.n_joints, hdr.n_samples))
    lib.scara_py_vtab_volts(ffi.from_buffer("uint8_t[]", data), hdr, ffi.from_buffer("double[]", volts))
    return volts, hdr.period_ns * 1e-9


def path_margins(task: TaskLike, n_scan: int | None = None) -> dict[str, Any]:
    """The planner's own look at the task before it optimises (scara_plan_path_analyse on
    n_scan + 1 points, default SCARA_PLAN_PATH_SCAN = the planner's scan, then
    scara_plan_static_check): ok (the path is followable), status, fail_gamma and message
    (where and why it is refused), min_abs_sin_q2 (distance from the singularity; the planner
    refuses < 0.05), min_reach / max_reach (planar distance of the tip from the base, m),
    q_min / q_max (joint ranges over the path), t_velocity (the shortest time the velocity
    limits allow, s), and static (whether the path stays within the joint ranges and holding
    and breakaway fit the current and voltage limits: ok, message, hold_current,
    breakaway_current in A)."""
    t = load_task(task)
    pr = ffi.addressof(t._c, "problem")
    n = t.n_joints
    jp = ffi.new("scara_jpath_t *")
    info = ffi.new("scara_plan_path_info_t *")
    st = lib.scara_plan_path_analyse(pr, n_scan or lib.SCARA_PLAN_PATH_SCAN, jp, info)
    ok = st == lib.SCARA_OK
    out: dict[str, Any] = {"ok": ok, "status": status_name(st), "fail_gamma": float(info.fail_gamma),
                           "message": cstr(info.message)}
    if not ok:
        return out
    stat_ = ffi.new("scara_plan_static_t *")
    sst = lib.scara_plan_static_check(pr, jp, info, stat_)
    out.update({"min_abs_sin_q2": float(info.min_abs_sin_q2), "min_reach": float(info.min_reach),
                "max_reach": float(info.max_reach), "q_min": [info.q_min[j] for j in range(n)],
                "q_max": [info.q_max[j] for j in range(n)], "t_velocity": float(info.t_velocity),
                "static": {"ok": sst == lib.SCARA_OK, "message": cstr(stat_.message),
                           "hold_current": [stat_.hold_current[j] for j in range(n)],
                           "breakaway_current": [stat_.breakaway_current[j] for j in range(n)]}})
    return out


def _control_points(c: Any) -> tuple[int, float]:
    k, loss = ffi.new("unsigned *"), ffi.new("double *")
    st = lib.scara_plan_control_points(ffi.addressof(c, "problem"), k, loss)
    if st != lib.SCARA_OK:
        cls = _PLAN_ERRORS.get(st, PlanError)
        raise cls(status_name(st), st, f"the number of coefficients: {status_name(st)}")
    return int(k[0]), float(loss[0])


def plan_control_points(task: TaskLike, *, control_points: int | None = None, **settings: Any) -> dict[str, Any]:
    """The number of coefficients plan() uses for the task (scara_plan_control_points): "k", and
    "loss", the share of the interior's time the knots of control_points (default 60)
    coefficients are predicted to lose (NaN where nothing bounds the acceleration, or for the
    thesis method). Raises as plan() does."""
    t = load_task(task)
    c = t._copy()
    _apply_settings(c.problem.settings, settings.pop("method", None), settings.pop("grid", None), control_points,
                    settings)
    k, loss = _control_points(c)
    return {"k": k, "loss": loss}


def plan_gap(task: TaskLike, *, control_points: int | None = None, **settings: Any) -> dict[str, Any]:
    """How far a plan (auto method) is from its own K -> infinity extrapolation
    (scara_plan_gap: plans with K, 4/3 K and 5/3 K coefficients, t_f(K) = tf_inf + C K^-p;
    K = control_points, or the count plan() would choose: scara_plan_control_points):
    k, tf, wall_s per level, tf_fit, p, c, monotone (the model fits), infimum (joint speeds and
    ranges alone: tf_inf is then the closed-form infimum, int max_j |q_j'| / qd_max_j dgamma;
    otherwise tf_inf = tf_fit) and gap = tf[0] / tf_inf - 1. Costs three plans. Raises as plan()
    does."""
    t = load_task(task)
    c = t._copy()
    s = c.problem.settings
    _apply_settings(s, None, settings.pop("grid", None), control_points, settings)
    g = ffi.new("scara_plan_gap_t *")
    st = lib.scara_plan_gap(ffi.addressof(c, "problem"), g)
    if st != lib.SCARA_OK:
        cls = _PLAN_ERRORS.get(st, PlanError)
        raise cls(status_name(st), st, cstr(g.message))
    levels = range(lib.SCARA_PLAN_GAP_LEVELS)
    return {"k": [int(g.k[i]) for i in levels], "tf": [float(g.tf[i]) for i in levels],
            "wall_s": [float(g.wall_s[i]) for i in levels], "monotone": bool(g.monotone),
            "tf_fit": float(g.tf_fit), "infimum": bool(g.infimum),
            "tf_inf": float(g.tf_inf), "p": float(g.p), "c": float(g.c), "gap": float(g.gap)}


# ---- simulation ------------------------------------------------------------------------------

def _point_dtype() -> np.dtype:
    fields: list[tuple[str, str, tuple[int, ...]]] = [("t", "f8", ()), ("phase", "i4", ()), ("boundary", "i4", ())]
    fields += [(n, "f8", (3,)) for n in ("q", "qd", "qdd", "i", "di", "di_left", "u", "u_left", "i2_int")]
    fields += [(n, "f8", ()) for n in ("e_in", "e_copper", "e_friction", "e_contact", "e_kin", "e_pot", "e_ind")]
    return np.dtype({"names": [f[0] for f in fields],
                     "formats": [np.dtype((f[1], f[2])) for f in fields],
                     "offsets": [ffi.offsetof("scara_sim_point_t", f[0]) for f in fields],
                     "itemsize": ffi.sizeof("scara_sim_point_t")})


POINT_DTYPE = _point_dtype()
_PERTURB_KEYS = {"inertia": "inertia", "friction": "friction", "contact": "contact", "r": "r",
                 "l": "l", "kt": "kt", "kb": "kb", "km": "km"}
TableLike = Union["Plan", str, "os.PathLike[str]", bytes, tuple]


def _perturb(spec: str | Mapping[str, float] | None) -> Any:
    p = ffi.new("scara_sim_perturb_t *")
    if spec is None or spec == "":
        return p
    if isinstance(spec, str):
        text = ffi.string(lib.scara_py_perturb_combined()) if spec == "combined" else spec.encode()
        err = ffi.new("char[]", 256)
        st = lib.scara_sim_perturb_parse(text, p, err, len(err))
        if st != lib.SCARA_OK:
            raise ValueError(f"perturb: {ffi.string(err).decode()}")
        return p
    for key, value in spec.items():
        field = _PERTURB_KEYS.get(key.lower())
        if field is None:
            raise ValueError(f"perturb: unknown key {key!r} (inertia friction contact R L Kt Kb Km)")
        if not math.isfinite(value) or value <= -1:
            raise ValueError(f"perturb: {key} = {value!r}: a relative change > -1 (0.1 = +10 %)")
        setattr(p, field, float(value))
    return p


PEAK_NAMES = ("U", "I", "dI", "qd", "I_rms")
"""The peaks of Simulation.peaks, as sim.json's: over [0, t_f], against the task's u_max,
i_max, di_max, qd_max, i_rms_max."""


@dataclass(frozen=True, eq=False)
class Simulation:
    """The table replayed on the plant (lib/sim, CVODE), open loop or in closed loop through
    the drive cores (tools/cosim), with scara-sim's figures (sim.json).

    loop: "open" or "closed"; table_version (1, 2; None for a (volts, period) table);
    encoder_cpr (closed loop: counts per motor turn, else None).
    Time series (one entry per output point; joint arrays n_points x n_joints; closed loop:
    one point per drive tick): t, phase (0 during the table, 1 after it: the settle phase
    open loop, the drives' hold closed loop), q, qd, qdd, i, di, u (right limits at t), tip
    (x, y, z; z = 0 for scara2r), dist (distance of the tip from the path curve), energy
    (name -> array, J: e_in, e_copper, e_friction, e_contact, e_kin, e_pot, e_ind),
    loop_error (closed loop: each drive's position error q_ref - q computed at that tick,
    rad or m; None open loop).
    Figures (m, s, V, A): max_path_distance (during the table) at t_max_distance, path_rms
    (RMS over time of the distance during the table), distance_at_tf; error_at_tf and
    error_after_settle (tip against the path's end), final_error (the larger);
    tracking_error and tracking_rms (time-aligned tip error against the plan's rows; None
    without a plan); peaks (PEAK_NAMES -> {"peak", "limit", "ratio", "over_by"} per-joint
    arrays, "within": no ratio beyond 1 + the planner's tolerance; U and dI count both one-sided
    limits at every boundary), peaks_within (all of them), q_min / q_max (joint ranges during
    the table); after the table (settle or hold): hold_duration, hold_error (largest tip
    distance from the path's end), hold_joint_error, hold_u_peak, hold_i_peak (per joint);
    closed loop: saturated_s (per joint: time the drive's output was clipped at the table's
    u_sat), drives (per joint: saturated_s, error_peak, state, fault, emcy, done_crc_ok) and
    drives_ok (every drive sent DONE with its CRC and holds), None open loop;
    energy_residual (J, at the end; scara_sim_energy_residual), stats (CVODE's counters and
    wall time).
    """

    task: Task
    loop: str
    table_version: int | None
    encoder_cpr: int | None
    t: np.ndarray
    phase: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    i: np.ndarray
    di: np.ndarray
    u: np.ndarray
    tip: np.ndarray
    dist: np.ndarray
    energy: dict[str, np.ndarray]
    loop_error: np.ndarray | None
    table_duration: float
    max_path_distance: float
    t_max_distance: float
    path_rms: float
    distance_at_tf: float
    error_at_tf: float
    error_after_settle: float
    final_error: float
    tracking_error: float | None
    tracking_rms: float | None
    peaks: dict[str, dict[str, Any]]
    peaks_within: bool
    q_min: np.ndarray
    q_max: np.ndarray
    hold_duration: float
    hold_error: float
    hold_joint_error: np.ndarray
    hold_u_peak: np.ndarray
    hold_i_peak: np.ndarray
    saturated_s: np.ndarray | None
    drives: list[dict[str, Any]] | None
    drives_ok: bool | None
    energy_residual: float
    stats: dict[str, float]

    def passed(self, tol_mm: float = 0.1) -> bool:
        """scara-sim's verdict: every distance within tol_mm (the path, the end, the plan when
        there is one, and closed loop the hold), and closed loop no drive faulted."""
        tol = tol_mm * 1e-3
        ok = self.max_path_distance <= tol and self.final_error <= tol
        ok = ok and (self.tracking_error is None or self.tracking_error <= tol)
        if self.loop == "closed":
            ok = ok and self.hold_error <= tol and bool(self.drives_ok)
        return bool(ok)

    def __repr__(self) -> str:
        return (f"<Simulation {self.loop} loop, {len(self.t)} points, max distance "
                f"{self.max_path_distance * 1e3:.4f} mm, final error {self.final_error * 1e3:.4f} mm>")


class _Table(NamedTuple):
    volts: np.ndarray
    period: float
    plan: "Plan | None"
    data: bytes | None  # the .vtab bytes (None for volts given as an array)
    version: int | None


def _table_of(table: TableLike) -> _Table:
    if isinstance(table, Plan):
        data = table.files["table.vtab"]
        return _Table(table.table, table.table_period, table, data, int(_vtab_header(data).version))
    if isinstance(table, (bytes, bytearray, memoryview, str, os.PathLike)):
        data = bytes(table) if not isinstance(table, (str, os.PathLike)) else Path(table).read_bytes()
        v, period = vtab_volts(data)
        return _Table(v, period, None, data, int(_vtab_header(data).version))
    if isinstance(table, tuple) and len(table) == 2:
        volts = np.array(table[0], dtype=float, ndmin=2)
        period = float(table[1])
        if not (period > 0 and math.isfinite(period)) or volts.shape[1] < 1:
            raise ValueError("a table (volts, period) needs period > 0 and at least one sample")
        return _Table(volts, period, None, None, None)
    raise TypeError("a table is a Plan, a .vtab path or its bytes, or (volts[joint, sample], period)")


SETTLE_ROWS_MAX = 5000  # open loop: output points of the settle phase at most (as scara-sim)
CPR_RANGE = (1, 2147483647)  # as scara-sim --encoder-cpr


def simulate(task: TaskLike, table: TableLike, *, perturb: str | Mapping[str, float] | None = None,
             plan: Plan | None = None, open_loop: bool = False, encoder_cpr: int = 16384,
             hold: str = "zoh", settle_time: float = 0.5, settle_voltage: str = "auto",
             rtol: float | None = None, max_steps: int | None = None, out_dt: float | None = None) -> Simulation:
    """Play a voltage table on the task's plant from rest at the path's start, as scara-sim does
    (the same C code: the same figures, to the last digit scara-sim prints).

    A version-2 table (scara-plan's default) plays in closed loop: every joint's drive core
    (firmware/core, the drives' code; tools/cosim) runs once a period against the plant,
    which is integrated one tick at a time: it reads the encoder (encoder_cpr counts per motor
    turn, quantised), applies sat(U_ff + the feedback computed at the previous tick) and
    after the table holds the last reference for settle_time (the hold). open_loop=True plays
    its feed-forward alone (scara-sim --open-loop). A version-1 table, or volts given as an
    array, plays open loop: hold="zoh" as the drive (hold="linear": between interval
    midpoints), then settle_time at 0 V (settle_voltage "auto": 0 V, but the last sample held
    on scara_rrp's gravity joint 3; "zero"; "last"). The arm starts at the IK of r(0) with the
    currents that hold it there.

    table: a Plan (its table.vtab), a .vtab path or its bytes, or (volts, period) (open loop).
    perturb: model errors, scara-sim's spec ("inertia=+10%,R=+5%", or "combined": every error
    of the robustness figures at once) or a dict of relative changes ({"inertia": 0.1}); keys
    inertia friction contact R L Kt Kb Km.
    plan: the plan to compare with in time (default: table, when it is a Plan).
    rtol scales CVODE's absolute tolerances with it (scara-sim --rtol); max_steps per segment;
    out_dt (open loop): output spacing (None: scara-sim's, the table period but at most 5000
    points of settling).
    The GIL is released for the whole run (the observer that collects the points is C).
    Raises TaskError, PathRefusedError (path start or end not reachable), SimulationError
    (CVODE failed, or the drives refused the table: the message says why), ValueError (bad
    table or options: hold and settle_voltage are open-loop options).
    """
    t = load_task(task)
    tab = _table_of(table)
    plan = plan if plan is not None else tab.plan
    n = t.n_joints
    if tab.volts.shape[0] != n:
        raise ValueError(f"the table has {tab.volts.shape[0]} joints, but task {t.name} has {n}")
    closed = tab.version == 2 and not open_loop
    if closed:
        if hold != "zoh" or settle_voltage != "auto":
            raise ValueError("hold and settle_voltage are open-loop options: a version-2 table plays in closed "
                             "loop (the drives hold the last reference); pass open_loop=True")
        if not (isinstance(encoder_cpr, int) and CPR_RANGE[0] <= encoder_cpr <= CPR_RANGE[1]):
            raise ValueError(f"encoder_cpr must be an integer in {CPR_RANGE[0]}..{CPR_RANGE[1]}, not {encoder_cpr!r}")
    volts = np.ascontiguousarray(tab.volts, dtype=float)
    if not np.all(np.isfinite(volts)):
        raise ValueError("the table holds a non-finite voltage")
    if not (math.isfinite(settle_time) and 0 <= settle_time <= 1e4):
        raise ValueError(f"settle_time must be in 0..1e4 s, not {settle_time!r}")
    pert = _perturb(perturb)
    pr = t._c.problem
    jp = ffi.new("scara_jpath_t *")
    where = ffi.new("scara_real_t *")
    st = lib.scara_jpath_init(jp, ffi.addressof(pr, "robot"), ffi.addressof(pr, "path"), where)
    g0 = ffi.new("scara_jgeom_t *")
    g1 = ffi.new("scara_jgeom_t *")
    if st == lib.SCARA_OK:
        where[0] = 0.0
        st = lib.scara_jpath_eval(jp, 0.0, g0)
    if st == lib.SCARA_OK:
        where[0] = pr.path.gamma_f
        st = lib.scara_jpath_eval(jp, pr.path.gamma_f, g1)
    if st != lib.SCARA_OK:
        raise PathRefusedError(status_name(st), st,
                               f"path refused at gamma = {where[0]:.6f}: {cstr(lib.scara_status_str(st))}",
                               fail_gamma=float(where[0]))

    opts = ffi.new("scara_sim_opts_t *")
    lib.scara_sim_opts_default(opts)
    if hold not in ("zoh", "linear"):
        raise ValueError(f"hold: zoh or linear, not {hold!r}")
    opts.hold = lib.SCARA_SIM_HOLD_ZOH if hold == "zoh" else lib.SCARA_SIM_HOLD_LINEAR
    if settle_voltage not in ("auto", "zero", "last"):
        raise ValueError(f"settle_voltage: auto, zero or last, not {settle_voltage!r}")
    rrp = t.model == "scara_rrp"
    for j in range(n):
        last = settle_voltage == "last" or (settle_voltage == "auto" and rrp and j == 2)
        opts.settle[j] = lib.SCARA_SIM_SETTLE_HOLD_LAST if last else lib.SCARA_SIM_SETTLE_ZERO
    opts.settle_time = settle_time
    if rtol is not None:
        k = rtol / opts.rtol
        opts.rtol = rtol
        opts.atol_q *= k
        opts.atol_qd *= k
        opts.atol_i *= k
        opts.atol_energy *= k
    if max_steps is not None:
        opts.max_steps = max_steps
    opts.out_dt = out_dt if out_dt is not None else max(tab.period, settle_time / SETTLE_ROWS_MAX)
    keep = []  # what C points into during the run
    if plan is not None:
        plan_t = np.ascontiguousarray(plan.trajectory["t"])
        keep.append(ffi.from_buffer("double[]", plan_t))
        opts.extra_times = keep[-1]
        opts.n_extra = len(plan_t)

    robot = ffi.new("scara_robot_t *")
    robot[0] = pr.robot
    motors = ffi.new("scara_motor_t[]", lib.SCARA_MAX_JOINTS)
    for j in range(lib.SCARA_MAX_JOINTS):
        motors[j] = pr.motors[j]
    lib.scara_sim_perturb_apply(pert, robot, motors)
    i0 = ffi.new("scara_real_t[]", lib.SCARA_MAX_JOINTS)
    lib.scara_sim_rest_current(robot, motors, g0.q[0], i0)
    col = ffi.new("scara_py_collect_t *")
    col.robot = ffi.addressof(pr, "robot")
    col.path = ffi.addressof(pr, "path")
    col.planar = 0 if rrp else 1
    res = ffi.new("scara_sim_result_t *")
    rep = ffi.new("scara_cosim_report_t *") if closed else None
    observe = ffi.addressof(lib, "scara_py_sim_observe")
    try:
        if closed:
            assert tab.data is not None
            col.loop_e = rep.e
            data = ffi.from_buffer("uint8_t[]", tab.data)
            st = lib.scara_cosim_run(data, len(tab.data), robot, motors, pr.motors, g0.q[0], i0, encoder_cpr, opts,
                                     observe, col, res, rep)
        else:
            drive = ffi.new("scara_sim_drive_t *")
            keep += [ffi.from_buffer("double[]", volts[j]) for j in range(n)]
            for j in range(n):
                drive.volts[j] = keep[-n + j]
            drive.n_joints = n
            drive.n_samples = volts.shape[1]
            drive.period = tab.period
            st = lib.scara_sim_run(robot, motors, g0.q[0], i0, drive, opts, observe, col, res)
        if col.out_of_memory:
            raise MemoryError("scara_mtp.simulate: out of memory collecting the output points")
        if st != lib.SCARA_OK:
            if st == lib.SCARA_E_NOT_CONVERGED or (st == lib.SCARA_E_INTERNAL and not closed):
                msg = (f"integrator failure at t = {res.fail_time:.9g} s: {cstr(res.failed_call)} returned "
                       f"{cstr(res.cvode_flag_name)} ({res.cvode_flag})"
                       + (f"; {cstr(res.message)}" if res.message[0] != b"\0" else ""))
                raise SimulationError(status_name(st), st, msg, failed_call=cstr(res.failed_call),
                                      cvode_flag=int(res.cvode_flag),
                                      cvode_flag_name=cstr(res.cvode_flag_name), fail_time=float(res.fail_time))
            why = cstr(rep.message) if closed else cstr(lib.scara_status_str(st))
            raise SimulationError(status_name(st), st, f"simulation refused its input: {why}")
        m = col.n
        pts = np.frombuffer(ffi.buffer(col.points, m * POINT_DTYPE.itemsize), dtype=POINT_DTYPE).copy()
        tip = np.frombuffer(ffi.buffer(col.tip, 3 * m * 8), dtype=float).reshape(m, 3).copy()
        dist = np.frombuffer(ffi.buffer(col.dist, m * 8), dtype=float).copy()
        e = (np.frombuffer(ffi.buffer(col.e, lib.SCARA_MAX_JOINTS * m * 8), dtype=float)
             .reshape(m, lib.SCARA_MAX_JOINTS)[:, :n].copy() if closed else None)
    finally:
        lib.scara_py_collect_free(col)
    return _metrics(t, pts, tip, dist, e, res, rep, g1, volts.shape[1] * tab.period, plan, rrp,
                    tab.version, encoder_cpr if closed else None)


def _limit_tolerance() -> float:
    """The planner's tolerance on a limit, with which scara-sim judges a peak "within"."""
    s = ffi.new("scara_plan_settings_t *")
    lib.scara_plan_settings_default(s)
    return float(s.tolerance)


def _peak(value: np.ndarray, limit: np.ndarray, tol: float) -> dict[str, Any]:
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(limit), value / limit, np.nan)
    over = np.where(ratio > 1.0, ratio - 1.0, 0.0)
    return {"peak": value, "limit": limit, "ratio": ratio, "over_by": over,
            "within": bool(not np.any(ratio > 1.0 + tol))}


def _metrics(t: Task, pts: np.ndarray, tip: np.ndarray, dist: np.ndarray, e: np.ndarray | None, res: Any,
             rep: Any, g1: Any, tf: float, plan: Plan | None, rrp: bool, version: int | None,
             cpr: int | None) -> Simulation:
    """scara-sim's figures (tools/cli/scara_sim.c, observe and summarise) from the points."""
    n = t.n_joints
    motion = pts["phase"] == lib.SCARA_SIM_PHASE_MOTION
    dm = np.where(motion, dist, -np.inf)
    k = int(np.argmax(dm))
    planar = not rrp
    target = np.array([g1.r[0][0], g1.r[0][1], 0.0 if planar else g1.r[0][2]])
    robot = ffi.addressof(t._c.problem, "robot")

    def tip_of(q: Any) -> np.ndarray:
        r = ffi.new("scara_real_t[3]")
        lib.scara_kin_fk(robot, q, r)
        return np.array([r[0], r[1], 0.0 if planar else r[2]])

    err_tf = float(np.sqrt(np.sum((tip_of(res.end_motion.q) - target) ** 2)))
    err_end = float(np.sqrt(np.sum((tip_of(res.end_settle.q) - target) ** 2)))
    tracking = tracking_rms = None
    if plan is not None:
        rows = plan.trajectory
        idx = np.searchsorted(pts["t"], rows["t"] - MATCH_EPS)
        idx = np.minimum(idx, len(pts) - 1)
        hit = np.abs(pts["t"][idx] - rows["t"]) <= MATCH_EPS
        r = ffi.new("scara_real_t[5][3]")
        path = ffi.addressof(t._c.problem, "path")
        ref = np.empty((int(hit.sum()), 3))
        for row, g in enumerate(rows["gamma"][hit]):
            lib.scara_path_eval(path, float(g), r)
            ref[row] = (r[0][0], r[0][1], r[0][2])
        d = tip[idx[hit]] - ref
        e2 = np.sum(d[:, :2 if planar else 3] ** 2, axis=1)
        tracking = float(np.sqrt(e2).max()) if len(e2) else math.nan
        # summed in order (cumsum), as scara-sim sums: the same double
        tracking_rms = float(np.sqrt(np.cumsum(e2)[-1] / len(e2))) if len(e2) else math.nan

    # during the table: the distance's time RMS (trapezoids, summed in order as scara-sim) and
    # the peaks; a one-sided limit after t_f belongs to the hold, not to the table
    tm, dmo = pts["t"][motion], dist[motion]
    terms = 0.5 * (dmo[1:] * dmo[1:] + dmo[:-1] * dmo[:-1]) * (tm[1:] - tm[:-1])
    path_rms = math.sqrt(np.cumsum(terms)[-1] / tm[-1]) if len(terms) and tm[-1] > 0 else 0.0
    at_tf = np.nonzero(motion & (np.abs(pts["t"] - tf) <= MATCH_EPS))[0]
    mp = pts[motion]
    before = (mp["t"] < tf - MATCH_EPS)[:, None]
    zero = np.zeros(n)

    def peak(a: np.ndarray) -> np.ndarray:
        return np.max(np.abs(a), axis=0, initial=0.0) if len(a) else zero

    pk_u = np.maximum(peak(mp["u_left"][:, :n]), peak(np.where(before, mp["u"][:, :n], 0.0)))
    pk_di = np.maximum(peak(mp["di_left"][:, :n]), peak(np.where(before, mp["di"][:, :n], 0.0)))
    lim = t._c.problem.limits

    def limit(name: str) -> np.ndarray:
        return np.array([getattr(lim, name)[j] for j in range(n)], dtype=float)

    i_rms = np.sqrt(np.array([res.end_motion.i2_int[j] for j in range(n)]) / tf)
    tol = _limit_tolerance()
    peaks = {"U": _peak(pk_u, limit("u_max"), tol), "I": _peak(peak(mp["i"][:, :n]), limit("i_max"), tol),
             "dI": _peak(pk_di, limit("di_max"), tol), "qd": _peak(peak(mp["qd"][:, :n]), limit("qd_max"), tol),
             "I_rms": _peak(i_rms, limit("i_rms_max"), tol)}
    hp = pts[~motion]
    q_end = np.array([g1.q[0][j] for j in range(n)])
    hold_error = float(np.max(np.sqrt(np.sum((tip[~motion] - target) ** 2, axis=1)), initial=0.0))
    st = res.stats
    drives = saturated = drives_ok = None
    if rep is not None:
        drives = [{"saturated_s": float(d.saturated_s), "error_peak": float(d.error_peak), "state": cstr(d.state),
                   "fault": int(d.fault), "emcy": int(d.emcy), "done_crc_ok": bool(d.done_crc_ok)}
                  for d in (rep.joint[j] for j in range(n))]
        saturated = np.array([d["saturated_s"] for d in drives])
        drives_ok = bool(rep.drives_ok)
    return Simulation(
        task=t, loop="closed" if rep is not None else "open", table_version=version, encoder_cpr=cpr,
        t=pts["t"], phase=pts["phase"], q=pts["q"][:, :n], qd=pts["qd"][:, :n],
        qdd=pts["qdd"][:, :n], i=pts["i"][:, :n], di=pts["di"][:, :n], u=pts["u"][:, :n],
        tip=tip, dist=dist,
        energy={name: pts[name] for name in ("e_in", "e_copper", "e_friction", "e_contact", "e_kin", "e_pot", "e_ind")},
        loop_error=e, table_duration=tf, max_path_distance=float(dist[k]) if np.isfinite(dm[k]) else 0.0,
        t_max_distance=float(pts["t"][k]), path_rms=path_rms,
        distance_at_tf=float(dist[at_tf[-1]]) if len(at_tf) else math.nan,
        error_at_tf=err_tf, error_after_settle=err_end,
        final_error=max(err_tf, err_end), tracking_error=tracking, tracking_rms=tracking_rms,
        peaks=peaks, peaks_within=all(p["within"] for p in peaks.values()),
        q_min=np.min(mp["q"][:, :n], axis=0, initial=np.inf), q_max=np.max(mp["q"][:, :n], axis=0, initial=-np.inf),
        hold_duration=float(res.end_settle.t - res.end_motion.t), hold_error=hold_error,
        hold_joint_error=np.max(np.abs(hp["q"][:, :n] - q_end), axis=0, initial=0.0),
        hold_u_peak=np.maximum(peak(hp["u_left"][:, :n]), peak(hp["u"][:, :n])),
        hold_i_peak=peak(hp["i"][:, :n]),
        saturated_s=saturated, drives=drives, drives_ok=drives_ok,
        energy_residual=float(lib.scara_sim_energy_residual(ffi.addressof(res, "start"),
                                                             ffi.addressof(res, "end_settle"))),
        stats={"steps": int(st.steps), "rhs_evals": int(st.rhs_evals), "jac_evals": int(st.jac_evals),
               "err_test_fails": int(st.err_test_fails), "nonlin_iters": int(st.nonlin_iters),
               "nonlin_conv_fails": int(st.nonlin_conv_fails), "restarts": int(st.restarts),
               "segments": int(st.segments), "wall_time": float(st.wall_time),
               "sim_time": float(st.sim_time)})


# ---- the independent re-check ----------------------------------------------------------------

def check(task: TaskLike, plan: Plan | str | os.PathLike[str]) -> dict[str, Any]:
    """The reference's independent re-check of a plan (scara_ref.plancheck.check_plan, NumPy
    only, never the C): report["ok"] is the verdict, report["violations"] the failed checks.
    plan: a Plan or a plan directory. Needs scara_ref (reference_py) installed."""
    try:
        from scara_ref.plancheck import check_plan
    except ImportError as err:
        raise ImportError("scara_mtp.check needs scara_ref: pip install reference_py") from err
    t = load_task(task)
    with tempfile.TemporaryDirectory(prefix="scara-check-") as tmp:
        if t.path is not None:
            task_file = t.path
        else:
            task_file = Path(tmp) / "task.json"
            task_file.write_bytes(t.text)
        outdir = plan.save(Path(tmp) / "plan") if isinstance(plan, Plan) else Path(plan)
        return check_plan(str(task_file), str(outdir))
