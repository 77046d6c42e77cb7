#!/usr/bin/env python3
"""impostor.py -c vcan0 --ready FILE [--seconds 3]: issue 12 item 2 on a real bus. Follows the
real host's heartbeats and, once they stop, goes on sending HOST_HB with the next sequence
numbers (and HostToken 0, which no host run uses) for --seconds. A drive bound to the run that
armed it must fault anyway. FILE is created once the bus is open; without a host within 60 s
it gives up (exit 1)."""
import argparse
import time
from pathlib import Path

import can
import cantools

REPO = Path(__file__).resolve().parents[2]
ap = argparse.ArgumentParser()
ap.add_argument("-c", "--channel", default="vcan0")
ap.add_argument("--seconds", type=float, default=3.0)
ap.add_argument("--ready", required=True)
a = ap.parse_args()
hb = cantools.database.load_file(str(REPO / "firmware/protocol/scara_can.dbc")).get_message_by_name(
    "HOST_HB")
seq, last_real, sent = None, None, 0
give_up = time.monotonic() + 60.0
with can.Bus(interface="socketcan", channel=a.channel,
             can_filters=[{"can_id": hb.frame_id, "can_mask": 0x7FF}]) as bus:
    Path(a.ready).touch()
    while True:
        m = bus.recv(0.005)
        now = time.monotonic()
        if m is not None and not m.is_error_frame:
            s = hb.decode(m.data, decode_choices=False)
            if s["HostToken"] != 0:
                seq, last_real = s["HostSeq"], now
        if last_real is None:
            if now > give_up:
                raise SystemExit("impostor: no host heartbeat within 60 s")
            continue
        if now - last_real < 0.03:
            continue  # the real host is still there
        if now - last_real > a.seconds:
            break
        seq = (seq + 1) & 0xFF
        bus.send(can.Message(arbitration_id=hb.frame_id, is_extended_id=False,
                             data=hb.encode({"HostState": "RUN", "HostSeq": seq, "HostToken": 0})))
        sent += 1
        time.sleep(0.01)
print(f"impostor: {sent} heartbeats sent after the host went quiet")
