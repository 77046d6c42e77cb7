"""Shared pytest fixtures: paths, the ctypes probe of the C library, the shipped tasks, and
the plans of the shipped tasks (each planned once per pytest run, shared by every test)."""

import ctypes
import os
import pathlib
import stat
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BUILD = ROOT / "build"
TASKS = sorted((ROOT / "tools" / "tasks").glob("*.json"))
REPORTS = BUILD / "test-logs"
TASK_DIR = ROOT / "tools" / "tasks"
PLAN = BUILD / "bin" / "scara-plan"
PLAN_TIMEOUT = 600  # s per planning: a hung optimiser fails the test instead of the session


def fail_on_call(monkeypatch, owner, name, n):
    """Patch owner.name so that its n-th call raises ENOSPC (a full disk) and the others run the
    real function; returns the list of every call's arguments, which grows as it is called."""
    real, calls = getattr(owner, name), []

    def failing(*args):
        calls.append(args)
        if len(calls) == n:
            raise OSError(28, "No space left on device")
        return real(*args)

    monkeypatch.setattr(owner, name, failing)
    return calls


def run_plan(task_file, outdir, *args):
    """scara-plan TASK -o OUTDIR --quiet ARGS..., as a CompletedProcess."""
    if not PLAN.exists():
        pytest.fail(f"{PLAN} missing: run `make all`")
    return subprocess.run([str(PLAN), str(task_file), "-o", str(outdir), "--quiet", *map(str, args)],
                          capture_output=True, text=True, timeout=PLAN_TIMEOUT)


class PlanCache:
    """Plans made once per pytest run: get(task_name, *args) -> (outdir, CompletedProcess).
    The folders are shared: a test that writes beside a plan copies it first."""

    def __init__(self, root):
        self.root, self.made = root, {}

    def get(self, name, *args):
        key = (name, *map(str, args))
        if key not in self.made:
            outdir = self.root / "_".join([name, *(str(a).strip("-") for a in args)])
            self.made[key] = (outdir, run_plan(TASK_DIR / f"{name}.json", outdir, *args))
        return self.made[key]


@pytest.fixture(scope="session")
def plans(tmp_path_factory):
    """plans(name, *args) -> (outdir, CompletedProcess): scara-plan of tools/tasks/NAME.json."""
    cache = PlanCache(tmp_path_factory.mktemp("plans"))
    return cache.get


@pytest.fixture(scope="session")
def planned(plans):
    """planned(name, *args) -> outdir of a plan that succeeded (the test fails otherwise)."""

    def get(name, *args):
        outdir, proc = plans(name, *args)
        assert proc.returncode == 0, f"scara-plan {name} {' '.join(map(str, args))} exited {proc.returncode}: {proc.stderr}"
        return outdir

    return get


class Probe:
    """The C library through tests/shim/scara_probe.c (layouts documented there)."""

    EVAL_FIELDS = ("r", "q", "qd", "qdd", "qddd", "tau", "tau_dot", "I", "dI", "U")

    def __init__(self, lib, task_file):
        err = ctypes.create_string_buffer(512)
        self.lib = lib
        self.handle = lib.probe_open(str(task_file).encode(), err, len(err))
        if not self.handle:
            raise ValueError(err.value.decode())
        self.n = lib.probe_n_joints(self.handle)
        self.gamma_f = lib.probe_gamma_f(self.handle)
        where = ctypes.c_double()
        self.jpath_status = lib.probe_jpath_status(self.handle, ctypes.byref(where))
        self.fail_gamma = where.value

    def close(self):
        self.lib.probe_close(self.handle)

    @staticmethod
    def _ptr(a):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def eval(self, x):
        x = np.ascontiguousarray(x, dtype=float)
        out = np.zeros((len(x), 30))
        status = np.zeros(len(x), dtype=np.int32)
        self.lib.probe_eval(self.handle, len(x), self._ptr(x), self._ptr(out),
                            status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        res = {name: out[:, 3 * i:3 * i + 3][:, : (3 if name == "r" else self.n)]
               for i, name in enumerate(self.EVAL_FIELDS)}
        return res, status

    def geom(self, gamma):
        gamma = np.ascontiguousarray(gamma, dtype=float)
        out = np.zeros((len(gamma), 30))
        status = np.zeros(len(gamma), dtype=np.int32)
        self.lib.probe_geom(self.handle, len(gamma), self._ptr(gamma), self._ptr(out),
                            status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        r = out[:, :15].reshape(-1, 5, 3).transpose(1, 0, 2)
        q = out[:, 15:].reshape(-1, 5, 3).transpose(1, 0, 2)[:, :, : self.n]
        return r, q, status

    def joint(self, q, qd, qdd, qddd):
        def pad(a):
            b = np.zeros((len(a), 3))
            b[:, : a.shape[1]] = a
            return np.ascontiguousarray(b)

        q, qd, qdd, qddd = (pad(a) for a in (q, qd, qdd, qddd))
        out = np.zeros((len(q), 34))
        self.lib.probe_joint(self.handle, len(q), self._ptr(q), self._ptr(qd), self._ptr(qdd),
                             self._ptr(qddd), self._ptr(out))
        n = self.n
        return {
            "tau": out[:, 0:n], "tau_dot": out[:, 3:3 + n],
            "mass": out[:, 6:15].reshape(-1, 3, 3)[:, :n, :n], "bias": out[:, 15:15 + n],
            "tau_f": out[:, 18:18 + n], "tau_f_dot": out[:, 21:21 + n],
            "F": out[:, 24:26], "F_dot": out[:, 26:28],
            "tau_ext": out[:, 28:28 + n], "tau_ext_dot": out[:, 31:31 + n],
        }


def load_probe_lib():
    so = BUILD / "lib" / "libscara_probe.so"
    if not so.exists():
        pytest.fail(f"{so} missing: run `make test` (it builds the probe library)")
    lib = ctypes.CDLL(str(so))
    lib.probe_open.restype = ctypes.c_void_p
    lib.probe_open.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int]
    for name in ("probe_n_joints", "probe_jpath_status", "probe_eval", "probe_grad", "probe_geom"):
        getattr(lib, name).restype = ctypes.c_int
    lib.probe_gamma_f.restype = ctypes.c_double
    for name in ("probe_n_joints", "probe_gamma_f", "probe_close", "probe_jpath_status", "probe_eval",
                 "probe_grad", "probe_geom", "probe_joint"):
        getattr(lib, name).argtypes = None
    lib.probe_n_joints.argtypes = [ctypes.c_void_p]
    lib.probe_gamma_f.argtypes = [ctypes.c_void_p]
    lib.probe_close.argtypes = [ctypes.c_void_p]
    lib.probe_jpath_status.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)]
    dp = ctypes.POINTER(ctypes.c_double)
    ip = ctypes.POINTER(ctypes.c_int)
    lib.probe_eval.argtypes = [ctypes.c_void_p, ctypes.c_int, dp, dp, ip]
    lib.probe_grad.argtypes = [ctypes.c_void_p, ctypes.c_int, dp, dp]
    lib.probe_geom.argtypes = [ctypes.c_void_p, ctypes.c_int, dp, dp, ip]
    lib.probe_joint.argtypes = [ctypes.c_void_p, ctypes.c_int, dp, dp, dp, dp, dp]
    lib.probe_joint.restype = None
    return lib


@pytest.fixture(scope="session")
def probe_lib():
    return load_probe_lib()


@pytest.fixture()
def probe_factory(probe_lib):
    opened = []

    def make(task_file):
        p = Probe(probe_lib, task_file)
        opened.append(p)
        return p

    yield make
    for p in opened:
        p.close()


@pytest.fixture()
def dev(tmp_path):
    """Character devices to write into: as root, private nodes made with mknod (a program that
    renamed over its target would then break only this test's node, never the system's
    /dev/null); otherwise the system's /dev/null and /dev/full, which a user cannot replace."""
    if os.geteuid() != 0:
        return {"null": "/dev/null", "full": "/dev/full"}
    d = tmp_path / "dev"
    d.mkdir()
    nodes = {}
    for name, minor in (("null", 3), ("full", 7)):
        os.mknod(d / name, 0o666 | stat.S_IFCHR, os.makedev(1, minor))
        nodes[name] = str(d / name)
    return nodes


def is_device(path, minor):
    st = os.lstat(path)
    return stat.S_ISCHR(st.st_mode) and os.major(st.st_rdev) == 1 and os.minor(st.st_rdev) == minor
