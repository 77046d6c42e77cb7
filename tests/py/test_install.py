"""`make install DESTDIR=...` (issue 13 item 7): what lands where, and that it is usable.

Two tiny programs are built against the installed headers and libraries with nothing but
`pkg-config --cflags --libs` from the DESTDIR (PKG_CONFIG_SYSROOT_DIR, the standard way to use
a staged install): one on the core alone (scara-core: libm only) and one on the host library
(scara: task reader, planner, simulation). They run and print values checked here against
independent figures: CRC-32C("123456789") = 0xE3069283 (the check value of the Castagnoli
CRC, RFC 3720), and the line task's path length |p1 - p0| computed in Python. The installed
Python reference's console script re-checks a real plan. The shared libraries (libscara.so,
libscara_cosim.so: what the Python binding links) are installed with their soname links, and a
program linked against them loads them from the install and reports the build that was made
(scara_version_str, the Makefile's print-build-id).
"""

import json
import math
import os
import subprocess
import sys

import pytest

from conftest import ROOT, TASK_DIR

PREFIX = "/usr"
INSTALL_TIMEOUT = 600  # s: make builds whatever is missing first

CORE_PROGRAM = r"""
#include <stdio.h>
#include "scara_crc32c.h"
#include "scara_status.h"
int main(void)
{
    unsigned c = (unsigned)scara_crc32c(0u, "123456789", 9);
    printf("%08X %s\n", c, scara_status_str(SCARA_E_CRC));
    return 0;
}
"""

HOST_PROGRAM = r"""
#include <stdio.h>
#include "scara_kin.h"
#include "scara_plan.h"
#include "scara_sim.h"
#include "scara_task.h"
static scara_task_t task;
int main(int argc, char **argv)
{
    scara_task_error_t err;
    if (argc != 2 || scara_task_load_file(argv[1], &task, &err) != SCARA_OK)
    {
        return 2;
    }
    scara_jpath_t jp;
    scara_real_t where = 0;
    scara_status_t st = scara_jpath_init(&jp, &task.problem.robot, &task.problem.path, &where);
    /* the planner and the simulator linked in: their external libraries must resolve */
    void (*volatile plan)(void) = (void (*)(void))scara_plan_solve;
    void (*volatile sim)(void) = (void (*)(void))scara_sim_run;
    printf("%u %.17g %s %d\n", task.problem.robot.n_joints, (double)task.problem.path.gamma_f,
           scara_status_str(st), plan != NULL && sim != NULL);
    return 0;
}
"""


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    dest = tmp_path_factory.mktemp("destdir")
    proc = subprocess.run(["make", "--no-print-directory", "install", f"DESTDIR={dest}", f"PREFIX={PREFIX}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=INSTALL_TIMEOUT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return dest


def pkg_config(staged, *args):
    env = dict(os.environ, PKG_CONFIG_SYSROOT_DIR=str(staged),
               PKG_CONFIG_PATH=str(staged / PREFIX.lstrip("/") / "lib" / "pkgconfig"))
    proc = subprocess.run(["pkg-config", *args], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def libdir(staged):
    return staged / PREFIX.lstrip("/") / "lib"


def build_and_run(staged, tmp_path, source, package, *args):
    src = tmp_path / "prog.c"
    src.write_text(source)
    exe = tmp_path / "prog"
    flags = pkg_config(staged, "--cflags", "--libs", package)
    cc = subprocess.run(["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", str(src), "-o", str(exe), *flags],
                        capture_output=True, text=True)
    assert cc.returncode == 0, f"{' '.join(flags)}\n{cc.stderr}"
    # with libscara.so installed beside libscara.a the linker takes the shared one: the staged
    # lib/ on the loader's path, as for an install into a folder the loader does not search
    run = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, timeout=60,
                         env=dict(os.environ, LD_LIBRARY_PATH=str(libdir(staged))))
    assert run.returncode == 0, run.stderr
    return run.stdout.split(" ", 1) if package == "scara-core" else run.stdout.split()


def test_install_puts_libraries_headers_programs_and_pc_files_in_place(staged):
    root = staged / PREFIX.lstrip("/")
    assert {p.name for p in (root / "lib").glob("*.a")} == {"libscara.a", "libscara_core.a", "libscara_cosim.a"}
    assert {p.name for p in (root / "lib" / "pkgconfig").iterdir()} == {"scara.pc", "scara-core.pc"}
    headers = {p.name for p in (root / "include" / "scara").iterdir()}
    assert {"scara_status.h", "scara_kin.h", "scara_vtab.h", "scara_task.h", "scara_plan.h", "scara_sim.h",
            "scara_version.h", "scara_cosim.h"} <= headers
    programs = {p.name for p in (root / "bin").iterdir()}
    assert {"scara-plan", "scara-info", "scara-sim", "scara-vtab-tool", "scara-task-check",
            "scara-ref-plancheck", "scara-ref-task"} <= programs
    assert not any(p.startswith("scara-bench") for p in programs), "a benchmark program was installed"
    for p in programs:
        assert os.access(root / "bin" / p, os.X_OK), p


def test_core_library_builds_with_libm_only_and_runs(staged, tmp_path):
    libs = pkg_config(staged, "--libs", "scara-core")
    assert [f for f in libs if f.startswith("-l")] == ["-lscara_core", "-lm"]
    crc, status = build_and_run(staged, tmp_path, CORE_PROGRAM, "scara-core")
    assert crc == "E3069283"
    assert status.strip() == "checksum mismatch"


def test_host_library_builds_with_pkg_config_and_runs(staged, tmp_path):
    task = TASK_DIR / "line.json"
    n, gamma_f, *status = build_and_run(staged, tmp_path, HOST_PROGRAM, "scara", task)
    path = json.loads(task.read_text())["path"]
    length = math.dist(path["p0"], path["p1"])  # a line's gamma is its arc length
    assert n == "2"
    assert float(gamma_f) == pytest.approx(length, rel=1e-12)  # both sqrt of the same sum: to rounding
    assert status == ["ok", "1"]


def test_installed_reference_checks_a_real_plan(staged, planned):
    root = staged / PREFIX.lstrip("/")
    script = root / "bin" / "scara-ref-plancheck"
    assert script.read_text().splitlines()[0] == "#!/usr/bin/python3"  # the Makefile's INSTALL_PYTHON
    site = next((root / "lib").glob("python3.*/dist-packages"))
    # run with the venv's interpreter (it has numpy), on the installed package only
    env = dict(os.environ, PYTHONPATH=str(site))
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, env=env)
    assert proc.returncode == 0 and "outdir" in proc.stdout, proc.stderr
    proc = subprocess.run([sys.executable, str(script), str(TASK_DIR / "line.json"), str(planned("line"))],
                          capture_output=True, text=True, env=env, timeout=300, cwd=staged)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "verdict: PASS" in proc.stdout
    found = subprocess.run([sys.executable, "-c", "import scara_ref; print(scara_ref.__file__)"],
                           capture_output=True, text=True, env=env, cwd=staged)
    assert found.stdout.startswith(str(site)), found.stdout


VERSION_PROGRAM = r"""
#include <stdio.h>
#include "scara_cosim.h"
#include "scara_version.h"
int main(void)
{
    /* the co-simulation linked in: libscara_cosim.so and, through it, libscara.so resolve */
    void (*volatile run)(void) = (void (*)(void))scara_cosim_run;
    printf("%s %d\n", scara_version_str(), run != NULL);
    return 0;
}
"""


def _make_var(target):
    proc = subprocess.run(["make", "-s", "--no-print-directory", target], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_install_puts_the_shared_libraries_with_their_soname_links(staged):
    release = _make_var("print-build-id").split("+")[0]
    major_minor = release.rsplit(".", 1)[0]
    for name in ("libscara", "libscara_cosim"):
        real = libdir(staged) / f"{name}.so.{release}"
        assert real.is_file() and not real.is_symlink() and os.access(real, os.X_OK)
        assert os.readlink(libdir(staged) / f"{name}.so.{major_minor}") == real.name
        assert os.readlink(libdir(staged) / f"{name}.so") == f"{name}.so.{major_minor}"
        dyn = subprocess.run(["readelf", "-d", str(real)], capture_output=True, text=True, check=True).stdout
        assert f"Library soname: [{name}.so.{major_minor}]" in dyn
    cosim = subprocess.run(["readelf", "-d", str(libdir(staged) / "libscara_cosim.so")], capture_output=True,
                           text=True, check=True).stdout
    assert "Shared library: [libscara.so." + major_minor + "]" in cosim and "[$ORIGIN]" in cosim


def test_a_program_on_the_installed_shared_libraries_reports_this_build(staged, tmp_path):
    src, exe = tmp_path / "prog.c", tmp_path / "prog"
    src.write_text(VERSION_PROGRAM)
    flags = pkg_config(staged, "--cflags", "--libs", "scara")
    cc = subprocess.run(["gcc", "-std=c11", "-Wall", "-Wextra", "-Werror", str(src), "-o", str(exe),
                         f"-L{libdir(staged)}", "-lscara_cosim", *flags], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    env = dict(os.environ, LD_LIBRARY_PATH=str(libdir(staged)))
    run = subprocess.run([str(exe)], capture_output=True, text=True, env=env, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == [_make_var("print-build-id"), "1"]
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True, env=env, check=True).stdout
    for name in ("libscara.so", "libscara_cosim.so"):
        (line,) = [ln for ln in ldd.splitlines() if ln.strip().startswith(name)]
        assert str(libdir(staged)) in line, ldd
