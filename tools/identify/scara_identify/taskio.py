"""Task files as JSON documents: read (validated by scara_ref.task), edit, write atomically."""
import copy
import json
import os
import tempfile
from pathlib import Path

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


def write_atomic(path, text):
    """Write text whole or not at all: a temporary file beside the target, renamed over it; a
    special file (FIFO, /dev/null) is written into instead."""
    path = Path(path)
    if path.exists() and not path.is_file():
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # as open() would create it, not mkstemp's 0600
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_task(path, doc):
    """Write a task document after checking it with the reference reader (same rules as C)."""
    text = json.dumps(doc, indent=2) + "\n"
    with tempfile.TemporaryDirectory() as d:
        probe = Path(d) / "task.json"
        probe.write_text(text, encoding="utf-8")
        load_task(probe)
    write_atomic(path, text)
