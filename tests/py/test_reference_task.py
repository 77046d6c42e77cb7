"""The reference task reader (reference_py/scara_ref/task.py) against tools/tasks/README.md:
each rule is exercised by a file with exactly one error, which must be reported at its
JSON path; and what is valid must load with the documented defaults."""

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scara_ref import TaskError, load_task

ROOT = Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "data" / "tasks"

BASE = {
    "format": "scara-task/1",
    "name": "t",
    "robot": {
        "model": "scara2r", "l1": 0.21, "l2": 0.30,
        "base_params": {"ZZ1R": 3.70, "ZZ2": 0.08, "l1MX2": 0.136, "l1MY2": -0.011},
        "friction": {"viscous": [0.07, 0.013], "coulomb": [0.62, 0.17], "smoothing": 0.02},
    },
    "motors": [
        {"R": 3.0, "L": 0.005, "Kt": 0.08, "Kb": 0.08, "gear": 60.0,
         "U_max": 20.0, "I_max": 5.0, "dI_max": 2000.0, "I_rms_max": 3.0},
        {"R": 4.0, "L": 0.005, "Kt": 0.06, "Kb": 0.06, "gear": 30.0,
         "U_max": 20.0, "I_max": 4.0, "dI_max": 2000.0, "I_rms_max": 2.5},
    ],
    "limits": {"qd_max": [1.5, 2.0]},
    "contact": {"model": "coulomb", "mu": 0.2, "normal_force": 0.1, "smoothing": 0.001},
    "path": {"type": "spiral", "gamma_f": 3.490658503988659, "elbow": "positive"},
    "planner": {"method": "auto", "grid": 5000, "table_dt": 0.001},
}
LINKS = [{"mass": 2.0, "com": 0.1, "izz": 0.01}, {"mass": 1.0, "com": 0.15, "izz": 0.005}]
LINE = {"type": "line", "p0": [0.3, -0.1], "p1": [0.1, 0.35]}
ARC = {"type": "arc", "center": [0.0, 0.0], "radius": 0.35, "theta0": 0.5, "theta1": 2.0}
SPLINE = {"type": "spline", "points": [[0.3, 0.0], [0.3, 0.2], [0.1, 0.35], [-0.1, 0.35]]}


def rrp(task):
    """The base task made scara_rrp: per-joint arrays and motors get a third entry."""
    robot = task["robot"]
    robot.update(model="scara_rrp", m3=0.5)
    robot["friction"].update(viscous=[0.07, 0.013, 0.5], coulomb=[0.62, 0.17, 1.0])
    task["motors"].append({"R": 2.0, "L": 0.001, "Kt": 0.03, "Kb": 0.03, "gear": 600.0})
    task["limits"]["qd_max"] = [1.5, 2.0, 0.5]
    return task


def write(tmp_path, task, name="task.json"):
    path = tmp_path / name
    path.write_text(task if isinstance(task, str) else json.dumps(task), encoding="utf-8")
    return path


def edited(change):
    """A copy of BASE after `change(task)` (which edits it in place, or returns a new one)."""
    task = copy.deepcopy(BASE)
    return change(task) or task


def put(path, value):
    """change(): set (a copy of) the value at a dotted path ("robot.l1", "motors.1.R")."""
    value = copy.deepcopy(value)
    def change(task):
        *parents, last = path.split(".")
        node = task
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return change


def drop(path):
    def change(task):
        *parents, last = path.split(".")
        node = task
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        del node[last]
    return change


def both(*changes):
    def change(task):
        for c in changes:
            task = c(task) or task
        return task
    return change


BAD = [
    # file level
    ("", "$"),
    ("  \n", "$"),
    ("[1, 2]", "$"),
    ('{"format": "scara-task/1",', "$"),
    ("{\"format\": \"scara-task/1\", 'name': 1}", "$"),
    (json.dumps(BASE).replace('"l1": 0.21', '"l1": NaN'), "$"),
    (json.dumps(BASE).replace('"l1": 0.21', '"l1": -Infinity'), "$"),
    (json.dumps(BASE).replace('"l1": 0.21', '"l1": 0.21, "l1": 0.21'), "robot.l1"),
    (json.dumps(BASE).replace('"name": "t"', '"name": "t", "name": "u"'), "name"),
    (json.dumps(BASE).replace('"R": 4.0', '"R": 4.0, "R": 4.0'), "motors[1].R"),
    (json.dumps(BASE).replace('"l1": 0.21', '"l1": 1e400'), "robot.l1"),
    (json.dumps(BASE).replace('"l1": 0.21', '"l1": ' + "9" * 400), "$"),  # literal > 63 characters: invalid JSON
    # top level
    (edited(drop("format")), "format"),
    (edited(put("format", "scara-task/2")), "format"),
    (edited(put("name", "")), "name"),
    (edited(put("name", 3)), "name"),
    (edited(drop("motors")), "motors"),
    (edited(put("colour", "red")), "colour"),
    # robot
    (edited(put("robot", [])), "robot"),
    (edited(put("robot.colour", 1)), "robot.colour"),
    (edited(put("robot.model", "scara3")), "robot.model"),
    (edited(drop("robot.model")), "robot.model"),
    (edited(drop("robot.l1")), "robot.l1"),
    (edited(put("robot.l1", 0)), "robot.l1"),
    (edited(put("robot.l2", -0.3)), "robot.l2"),
    (edited(put("robot.l1", True)), "robot.l1"),
    (edited(put("robot.l1", "0.21")), "robot.l1"),
    (edited(put("robot.l1", None)), "robot.l1"),
    (edited(drop("robot.base_params")), "robot.base_params"),
    (edited(put("robot.links", LINKS)), "robot.links"),
    (edited(put("robot.base_params.ZZ1R", 0)), "robot.base_params.ZZ1R"),
    (edited(put("robot.base_params.ZZ2", -1)), "robot.base_params.ZZ2"),
    (edited(drop("robot.base_params.l1MY2")), "robot.base_params.l1MY2"),
    (edited(put("robot.base_params.l1MX2", False)), "robot.base_params.l1MX2"),
    (edited(put("robot.base_params.Ia", [0.1])), "robot.base_params.Ia"),
    (edited(put("robot.base_params.Ia", [-0.1, 0.0])), "robot.base_params.Ia[0]"),
    (edited(put("robot.base_params.mass", 1)), "robot.base_params.mass"),
    (edited(put("robot.rotor_inertia", [0.0, 0.0])), "robot.rotor_inertia"),
    (edited(put("robot.m3", 1.0)), "robot.m3"),
    (edited(put("robot.g", 9.81)), "robot.g"),
    (edited(drop("robot.friction")), "robot.friction"),
    (edited(put("robot.friction.viscous", [0.07])), "robot.friction.viscous"),
    (edited(put("robot.friction.viscous", 0.07)), "robot.friction.viscous"),
    (edited(put("robot.friction.viscous", [-0.07, 0.0])), "robot.friction.viscous[0]"),
    (edited(put("robot.friction.coulomb", [0.6, "x"])), "robot.friction.coulomb[1]"),
    (edited(put("robot.friction.smoothing", 0)), "robot.friction.smoothing"),
    (edited(put("robot.friction.stiction", 0)), "robot.friction.stiction"),
    # links
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS[:1]))), "robot.links"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS * 2))), "robot.links"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                 put("robot.links.1.mass", 0))), "robot.links[1].mass"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                 drop("robot.links.0.com"))), "robot.links[0].com"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                 put("robot.links.0.izz", -1e-3))), "robot.links[0].izz"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                 put("robot.links.0.length", 1))), "robot.links[0].length"),
    (edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                 put("robot.rotor_inertia", [1e-6, -1e-6]))), "robot.rotor_inertia[1]"),
    # scara_rrp
    (edited(both(rrp, drop("robot.m3"))), "robot.m3"),
    (edited(both(rrp, put("robot.m3", 0))), "robot.m3"),
    (edited(both(rrp, put("robot.g", 0))), "robot.g"),
    (edited(both(rrp, put("limits.qd_max", [1.5, 2.0]))), "limits.qd_max"),
    (edited(both(rrp, lambda t: t["motors"].pop() and None)), "motors"),
    # motors
    (edited(put("motors", {"R": 1})), "motors"),
    (edited(lambda t: t["motors"].append(copy.deepcopy(t["motors"][0]))), "motors"),
    (edited(put("motors.1", 3)), "motors[1]"),
    (edited(put("motors.1.R", 0)), "motors[1].R"),
    (edited(put("motors.0.L", -0.001)), "motors[0].L"),
    (edited(drop("motors.0.Kb")), "motors[0].Kb"),
    (edited(put("motors.1.Kt", 0)), "motors[1].Kt"),
    (edited(put("motors.1.gear", -30)), "motors[1].gear"),
    (edited(put("motors.1.U_max", 0)), "motors[1].U_max"),
    (edited(put("motors.0.I_rms_max", "3")), "motors[0].I_rms_max"),
    (edited(put("motors.0.T_max", 1)), "motors[0].T_max"),
    # limits
    (edited(drop("limits")), "limits"),
    (edited(drop("limits.qd_max")), "limits.qd_max"),
    (edited(put("limits.qd_max", [1.5, 0])), "limits.qd_max[1]"),
    (edited(put("limits.qd_max", [1.5, 2.0, 1.0])), "limits.qd_max"),
    (edited(both(put("limits.q_min", [-1, 0]), put("limits.q_max", [1, 0]))), "limits.q_max[1]"),
    (edited(put("limits.q_min", [-1, None])), "limits.q_min[1]"),
    (edited(put("limits.qdd_max", [1, -1])), "limits.qdd_max[1]"),
    (edited(put("limits.qddd_max", [0, 1])), "limits.qddd_max[0]"),
    (edited(put("limits.U_max", [1, 1])), "limits.U_max"),
    # contact
    (edited(put("contact", 1)), "contact"),
    (edited(put("contact", None)), "contact"),
    (edited(put("contact.model", "dry")), "contact.model"),
    (edited(put("contact.mu", -0.1)), "contact.mu"),
    (edited(drop("contact.normal_force")), "contact.normal_force"),
    (edited(put("contact.smoothing", 0)), "contact.smoothing"),
    (edited(put("contact.damping", 0)), "contact.damping"),
    # path
    (edited(drop("path")), "path"),
    (edited(drop("path.type")), "path.type"),
    (edited(put("path.type", "circle")), "path.type"),
    (edited(drop("path.gamma_f")), "path.gamma_f"),
    (edited(put("path.gamma_f", 0)), "path.gamma_f"),
    (edited(put("path.elbow", "up")), "path.elbow"),
    (edited(put("path.p0", [0, 0])), "path.p0"),
    (edited(put("path", {**LINE, "p1": LINE["p0"]})), "path.p1"),
    (edited(put("path", {**LINE, "p0": [0.3]})), "path.p0"),
    (edited(put("path", {**LINE, "p0": [0.3, 0.1, 0.2]})), "path.p0[2]"),
    (edited(put("path", {**LINE, "p1": [0.1, "y"]})), "path.p1[1]"),
    (edited(put("path", {**LINE, "gamma_f": 0.5})), "path.gamma_f"),
    (edited(put("path", {**LINE, "radius": 0.5})), "path.radius"),
    (edited(put("path", {**ARC, "radius": 0})), "path.radius"),
    (edited(put("path", {**ARC, "theta1": 0.5})), "path.theta1"),
    (edited(put("path", {**ARC, "center": [0, 0, 0, 0]})), "path.center"),
    (edited(put("path", {**ARC, "gamma_f": 0.525})), "path.gamma_f"),
    (edited(put("path", {k: v for k, v in ARC.items() if k != "theta0"})), "path.theta0"),
    (edited(put("path", {**SPLINE, "points": SPLINE["points"][:2]})), "path.points"),
    (edited(put("path", {**SPLINE, "points": [[0.3, 0.01 * i] for i in range(33)]})), "path.points"),
    (edited(put("path", {**SPLINE, "points": SPLINE["points"][:3] + [[0.1, None]]})), "path.points[3][1]"),
    (edited(put("path", {**SPLINE, "points": SPLINE["points"][:2] + [[0.1, 0.35, 0.0]]})), "path.points[2]"),
    (edited(put("path", {**SPLINE, "points": SPLINE["points"][:2] + [[0.3, 0.2]]})), "path.points[2]"),
    (edited(put("path", {**SPLINE, "points": SPLINE["points"][:2] + ["x"]})), "path.points[2]"),
    # planner
    (edited(put("planner", [])), "planner"),
    (edited(put("planner.method", "fast")), "planner.method"),
    (edited(put("planner.grid", 5000.5)), "planner.grid"),
    (edited(put("planner.grid", 9)), "planner.grid"),
    (edited(put("planner.grid", 200001)), "planner.grid"),
    (edited(put("planner.grid", True)), "planner.grid"),
    (edited(put("planner.table_dt", 0.2)), "planner.table_dt"),
    (edited(put("planner.table_dt", 0)), "planner.table_dt"),
    (edited(put("planner.degree", 21)), "planner.degree"),
    (edited(put("planner.degree", 4)), "planner.degree"),
    (edited(put("planner.min_power", 6)), "planner.min_power"),
    (edited(both(put("planner.degree", 8), put("planner.min_power", 5))), "planner.min_power"),
    (edited(put("planner.degree", 8)), "planner.degree"),  # default min_power 5: degree offends
    (edited(put("planner.tf_init", 0)), "planner.tf_init"),
    (edited(put("planner.tf_init", None)), "planner.tf_init"),
    (edited(put("planner.tolerance", 1e-3)), "planner.tolerance"),
]


@pytest.mark.parametrize("content, field", BAD, ids=[f"{i}:{f}" for i, (_, f) in enumerate(BAD)])
def test_bad_file_names_the_field(tmp_path, content, field):
    path = write(tmp_path, content)
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert err.value.field == field
    assert err.value.file == str(path)
    assert str(err.value) == f"{path}: {field}: {err.value.reason}"
    assert err.value.reason and "\n" not in str(err.value)


def test_invalid_json_reason_gives_line_and_column(tmp_path):
    text = json.dumps(BASE, indent=1)
    line = text.splitlines().index(next(s for s in text.splitlines() if '"l2"' in s)) + 1
    for bad, column in (('"l2": NaN', 9), ('"l2": 0.3,,', 13)):  # after '  "l2": ' / '  "l2": 0.3,'
        path = write(tmp_path, text.replace('"l2": 0.3,', bad))
        with pytest.raises(TaskError) as err:
            load_task(path)
        assert err.value.field == "$"
        assert f"line {line}, column {column}" in err.value.reason


def test_unreadable_and_non_utf8_files(tmp_path):
    with pytest.raises(TaskError) as err:
        load_task(tmp_path / "missing.json")
    assert err.value.field == "$"
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps(BASE).replace('"t"', '"caf\u00e9"').encode("latin-1"))
    with pytest.raises(TaskError) as err:
        load_task(path)
    assert err.value.field == "$"


def test_task_error_is_a_value_error():
    assert issubclass(TaskError, ValueError)


GOOD = [
    BASE,
    edited(drop("contact")),
    edited(drop("planner")),
    edited(put("motors.0", {"R": 3.0, "L": 0.0, "Kt": 0.08, "Kb": 0.08, "gear": 60.0, "U_max": None})),
    edited(put("planner.grid", 5000.0)),
    edited(both(put("planner.method", "thesis"), put("planner.degree", 10), put("planner.min_power", 4),
                put("planner.tf_init", 17))),
    edited(put("path", LINE)),
    edited(put("path", {**LINE, "gamma_f": math.dist(LINE["p0"], LINE["p1"]) * (1 + 5e-10)})),
    edited(put("path", {**LINE, "p0": LINE["p0"] + [0.0], "p1": [0.1, 0.35, 0.0], "elbow": "negative"})),
    edited(put("path", ARC)),
    edited(put("path", SPLINE)),
    edited(both(drop("robot.base_params"), put("robot.links", LINKS))),
    edited(both(rrp, put("path", {**SPLINE, "points": [p + [-0.1] for p in SPLINE["points"]]}))),
    edited(both(rrp, drop("robot.base_params"), put("robot.links", LINKS),
                put("robot.rotor_inertia", [1e-5, 1e-5, 1e-6]),
                put("path", {**LINE, "p0": LINE["p0"] + [-0.2], "p1": [0.1, 0.3, -0.2]}))),
    edited(put("limits", {"qd_max": [1, 1], "q_min": [-3, 0], "q_max": [3, 3], "qdd_max": [5, 5],
                          "qddd_max": [50, 50]})),
    edited(put("contact", {"mu": 0.2, "normal_force": 0.0})),
]


@pytest.mark.parametrize("task", GOOD, ids=[str(i) for i in range(len(GOOD))])
def test_good_file_loads(tmp_path, task):
    loaded = load_task(write(tmp_path, task))
    n = loaded.robot.n
    for section in (loaded.motors, loaded.limits):
        for name, value in vars(section).items():
            assert value.shape == (n,), name
    assert loaded.path.gamma_f > 0


def test_defaults_and_absent_limits(tmp_path):
    task = edited(both(drop("contact"), drop("planner"), drop("motors.1.U_max"), put("motors.0.I_max", None)))
    t = load_task(write(tmp_path, task))
    assert (t.contact.model, t.contact.mu, t.contact.normal_force) == ("none", 0.0, 0.0)
    assert vars(t.planner) == {"method": "auto", "grid": 5000, "table_dt": 0.001, "degree": 10,
                               "min_power": 5, "tf_init": None, "u_headroom": 0.15,
                               "i_headroom": 0.20}
    assert t.motors.U_max[1] == math.inf and t.motors.I_max[0] == math.inf
    assert np.all(t.limits.q_min == -math.inf) and np.all(t.limits.q_max == math.inf)
    assert np.all(t.limits.qdd_max == math.inf) and np.all(t.limits.qddd_max == math.inf)
    np.testing.assert_array_equal(t.robot.Ia, [0.0, 0.0])
    assert t.path.elbow == 1
    c = load_task(write(tmp_path, edited(put("contact", {"mu": 0.2, "normal_force": 0.1}))))
    assert (c.contact.model, c.contact.smoothing) == ("coulomb", 0.001)


def test_grid_given_as_integral_float_is_an_int(tmp_path):
    grid = load_task(write(tmp_path, edited(put("planner.grid", 5000.0)))).planner.grid
    assert grid == 5000 and isinstance(grid, int)


def test_base_params_from_links(tmp_path):
    """model.md §2 / lib/core/README.md: ZZ1R = izz1 + m1 a1^2 + m2 l1^2 (+ m3 l1^2),
    ZZ2 = izz2 + m2 a2^2 (+ m3 l2^2), l1MX2 = l1 m2 a2 (+ l1 m3 l2), l1MY2 = 0, Ia = J_m N^2."""
    (m1, a1, i1), (m2, a2, i2) = ((k["mass"], k["com"], k["izz"]) for k in LINKS)
    l1, l2 = BASE["robot"]["l1"], BASE["robot"]["l2"]
    planar = load_task(write(tmp_path, edited(both(drop("robot.base_params"), put("robot.links", LINKS),
                                                    put("robot.rotor_inertia", [1e-5, 2e-5])))))
    r = planar.robot
    np.testing.assert_allclose([r.ZZ1R, r.ZZ2, r.l1MX2, r.l1MY2],
                               [i1 + m1 * a1**2 + m2 * l1**2, i2 + m2 * a2**2, l1 * m2 * a2, 0.0], rtol=1e-15)
    np.testing.assert_allclose(r.Ia, [1e-5 * 60.0**2, 2e-5 * 30.0**2], rtol=1e-15)
    m3 = 0.5
    tip = load_task(write(tmp_path, edited(both(rrp, drop("robot.base_params"), put("robot.links", LINKS)))))
    r = tip.robot
    np.testing.assert_allclose([r.ZZ1R, r.ZZ2, r.l1MX2, r.l1MY2, r.m3, r.g],
                               [i1 + m1 * a1**2 + (m2 + m3) * l1**2, i2 + m2 * a2**2 + m3 * l2**2,
                                l1 * (m2 * a2 + m3 * l2), 0.0, m3, 9.81], rtol=1e-15)
    given = load_task(write(tmp_path, edited(rrp))).robot
    assert (given.ZZ1R, given.ZZ2, given.l1MX2) == (3.70, 0.08, 0.136)  # taken as given


def test_paths_are_resolved_to_3d_with_their_lengths(tmp_path):
    line = load_task(write(tmp_path, edited(put("path", LINE)))).path
    np.testing.assert_array_equal(line.p0, [0.3, -0.1, 0.0])
    assert line.gamma_f == math.dist(LINE["p0"], LINE["p1"])
    arc = load_task(write(tmp_path, edited(put("path", ARC)))).path
    assert arc.gamma_f == pytest.approx(0.35 * 1.5, rel=1e-15)
    spline = load_task(write(tmp_path, edited(put("path", SPLINE)))).path
    assert spline.points.shape == (4, 3)
    assert spline.gamma_f == pytest.approx(sum(math.dist(a, b) for a, b in
                                               zip(SPLINE["points"], SPLINE["points"][1:])), rel=1e-15)
    assert load_task(write(tmp_path, edited(put("path.elbow", "negative")))).path.elbow == -1


def test_cli_prints_one_line_per_file_and_fails_if_any_failed(tmp_path):
    good = write(tmp_path, BASE, "good.json")
    bad = write(tmp_path, edited(put("motors.1.R", 0)), "bad.json")
    run = subprocess.run([sys.executable, "-m", "scara_ref.task", str(good), str(bad)],
                         capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stdout.splitlines() == [f"{good}: ok", f"{bad}: motors[1].R: must be > 0"]
    assert run.stderr == ""
    run = subprocess.run([sys.executable, "-m", "scara_ref.task", str(good)], capture_output=True, text=True)
    assert (run.returncode, run.stdout) == (0, f"{good}: ok\n")


SHIPPED = sorted((ROOT / "tools" / "tasks").glob("*.json")) + sorted(CORPUS.glob("good/*.json"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_and_corpus_good_files_load(path):
    load_task(path)


def expected_fields():
    """tests/data/tasks/bad/EXPECTED.tsv: file <TAB> the field path both readers must report."""
    table = CORPUS / "bad" / "EXPECTED.tsv"
    lines = table.read_text(encoding="utf-8").splitlines() if table.exists() else []
    return [tuple(line.split("\t")) for line in lines if line.strip() and not line.startswith("#")]


def corpus_cases():
    return [pytest.param(name, field, id=name) for name, field in expected_fields()]


@pytest.mark.parametrize("name, field", corpus_cases())
def test_corpus_bad_file_reports_the_expected_field(name, field):
    with pytest.raises(TaskError) as err:
        load_task(CORPUS / "bad" / name)
    assert err.value.field == field


def test_every_corpus_bad_file_has_an_expected_field():
    listed = {name for name, _ in expected_fields()}
    assert listed == {p.name for p in CORPUS.glob("bad/*.json")}
