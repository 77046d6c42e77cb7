"""Task-file parity: the C reader (build/bin/scara-task-check) and the NumPy reference's reader
(scara_ref.task) accept and reject exactly the same files, naming the same field.

Inputs: the shipped tasks, the corpus in tests/data/tasks/{good,bad} (one error per bad file,
expected field in bad/EXPECTED.tsv, written by hand), and every good and bad case of the
reference's own reader tests (tests/py/test_reference_task.py), written out as files.
"""

import json
import pathlib
import subprocess

import pytest

from conftest import BUILD, ROOT, TASKS
from scara_ref.task import TaskError, load_task

import test_reference_task as ref_cases

CORPUS = ROOT / "tests" / "data" / "tasks"
CHECK = BUILD / "bin" / "scara-task-check"


def c_verdicts(files):
    """{file: None (accepted) or field} from one run of the C checker over all files."""
    assert CHECK.exists(), f"{CHECK} missing: run `make test`"
    out = subprocess.run([str(CHECK), *map(str, files)], capture_output=True, text=True)
    assert out.returncode in (0, 2), out.stderr
    verdicts = {}
    for line, file in zip(out.stdout.splitlines(), files):
        # "FILE: ok" or "FILE: FIELD: reason"; FILE is known, so strip it exactly
        prefix = f"{file}: "
        assert line.startswith(prefix), line
        rest = line[len(prefix):]
        verdicts[str(file)] = None if rest == "ok" else rest.split(": ", 1)[0]
    assert len(verdicts) == len(files), "checker printed fewer lines than files"
    return verdicts


def py_verdict(file):
    try:
        load_task(file)
        return None
    except TaskError as err:
        return err.field


def case_files(tmp_path):
    files = []
    for i, (content, _) in enumerate(ref_cases.BAD):
        f = tmp_path / f"bad_{i:03d}.json"
        f.write_text(content if isinstance(content, str) else json.dumps(content))
        files.append(f)
    for i, content in enumerate(ref_cases.GOOD):
        f = tmp_path / f"good_{i:03d}.json"
        f.write_text(json.dumps(content))
        files.append(f)
    return files


def test_c_and_reference_agree_on_every_file(tmp_path):
    files = (list(TASKS) + sorted(CORPUS.glob("good/*.json")) + sorted(CORPUS.glob("bad/*.json"))
             + case_files(tmp_path))
    c = c_verdicts(files)
    mismatches = [(f.name, c[str(f)], py_verdict(f)) for f in files if c[str(f)] != py_verdict(f)]
    assert not mismatches, "C vs reference (file, C field, Python field): " + repr(mismatches[:20])
    assert sum(v is not None for v in c.values()) > 300, "the corpus lost its bad files"


def test_every_corpus_rejection_names_the_expected_field():
    expected = dict(line.split("\t") for line in (CORPUS / "bad" / "EXPECTED.tsv").read_text().splitlines()
                    if line and not line.startswith("#"))
    files = [CORPUS / "bad" / name for name in expected]
    c = c_verdicts(files)
    wrong = {f.name: c[str(f)] for f in files if c[str(f)] != expected[f.name]}
    assert not wrong, f"C reader named other fields: {wrong}"


def test_shipped_and_good_files_are_accepted_by_both():
    files = list(TASKS) + sorted(CORPUS.glob("good/*.json"))
    assert len(files) >= 13
    c = c_verdicts(files)
    assert all(v is None for v in c.values()), {k: v for k, v in c.items() if v}
    assert all(py_verdict(f) is None for f in files)
