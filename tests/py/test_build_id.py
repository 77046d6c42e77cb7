"""The build identity (`make print-build-id`, compiled into scara_version_str()) covers every C
source and header that goes into what `make install` ships (libscara.{a,so}, libscara_cosim.{a,so}:
tools/cosim with the drive cores; the programs of tools/cli, scara-stream with the host engine,
scara-drive with the Linux port), and nothing else.

The changes are made in a copy of the checkout's files (the Makefile run there), never in the
checkout itself."""

import re
import shutil
import subprocess

import pytest

from conftest import ROOT

MAKE_TIMEOUT = 120  # s: print-build-id only reads the Makefiles and hashes ~80 files


def _make(root, *args):
    proc = subprocess.run(["make", "-s", "--no-print-directory", "-C", str(root), *args], capture_output=True,
                          text=True, timeout=MAKE_TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _build_id(root):
    out = _make(root, "print-build-id").strip()
    assert re.fullmatch(r"\d+\.\d+\.\d+\+[0-9a-f]{16}", out), out
    return out


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A copy of the checkout's tracked files as they are in the working tree."""
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True).stdout
    dst = tmp_path_factory.mktemp("tree")
    for rel in filter(None, files.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    return dst


def _one_file(tree, folder):
    (path,) = sorted(p for p in (tree / folder).iterdir() if p.suffix in (".c", ".h"))[:1]
    return path


# Every folder whose sources are linked into a shipped library or program (firmware/firmware.mk,
# the Makefile's shared libraries and programs).
SHIPPED = ["lib/core", "lib/vtab", "lib/task", "lib/plan", "lib/sim", "tools/cli", "tools/cosim", "firmware/core",
           "firmware/host", "firmware/protocol", "firmware/protocol/generated", "firmware/port/linux"]
# Built, but not into anything shipped: the test suites, the benchmark of the drive tick and its fake port, the
# Cortex-M image (which has no scara_version_str), and prose.
NOT_SHIPPED = ["tests/unit/support.c", "tests/firmware/fw_sim.c", "firmware/bench/tick_bench.c",
               "firmware/port/fake/fw_fake_port.c",
               "firmware/port/cortexm/main.c", "README.md"]


def _build_id_with_one_more_line(tree, path):
    """The identity while path has one more line (a comment); path is restored after."""
    text = path.read_bytes()
    try:
        path.write_bytes(text + b"\n/* one more line */\n")
        return _build_id(tree)
    finally:
        path.write_bytes(text)


@pytest.mark.parametrize("folder", SHIPPED)
def test_build_id_changes_when_a_file_of_a_shipped_folder_changes(tree, folder):
    path = _one_file(tree, folder)
    before, changed = _build_id(tree), _build_id_with_one_more_line(tree, path)
    assert changed != before, f"{path.relative_to(tree)} changed and the identity did not"
    assert _build_id(tree) == before  # the same sources again, the same identity


@pytest.mark.parametrize("rel", NOT_SHIPPED)
def test_build_id_stays_when_a_file_outside_the_shipped_build_changes(tree, rel):
    path = tree / rel
    before, after = _build_id(tree), _build_id_with_one_more_line(tree, path)
    assert after == before


def test_build_id_files_include_every_source_make_install_compiles(tmp_path):
    """The C files `make install` compiles (a dry run into an empty build folder: nothing is
    built or installed) are all among the files the identity hashes, and so is at least one
    file of each SHIPPED folder (the parametrised tests above change one of those)."""
    dry = _make(ROOT, "-n", f"BUILD={tmp_path / 'build'}", f"DESTDIR={tmp_path / 'stage'}", "install")
    compiled = set(re.findall(r" -c (\S+\.c)\b", dry))
    assert len(compiled) > 40, dry[-3000:]  # the library alone is more than 30 files
    hashed = set(_make(ROOT, "--eval", "print-id-files: ; @echo $(BUILD_ID_FILES)", "print-id-files").split())
    assert compiled <= hashed, sorted(compiled - hashed)
    # the folders compiled from are SHIPPED (firmware/protocol has headers only)
    assert {c.rsplit("/", 1)[0] for c in compiled} == set(SHIPPED) - {"firmware/protocol"}
    assert not (tmp_path / "build").exists() and not (tmp_path / "stage").exists()
