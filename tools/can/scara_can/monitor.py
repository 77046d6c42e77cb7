"""scara-can-monitor: decode SCARA drive CAN traffic with the DBC, live or from a log.

    scara-can-monitor -i socketcan -c vcan0        live (python-can's bus options)
    scara-can-monitor --log run.log [--strict]     any python-can log (.log candump -L, .asc, .blf)
    scara-can-monitor --log run.log --summary      counts per message only

--strict exits 1 if any frame does not decode (unknown id, wrong length, bad multiplexer) or
the log is empty.
"""

from __future__ import annotations

import collections
import sys

import can

from . import cli
from .cli import Fail
from .protocol import load_dbc

PROG = "scara-can-monitor"


def decode(db, msg):
    if msg.is_error_frame:
        return "ERROR_FRAME", {"class": hex(msg.arbitration_id)}
    if msg.is_extended_id or msg.is_remote_frame:
        raise ValueError("EFF/RTR frame on a protocol id")
    m = db.get_message_by_frame_id(msg.arbitration_id)  # KeyError: unknown id
    return m.name, m.decode(msg.data, decode_choices=True, allow_excess=False)


def main(argv=None):
    ap = cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("--log", help="read a log file instead of a live bus")
    ap.add_argument("--strict", action="store_true")
    ap.add_argument("--summary", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    cli.add_bus_arguments(ap)
    a = ap.parse_args(argv)

    def go():
        db = load_dbc()
        if a.log:
            try:
                src = can.LogReader(a.log)
            except (OSError, ValueError) as e:
                raise Fail(cli.EXIT_IO, f"{a.log}: {e}") from None
        else:
            src = cli.open_bus(PROG, a)
        counts, bad, total = collections.Counter(), 0, 0
        try:
            for msg in src:
                total += 1
                try:
                    name, sig = decode(db, msg)
                except (KeyError, ValueError) as e:
                    bad += 1
                    print(f"{msg.timestamp:.6f} UNDECODED {msg.arbitration_id:03X}#"
                          f"{msg.data.hex()} ({e})")
                    continue
                counts[name] += 1
                if not (a.summary or a.quiet):
                    body = " ".join(f"{k}={v}" for k, v in sig.items())
                    print(f"{msg.timestamp:.6f} {msg.arbitration_id:03X} {name} {body}")
        except KeyboardInterrupt:
            pass
        finally:
            if not a.log:
                src.shutdown()
        if a.summary or a.log:
            for k, v in sorted(counts.items()):
                print(f"  {k:12s} {v}", file=sys.stderr)
            print(f"{PROG}: {total} frames, {bad} undecoded", file=sys.stderr)
        return 1 if (a.strict and (bad or total == 0)) else 0

    return cli.run(PROG, go)


if __name__ == "__main__":
    sys.exit(main())
