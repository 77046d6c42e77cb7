"""Workcells: the tasks of every move between a cell's pick and place points.

A cell file (JSON, ``"format": "scara-cell/1"``; tools/cells/README.md) names the arm (a
scara-task/1 file used as the template: robot, motors, limits, contact, planner), groups of
points and the moves between them:

    {"format": "scara-cell/1", "name": "pallet",
     "arm": "../tasks/line.json",
     "planner": {"grid": 5000},
     "points": {"feed": [[0.22, -0.30], [0.30, -0.24]],
                "pallet": {"grid": {"origin": [0.25, 0.05], "step": [[0.03, 0], [0, 0.05]],
                                    "count": [4, 5]}}},
     "moves": [{"from": "feed", "to": "pallet", "path": "line"},
               {"from": "pallet", "to": "feed", "path": "arc", "bulge": -0.15},
               {"from": "feed", "to": "feed", "path": "spline", "bow": 0.2}]}

Every pair (a in from, b in to, a != b) of a move gives one task named
``CELL-A-B-SHAPE``, whose path is:
  line    straight from a to b;
  arc     the circular arc from a to b whose midpoint is ``bulge`` x chord to the left of the
          direction of motion (negative: to the right); a and b at the same z;
  spline  the quintic spline through a, the ``via`` points (absolute), or else one point
          ``bow`` x chord to the left of the chord's midpoint, and b.
Everything but the path and the name comes from the template; ``planner`` keys are merged
into its planner section, ``elbow`` (default: the template path's) goes into every path.
Tasks are checked by the C task reader when they are planned, not here; ``reach`` (and
``scara-cell --check``) asks the C library whether the arm can follow each path.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

FORMAT = "scara-cell/1"
SHAPES = ("line", "arc", "spline")
_NAME = re.compile(r"^[A-Za-z0-9_]+$")
NAME_MAX = 63  # bytes of a task name (lib/task SCARA_TASK_NAME_MAX)


class CellError(ValueError):
    """A cell description that cannot give tasks: ``field`` is the JSON path ("moves[1].to")."""

    def __init__(self, field: str, reason: str, file: str | None = None):
        super().__init__(f"{file + ': ' if file else ''}{field}: {reason}")
        self.field = field
        self.reason = reason
        self.file = file


def _point(v: Any, field: str) -> list[float]:
    if not (isinstance(v, list) and len(v) in (2, 3) and
            all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
        raise CellError(field, "a point is 2 or 3 finite numbers")
    return [float(x) for x in v] + ([0.0] if len(v) == 2 else [])


def _points(spec: Any) -> tuple[dict[str, list[float]], dict[str, list[str]]]:
    """(point name -> [x, y, z], group or point name -> its point names)."""
    if not isinstance(spec, Mapping) or not spec:
        raise CellError("points", "an object of point groups")
    out: dict[str, list[float]] = {}
    groups: dict[str, list[str]] = {}
    for group, v in spec.items():
        f = f"points.{group}"
        if not _NAME.match(group):
            raise CellError(f, "names are letters, digits and _")
        first = len(out)
        if isinstance(v, list) and v and isinstance(v[0], (int, float)):
            out[group] = _point(v, f)
        elif isinstance(v, list) and v:
            for i, p in enumerate(v):
                out[f"{group}_{i + 1}"] = _point(p, f"{f}[{i}]")
        elif isinstance(v, Mapping) and set(v) == {"grid"} and isinstance(v["grid"], Mapping):
            g = v["grid"]
            unknown = set(g) - {"origin", "step", "count"}
            if unknown:
                raise CellError(f"{f}.grid.{sorted(unknown)[0]}", "unknown key")
            origin = _point(g.get("origin"), f"{f}.grid.origin")
            step = g.get("step")
            count = g.get("count")
            if not (isinstance(step, list) and len(step) == 2):
                raise CellError(f"{f}.grid.step", "two step vectors [[dx, dy], [dx, dy]]")
            steps = [_point(s, f"{f}.grid.step[{k}]") for k, s in enumerate(step)]
            if not (isinstance(count, list) and len(count) == 2 and
                    all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 1000 for c in count)):
                raise CellError(f"{f}.grid.count", "two integers in 1..1000")
            for i in range(count[0]):
                for j in range(count[1]):
                    out[f"{group}_{i + 1}_{j + 1}"] = [origin[k] + i * steps[0][k] + j * steps[1][k] for k in range(3)]
        else:
            raise CellError(f, "a point, a list of points or {\"grid\": {...}}")
        members = list(out)[first:]
        for m in members:
            if m in groups:
                raise CellError(f, f"point name {m!r} is used twice")
            groups[m] = [m]
        if group not in groups:
            groups[group] = members
    return out, groups


def _members(v: Any, groups: dict[str, list[str]], field: str) -> list[str]:
    names = [v] if isinstance(v, str) else v
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise CellError(field, "a group or point name, or a list of them")
    out: list[str] = []
    for n in names:
        if n not in groups:
            raise CellError(field, f"no point or group {n!r}")
        out += groups[n]
    return out


def _left(d: list[float]) -> list[float]:
    return [-d[1], d[0], 0.0]


def arc_between(a: list[float], b: list[float], bulge: float) -> dict[str, Any]:
    """The scara-task/1 arc from a to b whose midpoint is bulge x |b - a| to the left of the
    direction of motion (right for bulge < 0); a and b at the same z."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c = math.hypot(dx, dy)
    h = bulge * c  # signed sagitta
    u = [dx / c, dy / c]
    n = _left(u)
    radius = (c * c / 4 + h * h) / (2 * abs(h))
    m = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2]
    k = h - math.copysign(radius, h)  # centre = midpoint + k n (on the side away from the bulge)
    centre = [m[0] + k * n[0], m[1] + k * n[1], a[2]]
    theta0 = math.atan2(a[1] - centre[1], a[0] - centre[0])
    sweep = 4 * math.atan(2 * abs(h) / c)  # tan(sweep / 4) = sagitta / half chord
    # bulge to the left: the centre is to the right, so the motion turns clockwise
    theta1 = theta0 - math.copysign(sweep, h)
    return {"type": "arc", "center": centre if a[2] != 0 else centre[:2], "radius": radius,
            "theta0": theta0, "theta1": theta1}


def _pt(p: list[float]) -> list[float]:
    return p if p[2] != 0 else p[:2]


def _path(shape: str, a: list[float], b: list[float], move: Mapping[str, Any], field: str) -> dict[str, Any]:
    if shape == "line":
        return {"type": "line", "p0": _pt(a), "p1": _pt(b)}
    if shape == "arc":
        bulge = move.get("bulge")
        if not (isinstance(bulge, (int, float)) and not isinstance(bulge, bool) and math.isfinite(bulge)
                and 0 < abs(bulge) <= 2):
            raise CellError(f"{field}.bulge", "an arc needs bulge, a number with 0 < |bulge| <= 2")
        if a[2] != b[2]:
            raise CellError(field, "an arc is horizontal: both points at the same z")
        return arc_between(a, b, float(bulge))
    via = move.get("via")
    if via is not None:
        if not (isinstance(via, list) and 1 <= len(via) <= 30):
            raise CellError(f"{field}.via", "1 to 30 points")
        mids = [_point(p, f"{field}.via[{i}]") for i, p in enumerate(via)]
    else:
        bow = move.get("bow")
        if not (isinstance(bow, (int, float)) and not isinstance(bow, bool) and math.isfinite(bow)):
            raise CellError(f"{field}.bow", "a spline needs via (points) or bow (a number)")
        c = math.hypot(b[0] - a[0], b[1] - a[1])
        n = _left([(b[0] - a[0]) / c, (b[1] - a[1]) / c]) if c > 0 else [0.0, 0.0, 0.0]
        mids = [[(a[k] + b[k]) / 2 + bow * c * n[k] for k in range(3)]]
    pts = [a, *mids, b]
    three = any(p[2] != 0 for p in pts)
    return {"type": "spline", "points": [p if three else p[:2] for p in pts]}


def load_cell(cell: str | os.PathLike[str] | Mapping[str, Any]) -> tuple[dict[str, Any], Path | None]:
    """A cell description as a dict and the folder its relative paths refer to."""
    if isinstance(cell, Mapping):
        return dict(cell), None
    path = Path(cell)
    try:
        return json.loads(path.read_text()), path.parent
    except json.JSONDecodeError as err:
        raise CellError("$", f"invalid JSON: {err}", str(path)) from None


def generate(cell: str | os.PathLike[str] | Mapping[str, Any]) -> list[dict[str, Any]]:
    """The scara-task/1 tasks (dicts) of every move of the cell, in the order of its moves
    (then from-points, then to-points). Raises CellError naming the field."""
    spec, base = load_cell(cell)
    file = None if base is None else str(cell)
    try:
        return _generate(spec, base)
    except CellError as err:
        if file is not None and err.file is None:
            raise CellError(err.field, err.reason, file) from None
        raise


def _generate(spec: dict[str, Any], base: Path | None) -> list[dict[str, Any]]:
    if spec.get("format") != FORMAT:
        raise CellError("format", f"must be {FORMAT!r}")
    unknown = set(spec) - {"format", "name", "arm", "planner", "elbow", "points", "moves"}
    if unknown:
        raise CellError(sorted(unknown)[0], "unknown key")
    name = spec.get("name")
    if not (isinstance(name, str) and _NAME.match(name)):
        raise CellError("name", "required: letters, digits and _")
    arm = spec.get("arm")
    if isinstance(arm, str):
        arm_path = (base / arm) if base is not None else Path(arm)
        try:
            template = json.loads(arm_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise CellError("arm", f"cannot read the template {arm_path}: {err}") from None
    elif isinstance(arm, Mapping):
        template = copy.deepcopy(dict(arm))
    else:
        raise CellError("arm", "required: a scara-task/1 file (relative to the cell) or object")
    if not isinstance(template, dict):
        raise CellError("arm", "the template is not a JSON object")
    planner = spec.get("planner", {})
    if not isinstance(planner, Mapping):
        raise CellError("planner", "an object (keys of the task's planner section)")
    tp = template.get("path")
    tpath: Mapping[str, Any] = tp if isinstance(tp, Mapping) else {}
    elbow = spec.get("elbow", tpath.get("elbow"))
    if elbow is not None and elbow not in ("positive", "negative"):
        raise CellError("elbow", "positive or negative")
    points, groups = _points(spec.get("points"))
    moves = spec.get("moves")
    if not (isinstance(moves, list) and moves):
        raise CellError("moves", "a list of moves")
    tasks: list[dict[str, Any]] = []
    seen: set[str] = set()
    for i, move in enumerate(moves):
        f = f"moves[{i}]"
        if not isinstance(move, Mapping):
            raise CellError(f, "an object")
        unknown = set(move) - {"from", "to", "path", "bulge", "bow", "via"}
        if unknown:
            raise CellError(f"{f}.{sorted(unknown)[0]}", "unknown key")
        shape = move.get("path")
        if shape not in SHAPES:
            raise CellError(f"{f}.path", f"one of {', '.join(SHAPES)}")
        for a in _members(move.get("from"), groups, f"{f}.from"):
            for b in _members(move.get("to"), groups, f"{f}.to"):
                if a == b:
                    continue
                tname = f"{name}-{a}-{b}-{shape}"
                if len(tname.encode()) > NAME_MAX:
                    raise CellError(f, f"task name {tname!r} is longer than {NAME_MAX} bytes: shorter names")
                if tname in seen:
                    raise CellError(f, f"move {a} -> {b} ({shape}) is already in the cell")
                seen.add(tname)
                task = copy.deepcopy(template)
                task["name"] = tname
                task["path"] = _path(shape, points[a], points[b], move, f)
                if elbow is not None:
                    task["path"]["elbow"] = elbow
                if planner:
                    task["planner"] = {**task.get("planner", {}), **planner}
                tasks.append(task)
    return tasks


def write_tasks(tasks: list[dict[str, Any]], outdir: str | os.PathLike[str]) -> list[Path]:
    """Write each task as OUTDIR/NAME.json; the folder is replaced as one set (it afterwards
    holds exactly these files). Returns the files, in the tasks' order."""
    from .api import task_json
    from .files import write_file_set

    files = {f"{t['name']}.json": task_json(t) for t in tasks}
    out = write_file_set(outdir, files, keep_others=False)
    return [out / n for n in files]


def reach(task: Mapping[str, Any]) -> dict[str, Any]:
    """Whether the task's arm can follow its path, by the planner's own path analysis
    (scara_plan_path_analyse, IK at 20 001 points; scara_mtp.path_margins): ok, status,
    fail_gamma, min |sin q2|, the planar reach range (m), ... Raises TaskError for a task the
    reader refuses."""
    from .api import path_margins

    return path_margins(task)
