"""Reader of task files `scara-task/1` (tools/tasks/task-format.md, tools/tasks/README.md).

It must accept and reject exactly the files the C reader does, and name the same
field, so every rule of tools/tasks/README.md is checked here explicitly.

    python -m scara_ref.task FILE...   prints "FILE: ok" or "FILE: PATH: reason" per file
"""

import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path as FilePath

import numpy as np

FORMAT = "scara-task/1"
JOINTS = {"scara2r": 2, "scara_rrp": 3}
ELBOWS = {"positive": 1, "negative": -1}

_TOP_KEYS = {"format", "name", "robot", "motors", "limits", "path", "contact", "planner"}
_ROBOT_KEYS = {"model", "l1", "l2", "base_params", "links", "friction", "rotor_inertia", "m3", "g"}
_BASE_KEYS = {"ZZ1R", "ZZ2", "l1MX2", "l1MY2", "Ia"}
_LINK_KEYS = {"mass", "com", "izz"}
_FRICTION_KEYS = {"viscous", "coulomb", "smoothing"}
_MOTOR_KEYS = {"R", "L", "Kt", "Kb", "gear", "U_max", "I_max", "dI_max", "I_rms_max"}
_LIMIT_KEYS = {"qd_max", "q_min", "q_max", "qdd_max", "qddd_max"}
_CONTACT_KEYS = {"model", "mu", "normal_force", "smoothing"}
_PATH_KEYS = {
    "spiral": {"type", "gamma_f", "elbow"},
    "line": {"type", "p0", "p1", "gamma_f", "elbow"},
    "arc": {"type", "center", "radius", "theta0", "theta1", "elbow"},
    "spline": {"type", "points", "elbow"},
}
_PLANNER_KEYS = {"method", "grid", "table_dt", "degree", "min_power", "tf_init", "u_headroom",
                 "i_headroom"}
# Defaults of planner.u_headroom / planner.i_headroom (tools/tasks/README.md)
U_HEADROOM, I_HEADROOM = 0.15, 0.20
HEADROOM = (lambda x: 0 <= x < 0.5, "must be >= 0 and < 0.5")

# Range checks: (predicate, reason). None means any finite value.
POSITIVE = (lambda x: x > 0, "must be > 0")
NONNEGATIVE = (lambda x: x >= 0, "must be >= 0")


class TaskError(ValueError):
    """A rejected task file: `file`, the JSON path `field` ("$" for the whole file), `reason`."""

    def __init__(self, file, field, reason):
        super().__init__(f"{file}: {field}: {reason}")
        self.file, self.field, self.reason = file, field, reason


class _Invalid(Exception):
    """Raised by the validators, which do not know the file name; load_task adds it."""

    def __init__(self, field, reason):
        super().__init__(field, reason)
        self.field, self.reason = field or "$", reason


@dataclass
class Robot:
    """Robot with base parameters already resolved (from `links` if the file gave links)."""

    model: str
    n: int
    l1: float
    l2: float
    ZZ1R: float
    ZZ2: float
    l1MX2: float
    l1MY2: float
    Ia: np.ndarray
    m3: float  # 0 for scara2r
    g: float
    viscous: np.ndarray
    coulomb: np.ndarray
    smoothing: float


@dataclass
class Motors:
    """Per-joint arrays; an absent or null limit is +inf."""

    R: np.ndarray
    L: np.ndarray
    Kt: np.ndarray
    Kb: np.ndarray
    gear: np.ndarray
    U_max: np.ndarray
    I_max: np.ndarray
    dI_max: np.ndarray
    I_rms_max: np.ndarray


@dataclass
class Limits:
    """Per-joint arrays; absent limits are +inf (q_min: -inf)."""

    qd_max: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qdd_max: np.ndarray
    qddd_max: np.ndarray


@dataclass
class Contact:
    model: str  # "none" (section absent), "coulomb" or "viscous"
    mu: float
    normal_force: float
    smoothing: float


@dataclass
class Path:
    """Path r(gamma); points and vectors are 3-D (z = 0 where the file gave 2 coordinates)."""

    type: str
    gamma_f: float
    elbow: int  # +1 positive (q2 > 0), -1 negative
    p0: np.ndarray | None = None
    p1: np.ndarray | None = None
    center: np.ndarray | None = None
    radius: float | None = None
    theta0: float | None = None
    theta1: float | None = None
    points: np.ndarray | None = None  # (m, 3)


@dataclass
class Planner:
    method: str
    grid: int
    table_dt: float
    degree: int
    min_power: int
    tf_init: float | None
    u_headroom: float = U_HEADROOM
    i_headroom: float = I_HEADROOM


@dataclass
class Task:
    file: str
    name: str
    robot: Robot
    motors: Motors
    limits: Limits
    contact: Contact
    path: Path
    planner: Planner


def _join(path, key):
    return f"{path}.{key}" if path else key


class _DupDict(dict):
    """A JSON object that remembers the keys that occurred again (object_pairs_hook)."""

    def __init__(self, pairs):
        super().__init__()
        self.duplicates = []
        for key, value in pairs:
            if key in self:
                self.duplicates.append(key)
            self[key] = value


def _first_duplicate(value, path=""):
    if isinstance(value, dict):
        if value.duplicates:
            raise _Invalid(_join(path, value.duplicates[0]), "duplicate key")
        for key, item in value.items():
            _first_duplicate(item, _join(path, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _first_duplicate(item, f"{path}[{i}]")


class _NonFinite(ValueError):
    pass


def _reject_constant(name):
    raise _NonFinite(name)


# A JSON string, or one of the non-standard constants Python's json would accept.
_CONSTANT = re.compile(r'"(?:[^"\\]|\\.)*"|(-?Infinity|NaN)')


def _line_column(text, pos):
    return text.count("\n", 0, pos) + 1, pos - text.rfind("\n", 0, pos)


class _LongNumber(ValueError):
    pass


def _number_literal(convert):
    """parse_int / parse_float hook: literals longer than 63 characters are invalid JSON
    (the C reader's limit, tools/tasks/README.md)."""

    def parse(literal):
        if len(literal) > 63:
            raise _LongNumber(literal)
        return convert(literal)

    return parse


def _bad_string(value, path="", depth=0):
    """The first string or key with a NUL or a lone surrogate, or a nesting depth above 512:
    all invalid JSON for this format (tools/tasks/README.md)."""
    if depth > 512:
        return "nesting deeper than 512 levels"
    if isinstance(value, str):
        if "\x00" in value:
            return "\\u0000 escape"
        if any("\ud800" <= ch <= "\udfff" for ch in value):
            return "lone surrogate escape"
    elif isinstance(value, dict):
        for key, item in value.items():
            why = _bad_string(key, path, depth) or _bad_string(item, path, depth + 1)
            if why:
                return why
    elif isinstance(value, list):
        for item in value:
            why = _bad_string(item, path, depth + 1)
            if why:
                return why
    return None


def _parse(text):
    try:
        data = json.loads(text, object_pairs_hook=_DupDict, parse_constant=_reject_constant,
                          parse_int=_number_literal(int), parse_float=_number_literal(float))
    except _LongNumber as err:
        raise _Invalid("$", f"invalid JSON: number literal longer than 63 characters ({str(err)[:20]}...)")
    except RecursionError:
        raise _Invalid("$", "invalid JSON: nesting too deep")
    except json.JSONDecodeError as err:
        raise _Invalid("$", f"invalid JSON (line {err.lineno}, column {err.colno}): {err.msg}")
    except _NonFinite as err:
        # The parser reads left to right, so the constant it choked on is the first one
        # outside a string.
        pos = next(m.start(1) for m in _CONSTANT.finditer(text) if m.group(1))
        line, column = _line_column(text, pos)
        raise _Invalid("$", f"invalid JSON (line {line}, column {column}): {err} is not a JSON number")
    why = _bad_string(data)
    if why:
        raise _Invalid("$", f"invalid JSON: {why}")
    return data


def _number(value, field, check=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(field, "must be a number")
    try:
        x = float(value)
    except OverflowError:
        raise _Invalid(field, "must be finite") from None
    if not math.isfinite(x):
        raise _Invalid(field, "must be finite")
    if check is not None and not check[0](x):
        raise _Invalid(field, check[1])
    return x


def _integer(value, field, lo, hi):
    x = _number(value, field)
    if not x.is_integer():
        raise _Invalid(field, "must be an integer")
    if not lo <= x <= hi:
        raise _Invalid(field, f"must be an integer in {lo}..{hi}")
    return int(x)


def _array(value, field):
    if not isinstance(value, list):
        raise _Invalid(field, "must be an array")
    return value


def _vector(value, field, model):
    """A point or vector of 2 or 3 numbers as a 3-vector; scara2r only takes z = 0."""
    items = _array(value, field)
    if len(items) not in (2, 3):
        raise _Invalid(field, "must have 2 or 3 numbers")
    v = np.zeros(3)
    for i, item in enumerate(items):
        v[i] = _number(item, f"{field}[{i}]")
    if model == "scara2r" and v[2] != 0:
        raise _Invalid(f"{field}[2]", "must be 0 for scara2r (planar robot)")
    return v


_MISSING = object()


class _Section:
    """A JSON object being validated: its path, and typed access to its keys."""

    def __init__(self, value, path, allowed):
        if not isinstance(value, dict):
            raise _Invalid(path, "must be an object")
        for key in value:
            if key not in allowed:
                raise _Invalid(_join(path, key), "unknown key")
        self.value, self.path = value, path

    def field(self, key):
        return _join(self.path, key)

    def has(self, key):
        return key in self.value

    def get(self, key, default=_MISSING):
        if key in self.value:
            return self.value[key]
        if default is _MISSING:
            raise _Invalid(self.field(key), "required")
        return default

    def forbid(self, key, reason):
        if key in self.value:
            raise _Invalid(self.field(key), reason)

    def section(self, key, allowed):
        return _Section(self.get(key), self.field(key), allowed)

    def absent(self, key, default):
        """True if an optional key is not there (a JSON null is there, and is checked)."""
        return key not in self.value and default is not _MISSING

    def number(self, key, check=None, default=_MISSING):
        if self.absent(key, default):
            return default
        return _number(self.get(key), self.field(key), check)

    def limit(self, key):
        """A motor limit: > 0, or absent / null for "not enforced" (+inf)."""
        value = self.value.get(key)
        return math.inf if value is None else _number(value, self.field(key), POSITIVE)

    def integer(self, key, lo, hi, default):
        if self.absent(key, default):
            return default
        return _integer(self.get(key), self.field(key), lo, hi)

    def choice(self, key, choices, default=_MISSING):
        if self.absent(key, default):
            return default
        value = self.get(key)
        if not isinstance(value, str) or value not in choices:
            names = ", ".join(f'"{c}"' for c in choices)
            raise _Invalid(self.field(key), f"must be one of {names}")
        return value

    def per_joint(self, key, n, check=None, default=_MISSING):
        """An array of exactly n numbers (one per joint), or n times `default` if absent."""
        if self.absent(key, default):
            return np.full(n, default, dtype=float)
        field = self.field(key)
        items = _array(self.get(key), field)
        if len(items) != n:
            raise _Invalid(field, f"must have {n} numbers (one per joint)")
        return np.array([_number(x, f"{field}[{i}]", check) for i, x in enumerate(items)])


def _read_robot(robot, model, gear):
    """The robot section; base parameters from `base_params`, or from physical `links`
    (lib/core/README.md), whose rotor inertia needs the motors' gear ratios."""
    n = JOINTS[model]
    l1 = robot.number("l1", POSITIVE)
    l2 = robot.number("l2", POSITIVE)
    if robot.has("base_params") and robot.has("links"):
        raise _Invalid(robot.field("links"), "not allowed together with base_params")
    if model == "scara_rrp":
        m3 = robot.number("m3", POSITIVE)
        g = robot.number("g", POSITIVE, default=9.81)
    else:
        robot.forbid("m3", "only allowed for scara_rrp")
        robot.forbid("g", "only allowed for scara_rrp")
        m3, g = 0.0, 9.81
    if robot.has("links"):
        ZZ1R, ZZ2, l1MX2, l1MY2 = _from_links(robot, l1, l2, m3)
        Ia = robot.per_joint("rotor_inertia", n, NONNEGATIVE, default=0.0) * gear**2
    else:
        robot.forbid("rotor_inertia", "only allowed with links")
        base = robot.section("base_params", _BASE_KEYS)  # "required" if neither is there
        ZZ1R, ZZ2 = base.number("ZZ1R", POSITIVE), base.number("ZZ2", POSITIVE)
        l1MX2, l1MY2 = base.number("l1MX2"), base.number("l1MY2")
        Ia = base.per_joint("Ia", n, NONNEGATIVE, default=0.0)
    friction = robot.section("friction", _FRICTION_KEYS)
    return Robot(model, n, l1, l2, ZZ1R, ZZ2, l1MX2, l1MY2, Ia, m3, g,
                 friction.per_joint("viscous", n, NONNEGATIVE),
                 friction.per_joint("coulomb", n, NONNEGATIVE),
                 friction.number("smoothing", POSITIVE))


def _from_links(robot, l1, l2, m3):
    """ZZ1R, ZZ2, l1MX2, l1MY2 of two physical links and, for scara_rrp, the tip mass m3."""
    field = robot.field("links")
    items = _array(robot.get("links"), field)
    if len(items) != 2:
        raise _Invalid(field, "must have 2 entries (the planar links)")
    links = []
    for i, item in enumerate(items):
        link = _Section(item, f"{field}[{i}]", _LINK_KEYS)
        links.append((link.number("mass", POSITIVE), link.number("com", NONNEGATIVE),
                      link.number("izz", NONNEGATIVE)))
    (m1, a1, izz1), (m2, a2, izz2) = links
    return (izz1 + m1 * a1**2 + (m2 + m3) * l1**2, izz2 + m2 * a2**2 + m3 * l2**2,
            l1 * (m2 * a2 + m3 * l2), 0.0)


def _read_motors(top, n):
    items = _array(top.get("motors"), "motors")
    if len(items) != n:
        raise _Invalid("motors", f"must have {n} entries (one per joint)")
    rows = []
    for i, item in enumerate(items):
        motor = _Section(item, f"motors[{i}]", _MOTOR_KEYS)
        rows.append([motor.number("R", POSITIVE), motor.number("L", NONNEGATIVE),
                     motor.number("Kt", POSITIVE), motor.number("Kb", POSITIVE),
                     motor.number("gear", POSITIVE), motor.limit("U_max"), motor.limit("I_max"),
                     motor.limit("dI_max"), motor.limit("I_rms_max")])
    return Motors(*np.array(rows, dtype=float).T)


def _read_limits(top, n):
    limits = top.section("limits", _LIMIT_KEYS)
    q_min = limits.per_joint("q_min", n, default=-math.inf)
    q_max = limits.per_joint("q_max", n, default=math.inf)
    crossed = np.flatnonzero(q_min >= q_max)
    if crossed.size:
        raise _Invalid(f"limits.q_max[{crossed[0]}]", f"must be > q_min[{crossed[0]}]")
    return Limits(limits.per_joint("qd_max", n, POSITIVE), q_min, q_max,
                  limits.per_joint("qdd_max", n, POSITIVE, default=math.inf),
                  limits.per_joint("qddd_max", n, POSITIVE, default=math.inf))


def _read_contact(top):
    if not top.has("contact"):
        return Contact("none", 0.0, 0.0, 0.001)
    contact = top.section("contact", _CONTACT_KEYS)
    return Contact(contact.choice("model", ("coulomb", "viscous"), default="coulomb"),
                   contact.number("mu", NONNEGATIVE), contact.number("normal_force", NONNEGATIVE),
                   contact.number("smoothing", POSITIVE, default=0.001))


def _read_path(top, model):
    raw = top.get("path")
    if not isinstance(raw, dict):
        raise _Invalid("path", "must be an object")
    if "type" not in raw:
        raise _Invalid("path.type", "required")
    kind = raw["type"]
    if not isinstance(kind, str) or kind not in _PATH_KEYS:
        raise _Invalid("path.type", "must be one of " + ", ".join(f'"{k}"' for k in _PATH_KEYS))
    path = _Section(raw, "path", _PATH_KEYS[kind])
    elbow = ELBOWS[path.choice("elbow", tuple(ELBOWS), default="positive")]
    if kind == "spiral":
        return Path(kind, path.number("gamma_f", POSITIVE), elbow)
    if kind == "line":
        p0 = _vector(path.get("p0"), "path.p0", model)
        p1 = _vector(path.get("p1"), "path.p1", model)
        if len(path.get("p1")) != len(path.get("p0")):
            raise _Invalid("path.p1", "must have as many coordinates as p0")
        length = float(np.linalg.norm(p1 - p0))
        if length == 0:
            raise _Invalid("path.p1", "must differ from p0")
        gamma_f = path.number("gamma_f", default=length)
        if abs(gamma_f - length) > 1e-9 * length:
            raise _Invalid("path.gamma_f", f"must equal |p1 - p0| = {length!r}")
        return Path(kind, length, elbow, p0=p0, p1=p1)
    if kind == "arc":
        center = _vector(path.get("center"), "path.center", model)
        radius = path.number("radius", POSITIVE)
        theta0 = path.number("theta0")
        theta1 = path.number("theta1")
        if theta1 == theta0:
            raise _Invalid("path.theta1", "must differ from theta0")
        return Path(kind, radius * abs(theta1 - theta0), elbow, center=center, radius=radius,
                    theta0=theta0, theta1=theta1)
    field = "path.points"
    items = _array(path.get("points"), field)
    if not 3 <= len(items) <= 32:
        raise _Invalid(field, "must have 3 to 32 points")
    points = []
    for i, item in enumerate(items):
        points.append(_vector(item, f"{field}[{i}]", model))
        if len(item) != len(items[0]):
            raise _Invalid(f"{field}[{i}]", "must have as many coordinates as points[0]")
        if i and np.array_equal(points[i], points[i - 1]):
            raise _Invalid(f"{field}[{i}]", f"must differ from points[{i - 1}]")
    points = np.array(points)
    return Path(kind, float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()), elbow,
                points=points)


def _read_planner(top):
    planner = _Section(top.get("planner", {}), "planner", _PLANNER_KEYS)
    degree = planner.integer("degree", 5, 20, default=10)
    min_power = planner.integer("min_power", 4, 5, default=5)
    if not min_power < degree - 3:
        # Name a value that is in the file: degree, if min_power is its default.
        if planner.has("min_power"):
            raise _Invalid(planner.field("min_power"), f"must be < degree - 3 = {degree - 3}")
        raise _Invalid(planner.field("degree"), f"must be > min_power + 3 = {min_power + 3}")
    return Planner(planner.choice("method", ("auto", "thesis"), default="auto"),
                   planner.integer("grid", 10, 200000, default=5000),
                   planner.number("table_dt", (lambda x: 0 < x <= 0.1, "must be > 0 and <= 0.1"),
                                  default=0.001),
                   degree, min_power, planner.number("tf_init", POSITIVE, default=None),
                   planner.number("u_headroom", HEADROOM, default=U_HEADROOM),
                   planner.number("i_headroom", HEADROOM, default=I_HEADROOM))


def _read(text, file):
    data = _parse(text)
    if not isinstance(data, dict):
        raise _Invalid("$", "top level must be an object")
    _first_duplicate(data)
    top = _Section(data, "", _TOP_KEYS)
    if top.get("format") != FORMAT:
        raise _Invalid("format", f'must be "{FORMAT}"')
    name = top.get("name")
    if not isinstance(name, str) or not name:
        raise _Invalid("name", "must be a non-empty string")
    if len(name.encode("utf-8")) > 63:
        raise _Invalid("name", "must be at most 63 bytes of UTF-8")
    if any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in name):
        raise _Invalid("name", "must not contain control characters")
    robot_section = top.section("robot", _ROBOT_KEYS)
    model = robot_section.choice("model", tuple(JOINTS))
    motors = _read_motors(top, JOINTS[model])
    robot = _read_robot(robot_section, model, motors.gear)
    return Task(file, name, robot, motors, _read_limits(top, robot.n), _read_contact(top),
                _read_path(top, model), _read_planner(top))


def load_task(path):
    """Read and validate a task file; raises TaskError naming the first offending field."""
    file = str(path)
    try:
        data = FilePath(path).read_bytes()
    except OSError as err:
        raise TaskError(file, "$", f"cannot read: {err.strerror}") from None
    try:
        if not data.strip():
            raise _Invalid("$", "empty file")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as err:
            raise _Invalid("$", f"not UTF-8 (byte {err.start})") from None
        return _read(text, file)
    except _Invalid as err:
        raise TaskError(file, err.field, err.reason) from None


def main(argv=None):
    files = sys.argv[1:] if argv is None else argv
    if not files:
        print("usage: python -m scara_ref.task FILE...", file=sys.stderr)
        return 2
    failed = False
    for file in files:
        try:
            load_task(file)
            print(f"{file}: ok")
        except TaskError as err:
            print(err)
            failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
