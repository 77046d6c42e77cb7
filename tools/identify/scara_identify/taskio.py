"""Task files as JSON documents: read (validated by scara_ref.task), edit, write whole or not at
all (scara_ref.fileio)."""
import copy
import json
import tempfile
from pathlib import Path

from scara_ref.fileio import write_file
from scara_ref.task import load_task


def read_doc(path):
    """(the JSON document, the validated scara_ref Task) of a task file."""
    task = load_task(path)  # raises TaskError naming the field
    return json.loads(Path(path).read_text(encoding="utf-8")), task


def base_params_doc(doc, task):
    """A copy of doc whose robot is given by base parameters (links and rotor inertia resolved
    as the readers resolve them), so that every inertial value can be edited in one place."""
    doc = copy.deepcopy(doc)
    r = task.robot
    robot = doc["robot"]
    for k in ("links", "rotor_inertia"):
        robot.pop(k, None)
    robot["base_params"] = {"ZZ1R": r.ZZ1R, "ZZ2": r.ZZ2, "l1MX2": r.l1MX2, "l1MY2": r.l1MY2,
                            "Ia": [float(x) for x in r.Ia]}
    if r.n == 3:
        robot["m3"], robot["g"] = r.m3, r.g
    return doc


def task_text(doc):
    """The task document as the file's text, after checking it with the reference reader (same
    rules as C); raises TaskError naming the field."""
    text = json.dumps(doc, indent=2) + "\n"
    with tempfile.TemporaryDirectory() as d:
        probe = Path(d) / "task.json"
        probe.write_text(text, encoding="utf-8")
        load_task(probe)
    return text


def write_task(path, doc):
    """Write a task document after checking it (task_text), whole or not at all."""
    write_file(path, task_text(doc))
