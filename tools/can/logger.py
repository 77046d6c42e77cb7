#!/usr/bin/env python3
"""logger.py: log a CAN bus to files through python-can (format chosen by suffix).

    logger.py --if vcan0 -o run.log [-o run.asc -o run.blf] [--duration S]

.log is the can-utils candump -L format (replayable with canplayer, decodable with
monitor.py); .asc and .blf are Vector formats written by python-can's writers.
"""
import argparse
import signal
import sys
import time

import can

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--if", dest="iface", default="vcan0")
ap.add_argument("-o", "--out", action="append", required=True)
ap.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: until SIGINT)")
a = ap.parse_args()
stop = False


def _stop(*_):
    global stop
    stop = True


signal.signal(signal.SIGINT, _stop)
signal.signal(signal.SIGTERM, _stop)
n = 0
with can.Bus(interface="socketcan", channel=a.iface, receive_own_messages=True) as bus:
    writers = [can.Logger(p) for p in a.out]
    end = time.monotonic() + a.duration if a.duration > 0 else None
    while not stop and (end is None or time.monotonic() < end):
        m = bus.recv(0.1)
        if m is not None:
            n += 1
            for w in writers:
                w.on_message_received(m)
    for w in writers:
        w.stop()
print(f"logger.py: {n} frames to {', '.join(a.out)}", file=sys.stderr)
