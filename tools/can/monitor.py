#!/usr/bin/env python3
"""monitor.py: decode SCARA drive CAN traffic with the DBC, live or from a log.

    monitor.py --if vcan0                 live
    monitor.py --log run.log [--strict]   a candump -L / .asc / .blf log (python-can LogReader)
    monitor.py --log run.log --summary    counts per message and state changes only

--strict exits 1 if any frame does not decode (unknown id, wrong length, bad multiplexer).
"""
import argparse
import collections
import sys
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scara_canlib as lib  # noqa: E402


def decode(db, msg):
    if msg.is_error_frame:
        return "ERROR_FRAME", {"class": hex(msg.arbitration_id)}
    m = db.get_message_by_frame_id(msg.arbitration_id)  # KeyError: unknown id
    if msg.is_extended_id or msg.is_remote_frame:
        raise ValueError("EFF/RTR frame on a protocol id")
    return m.name, m.decode(msg.data, decode_choices=True, allow_excess=False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--if", dest="iface")
    ap.add_argument("--log")
    ap.add_argument("--strict", action="store_true")
    ap.add_argument("--summary", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()
    db = lib.load_dbc()
    src = can.LogReader(a.log) if a.log else can.Bus(interface="socketcan", channel=a.iface)
    counts, bad, total = collections.Counter(), 0, 0
    try:
        for msg in src:
            total += 1
            try:
                name, sig = decode(db, msg)
            except (KeyError, ValueError) as e:
                bad += 1
                print(f"{msg.timestamp:.6f} UNDECODED {msg.arbitration_id:03X}#{msg.data.hex()} ({e})")
                continue
            counts[name] += 1
            if not (a.summary or a.quiet):
                body = " ".join(f"{k}={v}" for k, v in sig.items())
                print(f"{msg.timestamp:.6f} {msg.arbitration_id:03X} {name} {body}")
    except KeyboardInterrupt:
        pass
    if a.summary or a.log:
        for k, v in sorted(counts.items()):
            print(f"  {k:12s} {v}", file=sys.stderr)
        print(f"monitor.py: {total} frames, {bad} undecoded", file=sys.stderr)
    return 1 if (a.strict and (bad or total == 0)) else 0


if __name__ == "__main__":
    sys.exit(main())
