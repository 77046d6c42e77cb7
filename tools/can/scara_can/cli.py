"""What the scara-can programs share: python-can's bus options, usage errors with exit code 1,
and one-line messages instead of tracebacks."""

from __future__ import annotations

import argparse
import os
import stat
import sys
import tempfile
from pathlib import Path

import can
import can.cli

# The exit codes of every scara-* program (tools/cli/cli_exit.h; tests/py/test_can_cli.py
# checks these are its values).
EXIT_OK = 0
EXIT_USAGE = 1
EXIT_INVALID_INPUT = 2  # a table is invalid
EXIT_IO = 6             # a file could not be read or written
EXIT_NO_NODE = 8
EXIT_TIMEOUT = 9
EXIT_BUS = 10           # the CAN interface or bus (no interface, bus-off, TX failure)
EXIT_REJECTED = 11
EXIT_FAULT = 12
EXIT_MISMATCH = 13
EXIT_INTERRUPTED = 130


class Fail(Exception):
    """A failure the program reports in one line and exits with `code` for."""

    def __init__(self, code: int, why: str):
        super().__init__(why)
        self.code = code


class Parser(argparse.ArgumentParser):
    """argparse, but a bad command line exits 1 (argparse's 2 means an invalid input here)."""

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: {message}\n")


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """python-can's own bus options (-i/--interface, -c/--channel, -b/--bitrate, --bus-kwargs
    ...); what is not given comes from python-can's configuration (~/.canrc, CAN_INTERFACE,
    CAN_CHANNEL)."""
    can.cli.add_bus_arguments(parser)


def open_bus(prog: str, ns: argparse.Namespace, **kwargs) -> can.BusABC:
    """The bus the options name, or Fail(EXIT_BUS) saying why it could not be opened."""
    try:
        return can.cli.create_bus_from_namespace(ns, **kwargs)
    except argparse.ArgumentError as e:
        cause = e.__cause__ if e.__cause__ is not None else e
        where = ", ".join(f"{k} {getattr(ns, k)}" for k in ("interface", "channel") if k in ns)
        raise Fail(EXIT_BUS, f"cannot open the CAN bus ({where or 'python-can configuration'}): "
                             f"{cause}") from None
    except (can.CanError, OSError, ValueError) as e:
        raise Fail(EXIT_BUS, f"cannot open the CAN bus: {e}") from None


def run(prog: str, main_fn) -> int:
    """Call main_fn(); a Fail, an OS error or Ctrl-C becomes one line on stderr and an exit
    code, never a traceback."""
    try:
        return main_fn()
    except Fail as f:
        print(f"{prog}: {f}", file=sys.stderr)
        return f.code
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return EXIT_IO


def write_output(path, content) -> None:
    """Write a program's output file (str or bytes) whole or not at all: a regular file (or a new one) is
    replaced atomically (a temporary beside it, fsync, rename); a special file (/dev/null, a
    FIFO) is written into, never replaced; "-" is stdout. Fail(EXIT_IO) says what failed."""
    data = content.encode() if isinstance(content, str) else bytes(content)
    if str(path) == "-":
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        return
    p = Path(path)
    try:
        if p.exists() and not stat.S_ISREG(p.stat().st_mode):
            with open(p, "wb") as f:
                f.write(data)
            return
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=p.name + ".tmp.")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as e:
        raise Fail(EXIT_IO, f"{path}: cannot write: {e.strerror or e}") from None
