"""The programs' edges (tools/cli/cli.h): arguments, exit codes, outputs, under ASan too.

scara-plan, scara-info, scara-vtab-tool, scara-table-from-profile and scara-task-check, run
as a user and a failing machine would run them (issue 12 items 1, 4, 9, 10, 13; issue 13
item 6): every number checked with its range in the message, every unknown option named,
--help on stdout with the exit-code table, one exit code per cause, special files written
into and never replaced, symbolic links written through, an output set replaced whole or
not at all on a full disk (a tmpfs in a private mount namespace) and on a write that fails
part way (RLIMIT_FSIZE), --quiet quiet, 1-based joints and unit-suffixed CSV columns.

The error paths run on both builds: build/bin (host) and build/asan/bin (AddressSanitizer +
LeakSanitizer + UBSan), where a leak on an error exit would turn the documented exit code
into 1. SCARA_CLI_BIN=DIR and SCARA_CLI_ASAN_BIN=DIR run the cases on other binaries (e.g. an
older build).
"""

import hashlib
import json
import os
import re
import resource
import shutil
import signal
import stat
import subprocess
import threading

import pytest

from conftest import BUILD, TASK_DIR, is_device

BIN = {"host": os.environ.get("SCARA_CLI_BIN", str(BUILD / "bin")),
       "asan": os.environ.get("SCARA_CLI_ASAN_BIN", str(BUILD / "asan" / "bin"))}
VARIANTS = ["host", "asan"]
ASAN_ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "halt_on_error=1"}
# tools/cli/cli_exit.h
OK, USAGE, INVALID, REFUSED, INFEASIBLE, IO, CHECK_FAILED = 0, 1, 2, 3, 4, 6, 7
TIMEOUT = 300  # s per program run (ASan planning included)
PROGRAMS = ["scara-plan", "scara-info", "scara-vtab-tool", "scara-table-from-profile", "scara-task-check"]


def run(prog, *args, variant="host", preexec_fn=None, stdout=None, **kw):
    exe = os.path.join(BIN[variant], prog)
    if not os.access(exe, os.X_OK):
        pytest.fail(f"{exe} missing: run `make all asan-tools`")
    env = dict(os.environ, **(ASAN_ENV if variant == "asan" else {}))
    return subprocess.run([exe, *map(str, args)], text=stdout is None, env=env, timeout=TIMEOUT,
                          preexec_fn=preexec_fn, stdout=stdout if stdout is not None else subprocess.PIPE,
                          stderr=subprocess.PIPE, **kw)


def task(name):
    return TASK_DIR / f"{name}.json"


def variant_task(tmp_path, base, edit, name="variant.json"):
    data = json.loads(task(base).read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def snapshot(folder):
    """{name: sha256} of every entry of folder (a temporary would show up here)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.iterdir())}


def file_limit(nbytes):
    """preexec_fn: writes beyond nbytes fail with EFBIG (a real kernel limit, not a stand-in)."""

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return limit


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """A small valid table (the line task, a slow septic profile): 2 joints, 3445 samples."""
    d = tmp_path_factory.mktemp("cli_table")
    proc = run("scara-table-from-profile", task("line"), "-o", d / "t.vtab")
    assert proc.returncode == OK, proc.stderr
    return d / "t.vtab"


# ---- --help, unknown options, missing arguments ----------------------------------------------


@pytest.mark.parametrize("prog", PROGRAMS)
def test_help_prints_usage_description_and_exit_codes_on_stdout(prog):
    proc = run(prog, "--help")
    assert proc.returncode == OK and proc.stderr == ""
    assert proc.stdout.startswith(f"usage: {prog} ")
    codes = proc.stdout.split("exit codes:\n", 1)[1]
    assert re.search(r"^  0 +done$", codes, re.M) and re.search(r"^  1 +bad command line", codes, re.M)
    assert len(proc.stdout.splitlines()) > 8, "no description or options"


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prog, args", [
    ("scara-plan", ["{line}", "-o", "{out}", "--bogus"]),
    ("scara-info", ["--bogus"]),
    ("scara-info", ["{line}", "--bogus"]),
    ("scara-vtab-tool", ["info", "{table}", "--bogus"]),
    ("scara-table-from-profile", ["{line}", "-o", "{out}/t.vtab", "--bogus"]),
    ("scara-task-check", ["--bogus", "{line}"]),
], ids=["plan", "info_alone", "info", "vtab", "profile", "task_check"])
def test_unknown_option_is_an_error_naming_it(prog, args, variant, table, tmp_path):
    argv = [a.format(line=task("line"), out=tmp_path, table=table) for a in args]
    proc = run(prog, *argv, variant=variant)
    assert proc.returncode == USAGE, proc.stderr
    assert proc.stderr.startswith(f"{prog}: unknown option '--bogus'\n"), proc.stderr
    assert proc.stdout == ""
    assert sorted(os.listdir(tmp_path)) == [], "wrote although the command line was wrong"


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prog, args, missing", [
    ("scara-plan", [], "TASK.json"),
    ("scara-plan", ["{line}"], "-o OUTDIR"),
    ("scara-info", [], "TASK.json"),
    ("scara-vtab-tool", [], "COMMAND"),
    ("scara-vtab-tool", ["csv"], "TABLE.vtab"),
    ("scara-vtab-tool", ["csv", "{table}"], "-o OUT.csv"),
    ("scara-vtab-tool", ["export-c", "{table}", "-o", "{out}/t.h"], "--name NAME"),
    ("scara-table-from-profile", ["{line}"], "-o OUT.vtab"),
    ("scara-task-check", [], "FILE"),
], ids=["plan_task", "plan_out", "info", "vtab_cmd", "vtab_table", "vtab_out", "vtab_name", "profile_out",
        "task_check"])
def test_missing_argument_is_named(prog, args, missing, variant, table, tmp_path):
    argv = [a.format(line=task("line"), out=tmp_path, table=table) for a in args]
    proc = run(prog, *argv, variant=variant)
    assert proc.returncode == USAGE, proc.stderr
    assert f"missing {missing}" in proc.stderr.splitlines()[0], proc.stderr


# ---- checked numbers -------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("prog, option, value, message", [
    ("scara-plan", "--grid", "abc", "'abc' is not a whole number in 10..200000"),
    ("scara-plan", "--grid", "0", "'0' is not a whole number in 10..200000"),
    ("scara-plan", "--grid", "1e3", "'1e3' is not a whole number in 10..200000"),
    ("scara-plan", "--grid", "500x", "'500x' is not a whole number in 10..200000"),
    ("scara-plan", "--grid", "99999999999999999999999", "is not a whole number in 10..200000"),
    ("scara-plan", "--grid", "", "'' is not a whole number in 10..200000"),
    ("scara-plan", "--control-points", "5", "'5' is not a whole number in 10..200"),
    ("scara-plan", "--method", "fastest", "'fastest' is not one of auto, thesis"),
    ("scara-table-from-profile", "--slow", "abc", "'abc' is not a number in (0, 1e+06]"),
    ("scara-table-from-profile", "--slow", "0", "'0' is not a number in (0, 1e+06]"),
    ("scara-table-from-profile", "--slow", "1e999", "'1e999' is not a number in (0, 1e+06]"),
    ("scara-table-from-profile", "--duration", "nan", "'nan' is not a number in (0, 1e+06]"),
    ("scara-table-from-profile", "--scale", "-1", "'-1' is not a number in (0, 1000]"),
    ("scara-table-from-profile", "--shift", "1.5", "'1.5' is not a whole number in -1000000..1000000"),
    ("scara-table-from-profile", "--lsb-uv", "0", "'0' is not a whole number in 1..1000000"),
    ("scara-table-from-profile", "--sampling", "median", "'median' is not one of mean, start, mid"),
], ids=lambda v: v if isinstance(v, str) and len(v) < 24 else None)
def test_bad_number_is_refused_with_its_range(prog, option, value, message, variant, tmp_path):
    out = tmp_path / "out" if prog == "scara-plan" else tmp_path / "t.vtab"
    proc = run(prog, task("line"), "-o", out, option, value, variant=variant)
    assert proc.returncode == USAGE, proc.stderr
    assert proc.stderr.splitlines()[0].startswith(f"{prog}: {option}: "), proc.stderr
    assert message in proc.stderr, proc.stderr
    assert not out.exists()


def test_profile_refuses_slow_and_duration_together(tmp_path):
    proc = run("scara-table-from-profile", task("line"), "-o", tmp_path / "t.vtab", "--slow", "2",
               "--duration", "3")
    assert proc.returncode == USAGE and "not both" in proc.stderr


# ---- export-c names ------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name, why", [
    ("int", "is a C keyword"), ("static", "is a C keyword"), ("bool", "is a C keyword"),
    ("_Bool", "starts with an underscore"), ("_table", "starts with an underscore"),
    ("uint8_t", "ends in _t"), ("INT8_MAX", "has no lowercase letter"), ("main", "is main"),
    ("1table", "is not a C identifier"), ("my-table", "is not a C identifier"), ("", "empty NAME"),
])
def test_export_c_refuses_a_name_that_does_not_compile(name, why, variant, table, tmp_path):
    out = tmp_path / "t.h"
    proc = run("scara-vtab-tool", "export-c", table, "-o", out, "--name", name, variant=variant)
    assert proc.returncode == USAGE, proc.stderr
    assert "--name: " in proc.stderr and why in proc.stderr, proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("name", ["t", "Table", "int_table", "intx", "x1", "move_2"])
def test_export_c_output_compiles_for_an_accepted_name(name, table, tmp_path):
    out = tmp_path / "embedded.h"
    proc = run("scara-vtab-tool", "export-c", table, "-o", out, "--name", name)
    assert proc.returncode == OK, proc.stderr
    src = tmp_path / "use.c"
    src.write_text(f'#include "embedded.h"\nint main(void) {{ return {name}[0] == 0x56 ? 0 : 1; }}\n')
    cc = subprocess.run(["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(tmp_path),
                         str(src), "-o", str(tmp_path / "use")], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    assert subprocess.run([str(tmp_path / "use")]).returncode == 0  # 0x56 = 'V' of "VTAB"


# ---- exit codes: the same cause, the same code, under ASan too -----------------------------


def _near_singular(tmp_path):
    # a line whose closest approach to the base is 0.0908 m: |sin q2| < 0.05 near its middle
    def edit(d):
        d["path"]["p0"], d["path"]["p1"] = [-0.3, 0.0908], [0.3011, 0.0908]

    return variant_task(tmp_path, "line", edit, "near_singular.json")


def _invalid(tmp_path):
    return variant_task(tmp_path, "line", lambda d: d["motors"][1].update(R=-1.0), "invalid.json")


def _infeasible(tmp_path):
    return variant_task(tmp_path, "thesis_spiral", lambda d: d["motors"][0].update(I_max=0.1), "infeasible.json")


@pytest.mark.parametrize("variant", VARIANTS)
def test_error_exit_codes_are_the_documented_ones(variant, table, tmp_path, dev):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder is needed")
    bad_table = tmp_path / "bad.vtab"
    bad_table.write_bytes(table.read_bytes()[:70])
    cases = [
        ("scara-info", [_invalid(tmp_path)], INVALID),
        ("scara-info", [_near_singular(tmp_path)], REFUSED),
        ("scara-info", [tmp_path / "missing.json"], IO),
        ("scara-plan", [_invalid(tmp_path), "-o", tmp_path / "p1"], INVALID),
        ("scara-plan", [_near_singular(tmp_path), "-o", tmp_path / "p2"], REFUSED),
        ("scara-plan", [_infeasible(tmp_path), "-o", tmp_path / "p3"], INFEASIBLE),
        ("scara-plan", [tmp_path / "missing.json", "-o", tmp_path / "p4"], IO),
        ("scara-vtab-tool", ["info", bad_table], INVALID),
        ("scara-vtab-tool", ["info", tmp_path / "missing.vtab"], IO),
        ("scara-vtab-tool", ["csv", table, "-o", blocker / "x.csv"], IO),
        ("scara-vtab-tool", ["csv", table, "-o", dev["full"]], IO),
        ("scara-vtab-tool", ["export-c", table, "-o", tmp_path, "--name", "t"], IO),  # a folder
        ("scara-table-from-profile", [_invalid(tmp_path), "-o", tmp_path / "t1.vtab"], INVALID),
        ("scara-table-from-profile", [_near_singular(tmp_path), "-o", tmp_path / "t2.vtab"], REFUSED),
        ("scara-table-from-profile", [task("line"), "-o", blocker / "t.vtab"], IO),
        ("scara-table-from-profile", [task("line"), "-o", tmp_path / "t3.vtab", "--duration", "0.3"],
         CHECK_FAILED),
        ("scara-task-check", [_invalid(tmp_path)], INVALID),
        ("scara-task-check", [tmp_path / "missing.json"], IO),
    ]
    for prog, args, code in cases:
        proc = run(prog, *args, variant=variant)
        assert proc.returncode == code, f"{prog} {args}: exit {proc.returncode}, not {code}: {proc.stderr}"
        # scara-task-check reports on stdout, one line per file (compared with the reference's)
        message = proc.stdout if prog == "scara-task-check" else proc.stderr
        assert message.strip(), f"{prog} {args}: no message"
        assert "Sanitizer" not in proc.stderr and "runtime error" not in proc.stderr, proc.stderr
    assert is_device(dev["full"], 7)
    for d in ("p1", "p2", "p3", "p4"):
        assert not (tmp_path / d).exists(), f"scara-plan created {d} although it failed"


def test_info_refusal_gives_sin_q2_and_the_tolerance(tmp_path):
    proc = run("scara-info", _near_singular(tmp_path))
    assert proc.returncode == REFUSED
    assert re.search(r"path refused at gamma = [0-9.]+: near-singular configuration: "
                     r"\|sin q2\| = 0\.0[0-4]\d+, refused below 0\.05", proc.stderr), proc.stderr


def test_info_unreachable_refusal_gives_the_reach(tmp_path):
    def edit(d):
        d["path"]["p0"], d["path"]["p1"] = [0.6, 0.0], [0.3, 0.1]  # starts beyond reach

    proc = run("scara-info", variant_task(tmp_path, "line", edit))
    assert proc.returncode == REFUSED
    assert re.search(r"gamma = 0\.000000: unreachable point: the tip is 0\.6000 m from the base, the arm reaches "
                     r"0\.0900 \.\. 0\.5100 m", proc.stderr), proc.stderr


def test_a_path_out_of_the_joint_range_is_infeasible_in_plan_and_said_by_info(tmp_path):
    """The joint range holds whatever the timing: scara-plan refuses a path that leaves it before
    any optimisation (exit 4, joint, value, bound and gamma named, no output), and scara-info
    says so on its static-check line."""
    def edit(d):
        d["limits"]["q_min"], d["limits"]["q_max"] = [-3.2, -3.0], [3.2, 2.0]  # joint 2 reaches 2.4 rad

    bad = variant_task(tmp_path, "thesis_spiral", edit)
    proc = run("scara-plan", bad, "-o", tmp_path / "out")
    assert proc.returncode == INFEASIBLE, proc.stderr
    assert re.search(r"infeasible: the path leaves the range of joint 2: q = 2\.4\d* rad at gamma = [0-9.]+, "
                     r"over q_max = 2 rad", proc.stderr), proc.stderr
    assert not (tmp_path / "out").exists()
    info = run("scara-info", bad)
    assert info.returncode == OK, info.stderr
    assert "static check: infeasible: the path leaves the range of joint 2" in info.stdout, info.stdout
    assert "static check: ok" in run("scara-info", task("thesis_spiral")).stdout


# ---- --quiet -------------------------------------------------------------------------------


def test_plan_quiet_prints_nothing(tmp_path):
    proc = run("scara-plan", task("line"), "-o", tmp_path / "out", "--quiet")
    assert proc.returncode == OK, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    assert sorted(os.listdir(tmp_path / "out")) == ["plan.json", "table.csv", "table.vtab", "trajectory.csv"]


def test_plan_json_gives_the_solves_wall_and_cpu_time(tmp_path):
    """cpu_s is the planning thread's CPU time in scara_plan_solve: more than nothing, and no
    more than the solve's wall time (one thread; 1 ms for the two clocks' reads apart)."""
    proc = run("scara-plan", task("line"), "-o", tmp_path / "out", "--quiet")
    assert proc.returncode == OK, proc.stderr
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert 0 < plan["cpu_s"] <= plan["wall_s"] + 1e-3, (plan["cpu_s"], plan["wall_s"])


def test_plan_without_quiet_reports_progress_and_the_summary(tmp_path):
    proc = run("scara-plan", task("line"), "-o", tmp_path / "out")
    assert proc.returncode == OK, proc.stderr
    assert re.match(r"line: auto: tf = [0-9.]+ s", proc.stdout), proc.stdout
    assert proc.stderr.startswith("scara-plan: line: method auto")


def test_profile_quiet_prints_nothing(tmp_path):
    proc = run("scara-table-from-profile", task("line"), "-o", tmp_path / "t.vtab", "-q")
    assert proc.returncode == OK, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""


# ---- 1-based joints, CSV header style --------------------------------------------------------


def test_vtab_csv_columns_are_unit_suffixed_and_1_based(table, tmp_path):
    proc = run("scara-vtab-tool", "csv", table, "-o", tmp_path / "t.csv")
    assert proc.returncode == OK, proc.stderr
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "t_s,U1_V,U2_V"


def test_vtab_info_numbers_joints_from_1(table):
    proc = run("scara-vtab-tool", "info", table)
    rows = proc.stdout.split("CRC-32C\n", 1)[1].splitlines()
    assert [r.split()[0] for r in rows] == ["1", "2"], proc.stdout


def test_vtab_messages_number_joints_from_1(table, tmp_path):
    data = bytearray(table.read_bytes())
    data[20:24] = (0).to_bytes(4, "little")  # lsb_uv of the first joint
    bad = tmp_path / "bad.vtab"
    bad.write_bytes(data)
    proc = run("scara-vtab-tool", "info", bad)
    assert proc.returncode == INVALID
    assert "zero lsb_uv of joint 1" in proc.stderr, proc.stderr


# ---- outputs: parents, stdout, special files, links ---------------------------------------


def test_output_parents_are_created(table, tmp_path):
    out = tmp_path / "new" / "deep" / "t.csv"
    assert run("scara-vtab-tool", "csv", table, "-o", out).returncode == OK
    assert out.read_text().startswith("t_s,")
    out = tmp_path / "new2" / "deep" / "t.vtab"
    assert run("scara-table-from-profile", task("line"), "-o", out, "-q").returncode == OK
    assert out.stat().st_size > 64


@pytest.mark.parametrize("cmd", [["csv"], ["export-c", "--name", "t"]], ids=["csv", "export_c"])
def test_dash_writes_stdout_the_same_bytes(cmd, table, tmp_path):
    out = tmp_path / "file"
    assert run("scara-vtab-tool", cmd[0], table, "-o", out, *cmd[1:]).returncode == OK
    # in tmp_path: a writer that took "-" for a file name would leave it there, not in the tree
    proc = run("scara-vtab-tool", cmd[0], table, "-o", "-", *cmd[1:], stdout=subprocess.PIPE, cwd=tmp_path)
    assert proc.returncode == OK
    assert proc.stdout == out.read_bytes()
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_dash_into_a_full_stdout_is_an_error(table):
    with open("/dev/full", "wb") as full:
        proc = run("scara-vtab-tool", "csv", table, "-o", "-", stdout=full, cwd=table.parent)
    assert proc.returncode == IO
    assert b"No space left on device" in proc.stderr


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("cmd", [
    ["scara-vtab-tool", "csv", "{table}", "-o", "{null}"],
    ["scara-vtab-tool", "export-c", "{table}", "-o", "{null}", "--name", "t"],
    ["scara-table-from-profile", "{line}", "-o", "{null}", "--plan", "{null}", "-q"],
], ids=["vtab_csv", "vtab_export_c", "profile"])
def test_dev_null_is_written_into_and_stays_a_device(cmd, variant, table, dev):
    proc = run(*[a.format(table=table, line=task("line"), null=dev["null"]) for a in cmd], variant=variant)
    assert proc.returncode == OK, proc.stderr
    assert is_device(dev["null"], 3)


@pytest.mark.parametrize("variant", VARIANTS)
def test_dev_full_is_reported_and_stays_a_device(variant, table, tmp_path, dev):
    out = tmp_path / "out"
    out.mkdir()
    old = out / "t.vtab"
    old.write_bytes(b"old table")
    proc = run("scara-table-from-profile", task("line"), "-o", old, "--plan", dev["full"], variant=variant)
    assert proc.returncode == IO, proc.stderr
    assert f"{dev['full']}: cannot write: No space left on device" in proc.stderr
    assert is_device(dev["full"], 7)
    assert old.read_bytes() == b"old table", "the table was replaced although its set failed"
    assert sorted(os.listdir(out)) == ["t.vtab"]


def _read_fifo_in_background(fifo):
    got = {}

    def reader():
        with open(fifo, "rb") as f:
            got["data"] = f.read()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    return th, got


def test_fifo_is_written_into_and_stays_a_fifo(table, tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    th, got = _read_fifo_in_background(fifo)
    proc = run("scara-vtab-tool", "csv", table, "-o", fifo)
    th.join(timeout=60)
    assert proc.returncode == OK, proc.stderr
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    ref = run("scara-vtab-tool", "csv", table, "-o", "-", stdout=subprocess.PIPE).stdout
    assert got["data"] == ref
    assert sorted(os.listdir(tmp_path)) == ["pipe.csv"]


def test_symlink_is_written_through_and_stays_a_link(table, tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "t.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to("real/t.csv")
    proc = run("scara-vtab-tool", "csv", table, "-o", link)
    assert proc.returncode == OK, proc.stderr
    assert link.is_symlink() and os.readlink(link) == "real/t.csv"
    assert target.read_text().startswith("t_s,U1_V")
    assert sorted(os.listdir(tmp_path / "real")) == ["t.csv"]


def test_plan_writes_through_a_link_to_dev_null_in_its_set(tmp_path, dev):
    out = tmp_path / "out"
    out.mkdir()
    (out / "table.csv").symlink_to(dev["null"])
    proc = run("scara-plan", task("line"), "-o", out, "--quiet")
    assert proc.returncode == OK, proc.stderr
    assert (out / "table.csv").is_symlink() and is_device(dev["null"], 3)
    assert sorted(os.listdir(out)) == ["plan.json", "table.csv", "table.vtab", "trajectory.csv"]


# ---- output sets: whole or not at all --------------------------------------------------------


def test_failed_plan_write_keeps_the_previous_plan(tmp_path):
    """Issue 12.4: the last file (trajectory.csv, ~300 kB) cannot be written; the old plan
    must stay, all four files, byte for byte."""
    out = tmp_path / "out"
    assert run("scara-plan", task("line"), "-o", out, "--quiet").returncode == OK
    before = snapshot(out)
    proc = run("scara-plan", task("line"), "-o", out, "--quiet", "--grid", "4000",
               preexec_fn=file_limit(100_000))
    assert proc.returncode == IO, proc.stderr
    assert "trajectory.csv: cannot write: File too large" in proc.stderr, proc.stderr
    assert snapshot(out) == before


def test_failed_profile_write_keeps_the_previous_table(tmp_path):
    """Issue 12.4: scara-table-from-profile wrote the table and then failed on --plan."""
    old = tmp_path / "t.vtab"
    old.write_bytes(b"old table")
    proc = run("scara-table-from-profile", task("line"), "-o", old, "--plan", tmp_path / "p.csv",
               preexec_fn=file_limit(200_000))  # the table (14 kB) fits, the plan (1 MB) does not
    assert proc.returncode == IO, proc.stderr
    assert old.read_bytes() == b"old table"
    assert sorted(os.listdir(tmp_path)) == ["t.vtab"]


FULL_DISK_SCRIPT = r"""
set -eu
mnt="$1"; plan="$2"; task="$3"
mount -t tmpfs -o size=1m tmpfs "$mnt"
"$plan" "$task" -o "$mnt/out" --quiet
sha256sum "$mnt"/out/* > "$mnt/../before.sha"
# leave 150 kB: the new plan's temporaries (~360 kB) cannot all fit beside the old plan
avail=$(df --output=avail -B1 "$mnt" | tail -n 1)
head -c $((avail - 150000)) /dev/zero > "$mnt/filler" || true
set +e
"$plan" "$task" -o "$mnt/out" --quiet --grid 4000 2> "$mnt/../stderr"
echo $? > "$mnt/../rc"
set -e
sha256sum "$mnt"/out/* > "$mnt/../after.sha"
ls -A "$mnt/out" > "$mnt/../listing"
"""


def _mount_namespace_prefix():
    """The command prefix that runs a script in a private mount namespace where it may mount
    a tmpfs: plain `unshare -m` as root, a user namespace otherwise; None if neither works."""
    if shutil.which("unshare") is None:
        return None
    for prefix in (["unshare", "-m"], ["unshare", "-r", "-m"]):
        probe = subprocess.run([*prefix, "sh", "-c", "d=$(mktemp -d) && mount -t tmpfs tmpfs $d"],
                               capture_output=True)
        if probe.returncode == 0:
            return prefix
    return None


def test_failed_plan_on_a_full_disk_keeps_the_previous_plan(tmp_path):
    prefix = _mount_namespace_prefix()
    if prefix is None:
        pytest.skip("no mount namespace here (unshare -m / -rm refused): "
                    "test_failed_plan_write_keeps_the_previous_plan covers a failing write")
    (tmp_path / "mnt").mkdir()
    script = tmp_path / "full.sh"
    script.write_text(FULL_DISK_SCRIPT)
    proc = subprocess.run([*prefix, "bash", str(script), str(tmp_path / "mnt"), os.path.join(BIN["host"], "scara-plan"),
                           str(task("line"))], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    rc = int((tmp_path / "rc").read_text())
    err = (tmp_path / "stderr").read_text()
    assert rc == IO, err
    assert "No space left on device" in err, err
    assert (tmp_path / "after.sha").read_text() == (tmp_path / "before.sha").read_text()
    assert sorted((tmp_path / "listing").read_text().split()) == ["plan.json", "table.csv", "table.vtab",
                                                                  "trajectory.csv"]
