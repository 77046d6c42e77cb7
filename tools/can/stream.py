#!/usr/bin/env python3
"""stream.py: the Python streamer (python-can Bus API + the DBC through cantools).

    stream.py TABLE.vtab --if vcan0 --nodes 1[,2] [--window 32] [--report FILE.json]

Speaks the same protocol as scara-stream (firmware/protocol/README.md) so that the C drive
can be driven from Python: QUERY -> BEGIN -> windowed DATA (go-back-N on NACK, ACK_REQ on
silence) -> COMMIT/LOADED -> ARM -> broadcast START -> DONE(played CRC) == table CRC.
The host heartbeat is sent from this loop (never BCM), ENOBUFS is caught and retried.
Exit codes as scara-stream: 0 ok, 3 no node, 4 rejected, 5 timeout, 6 bus, 7 fault, 8 CRC.
"""
from __future__ import annotations

import argparse
import errno
import json
import sys
import time
from pathlib import Path

import can

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scara_canlib as lib  # noqa: E402


class Fail(Exception):
    def __init__(self, code, why):
        super().__init__(why)
        self.code = code


class Streamer:
    def __init__(self, bus, db, nodes, joints, path, window=32):
        self.bus, self.db, self.window = bus, db, window
        self.nodes = []
        for n, j in zip(nodes, joints):
            blob, crc, hdr = lib.joint_blob(path, j)
            self.nodes.append(dict(node=n, joint=j, blob=blob, crc=crc, n=hdr["n_samples"],
                                   segs=(len(blob) + 5) // 6, sid=(int(time.time()) + n) % 200 + 1,
                                   acked=0, next=0, credits=2, state=None, played=None,
                                   data_frames=0, resent=0))
        self.period = hdr["period_ns"] / 1e9
        self.seq = 0
        self.last_hb = 0.0
        self.enobufs = 0

    # -- sending --------------------------------------------------------------------------
    def send(self, name, **sig):
        m = self.db.get_message_by_name(name)
        data = m.encode(sig, strict=True, padding=True)
        msg = can.Message(arbitration_id=m.frame_id, data=data, is_extended_id=False)
        deadline = time.monotonic() + 1.0
        while True:
            try:
                self.bus.send(msg, timeout=0.01)
                return
            except can.CanOperationError as e:  # python-can #2004: ENOBUFS is not retried
                if e.error_code != errno.ENOBUFS or time.monotonic() > deadline:
                    raise Fail(6, f"send failed: {e}") from e
                self.enobufs += 1
                time.sleep(0.0005)

    def ctrl(self, nd, op, **sig):
        base = dict(Opcode=op, Sid=nd["sid"] if nd else 0)
        base.update(sig)
        self.send(f"CTRL_N{nd['node']}" if nd else "CTRL_ALL", **base)

    def heartbeat(self):
        now = time.monotonic()
        if now - self.last_hb >= 0.02:
            self.send("HOST_HB", HostState=0, HostSeq=self.seq & 0xFF)
            self.seq += 1
            self.last_hb = now

    # -- receiving ------------------------------------------------------------------------
    def pump(self, timeout=0.001):
        """Receive for up to timeout s; return decoded (node, name, signals) tuples."""
        self.heartbeat()
        out = []
        msg = self.bus.recv(timeout)
        while msg is not None:
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id):
                try:
                    m = self.db.get_message_by_frame_id(msg.arbitration_id)
                    sig = m.decode(msg.data, decode_choices=False, allow_excess=False)
                    out.append((msg.arbitration_id & 0x7F, m.name.split("_N")[0], sig))
                except (KeyError, ValueError):
                    pass
            elif msg.is_error_frame and msg.arbitration_id & 0x40:
                raise Fail(6, "bus-off")
            msg = self.bus.recv(0)
        return out

    def node(self, n):
        return next((x for x in self.nodes if x["node"] == n), None)

    def wait(self, pred, timeout, what, code=5):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for n, name, sig in self.pump():
                nd = self.node(n)
                if nd is None:
                    continue
                if name == "HB":
                    nd["state"] = sig["State"]
                    if sig["State"] == 7 and what != "info":
                        raise Fail(7, f"node {n} in FAULT 0x{sig['Fault']:04x}")
                if name == "STATUS" and sig["Kind"] == 126 and what != "info":
                    if sig["ErrCode"] not in (11,):  # NOT_ALIVE: retried
                        raise Fail(4 if sig["ErrCode"] in (3, 6, 7, 8) else 7,
                                   f"node {n} ERR {sig['ErrCode']} detail {sig['ErrDetail']}")
                if pred(nd, name, sig):
                    return nd, sig
        raise Fail(code, f"timeout waiting for {what}")

    # -- protocol -------------------------------------------------------------------------
    def upload(self, nd):
        self.ctrl(nd, 16, BeginLen=len(nd["blob"]), BeginWindow=self.window, BeginJoint=nd["joint"])
        _, sig = self.wait(lambda x, nm, s: x is nd and nm == "STATUS" and s["Kind"] == 1
                           and s["AckSid"] == nd["sid"], 0.5, "BEGIN ack")
        nd["credits"] = max(2, sig["AckCredits"])
        last_progress, high = time.monotonic(), 0
        while nd["acked"] < nd["segs"]:
            while nd["next"] < nd["segs"] and nd["next"] - nd["acked"] < nd["credits"]:
                s = nd["next"]
                chunk = nd["blob"][6 * s:6 * s + 6].ljust(6, b"\0")
                self.send(f"DATA_N{nd['node']}", Seg=s, Tag=nd["sid"] & 3,
                          Data=int.from_bytes(chunk, "little"))
                nd["data_frames"] += 1
                nd["resent"] += s < high
                high = max(high, s + 1)
                nd["next"] += 1
            for n, name, sig in self.pump():
                if n != nd["node"] or name != "STATUS" or sig["Kind"] != 1 or sig["AckSid"] != nd["sid"]:
                    continue
                seg = sig["AckNextSeg"]
                if seg < nd["acked"]:
                    continue
                if seg > nd["acked"] or sig["AckFlags"] & 4:
                    last_progress = time.monotonic()
                nd["acked"] = seg
                if sig["AckFlags"] & 5 or nd["next"] < seg:
                    nd["next"] = seg  # go-back-N
            if time.monotonic() - last_progress > 0.05:
                self.ctrl(nd, 23)  # ACK_REQ
                last_progress = time.monotonic()
        self.ctrl(nd, 17, CommitCrc=lib.crc32c(nd["blob"]))
        _, sig = self.wait(lambda x, nm, s: x is nd and nm == "STATUS" and s["Kind"] == 2, 1.0, "LOADED")
        if sig["LdCrc"] != nd["crc"]:
            raise Fail(8, f"node {nd['node']}: LOADED crc differs")

    def run(self):
        t0 = time.monotonic()
        for nd in self.nodes:
            self.ctrl(nd, 22, QueryWhat=0)
            _, sig = self.wait(lambda x, nm, s: x is nd and nm == "STATUS" and s["Kind"] == 5,
                               1.0, "info", code=3)
            if sig["InfoProto"] != 1 or sig["InfoJoint"] != nd["joint"]:
                raise Fail(3, f"node {nd['node']}: protocol {sig['InfoProto']} joint {sig['InfoJoint']}")
            if sig["InfoState"] == 7:
                raise Fail(7, f"node {nd['node']} is in FAULT")
        for nd in self.nodes:
            self.upload(nd)
        t_up = time.monotonic() - t0
        for nd in self.nodes:
            for _ in range(20):
                self.ctrl(nd, 18, ArmCrc=nd["crc"])
                try:
                    self.wait(lambda x, nm, s: x is nd and nm == "STATUS" and s["Kind"] == 3
                              and s["RunState"] == 4, 0.1, "ARMED")
                    break
                except Fail as f:
                    if f.code != 5:
                        raise
            else:
                raise Fail(5, f"node {nd['node']} never armed")
        self.wait(lambda x, nm, s: False, 0.05, "settle", code=0) if False else None
        self.ctrl(None, 19, StartToken=0x5A5A, StartDelay=50)
        left = {nd["node"] for nd in self.nodes}
        end = time.monotonic() + 10 + self.nodes[0]["n"] * self.period
        while left and time.monotonic() < end:
            nd, sig = self.wait(lambda x, nm, s: nm == "STATUS" and s["Kind"] == 4, end - time.monotonic(), "DONE")
            nd["played"] = sig["DonePlayedCrc"]
            left.discard(nd["node"])
        bad = [nd["node"] for nd in self.nodes if nd["played"] != nd["crc"]]
        if bad:
            raise Fail(8, f"played CRC differs on nodes {bad}")
        return t_up


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table")
    ap.add_argument("--if", dest="iface", default="vcan0")
    ap.add_argument("--nodes", default="1")
    ap.add_argument("--joints")
    ap.add_argument("--window", type=int, default=32)
    ap.add_argument("--report")
    a = ap.parse_args()
    nodes = [int(x) for x in a.nodes.split(",")]
    joints = [int(x) for x in a.joints.split(",")] if a.joints else list(range(len(nodes)))
    db = lib.load_dbc()
    flt = [{"can_id": 0x080, "can_mask": 0x780}, {"can_id": 0x180, "can_mask": 0x780},
           {"can_id": 0x700, "can_mask": 0x780}]
    code, why, t_up = 0, "ok", 0.0
    with can.Bus(interface="socketcan", channel=a.iface, can_filters=flt) as bus:
        s = Streamer(bus, db, nodes, joints, a.table, a.window)
        try:
            t_up = s.run()
        except Fail as f:
            code, why = f.code, str(f)
            try:
                s.send("NMT", NmtCmd=2, NmtNode=0)  # ABORT everyone
            except Fail:
                pass
    rep = dict(exit=code, why=why, upload_s=t_up, enobufs=s.enobufs,
               nodes=[dict(node=n["node"], table_crc=n["crc"], played_crc=n["played"],
                           data_frames=n["data_frames"], resent=n["resent"]) for n in s.nodes])
    print(f"stream.py: {why} (exit {code}), upload {t_up:.3f} s", file=sys.stderr)
    if a.report:
        Path(a.report).write_text(json.dumps(rep))
    return code


if __name__ == "__main__":
    sys.exit(main())
