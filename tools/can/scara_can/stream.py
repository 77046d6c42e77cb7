"""scara-can-stream: the Python streamer (python-can Bus API, the DBC through cantools).

    scara-can-stream TABLE.vtab -i socketcan -c vcan0 --nodes 1[,2] [--window 32]
                     [--log-decimation N] [--report FILE.json]

Speaks the protocol of scara-stream (firmware/protocol/README.md) by the DBC's names, so a C
drive can be driven from Python: QUERY -> BEGIN -> windowed DATA (go-back-N on NACK, ACK_REQ on
silence) -> COMMIT/LOADED -> ARM(crc, run token) -> broadcast START (copies naming one
instant) -> DONE(played CRC) == table CRC. The host heartbeat carries the run token and comes
from this loop (never BCM); ENOBUFS is caught and retried. The table is read and checked
before the bus is opened. Exit codes as every scara-* program (tools/cli/cli_exit.h): 0 ok,
1 usage, 2 invalid table, 6 unreadable file, 8 no node, 9 timeout, 10 bus, 11 rejected,
12 fault, 13 CRC mismatch, 130 interrupted.
"""

from __future__ import annotations

import errno
import json
import os
import sys
import time

import can
from scara_ref.vtab import VtabError

from . import cli
from .cli import (EXIT_BUS, EXIT_FAULT, EXIT_INTERRUPTED, EXIT_INVALID_INPUT, EXIT_IO,
                  EXIT_MISMATCH, EXIT_NO_NODE, EXIT_REJECTED, EXIT_TIMEOUT, Fail)
from .protocol import (FN_MASK, PROTO_VERSION, SEG_BYTES, crc32c, cycle_time_s, joint_blob, kind_of,
                       load_dbc, node_of, signal_max, upload_max_bytes)

PROG = "scara-can-stream"
# The C host's defaults (scara_host_default_opts, firmware/host/scara_host.c; tests/py/test_can_dbc.py
# compares them): START copies naming one instant, and how often ARM is tried.
START_COPIES = 5          # start_copies
START_COPY_GAP_S = 0.002  # start_copy_gap_us
START_DELAY_S = 0.05      # start_delay_us
CTRL_RETRY_S = 0.1        # ctrl_retry_us: ARM again after this long without ARMED ...
MAX_CTRL_TRIES = 20       # max_ctrl_tries: ... this many times
# This streamer's own waits, longer than the C engine's (Python and python-can answer slower).
BEGIN_ACK_TIMEOUT_S = 0.5  # BEGIN -> its UPLOAD_ACK
REPLY_TIMEOUT_S = 1.0      # QUERY -> INFO, COMMIT -> LOADED
ACK_SILENCE_S = 0.05       # no upload progress this long -> ACK_REQ (C: ack_timeout_us, 30 ms)
DONE_MARGIN_S = 10.0       # DONE is awaited the table's duration and this much more
ENOBUFS_WAIT_S = 1.0       # a full transmit queue is waited out this long, then the bus failed
CAN_ERR_BUSOFF = 0x40      # linux/can/error.h: the bus-off bit of an error frame's identifier
FINAL_ERRORS = {"BAD_HEADER": EXIT_REJECTED, "WRONG_JOINT": EXIT_REJECTED, "LIMIT": EXIT_REJECTED,
                "TOO_BIG": EXIT_REJECTED, "BAD_CRC": EXIT_MISMATCH}


class Streamer:
    def __init__(self, bus, db, nodes, joints, table, window=32, log_decimation=0):
        self.bus, self.db, self.window, self.log_decimation = bus, db, window, log_decimation
        # the run token: non-zero, any value of HostToken
        token_max = signal_max(db, "HOST_HB", "HostToken")
        self.token = (os.getpid() * 7919 + int(time.monotonic() * 1e6)) % token_max + 1
        self.seq_mod = signal_max(db, "HOST_HB", "HostSeq") + 1
        self.tag_mask = signal_max(db, "DATA_N1", "Tag")  # DATA's Tag: the session id's low bits
        self.nodes = []
        for n, j in zip(nodes, joints):
            blob, crc, hdr = joint_blob(table, j)
            self.nodes.append(dict(node=n, joint=j, blob=blob, crc=crc, n=hdr["n_samples"],
                                   # the session id: non-zero, and another for each node
                                   segs=-(-len(blob) // SEG_BYTES), sid=(self.token + n) % 200 + 1,
                                   acked=0, next=0, credits=2, state=None, played=None,
                                   data_frames=0, resent=0))
        self.period = hdr["period_ns"] / 1e9
        self.hb_period = cycle_time_s(db, "HOST_HB")
        self.host_state = "UPLOAD"
        self.seq = 0
        self.last_hb = 0.0
        self.enobufs = 0

    # -- sending --------------------------------------------------------------------------
    def send(self, name, **sig):
        m = self.db.get_message_by_name(name)
        data = m.encode(sig, strict=True, padding=True)
        msg = can.Message(arbitration_id=m.frame_id, data=data, is_extended_id=False)
        deadline = time.monotonic() + ENOBUFS_WAIT_S
        while True:
            try:
                self.bus.send(msg, timeout=0.01)
                return
            except can.CanOperationError as e:  # python-can #2004: ENOBUFS is not retried
                if e.error_code != errno.ENOBUFS or time.monotonic() > deadline:
                    raise Fail(EXIT_BUS, f"send failed: {e}") from None
                self.enobufs += 1
                time.sleep(0.0005)

    def ctrl(self, nd, op, **sig):
        base = dict(Opcode=op, Sid=nd["sid"] if nd else 0)
        base.update(sig)
        self.send(f"CTRL_N{nd['node']}" if nd else "CTRL_ALL", **base)

    def heartbeat(self, force=False):
        now = time.monotonic()
        if force or now - self.last_hb >= self.hb_period:
            self.send("HOST_HB", HostState=self.host_state, HostSeq=self.seq % self.seq_mod,
                      HostToken=self.token)
            self.seq += 1
            self.last_hb = now

    # -- receiving ------------------------------------------------------------------------
    def pump(self, timeout=0.001):
        """Receive for up to timeout s; return decoded (node, kind, signals) tuples (named
        values as the DBC names them)."""
        self.heartbeat()
        out = []
        msg = self.bus.recv(timeout)
        while msg is not None:
            if msg.is_error_frame:
                if msg.arbitration_id & CAN_ERR_BUSOFF:
                    raise Fail(EXIT_BUS, "bus-off")
            elif not (msg.is_remote_frame or msg.is_extended_id):
                try:
                    m = self.db.get_message_by_frame_id(msg.arbitration_id)
                    sig = m.decode(msg.data, decode_choices=True, allow_excess=False)
                    out.append((node_of(msg.arbitration_id), kind_of(m), sig))
                except (KeyError, ValueError):
                    pass
            msg = self.bus.recv(0)
        return out

    def node(self, n):
        return next((x for x in self.nodes if x["node"] == n), None)

    def wait(self, pred, timeout, what, code=EXIT_TIMEOUT):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for n, kind, sig in self.pump():
                nd = self.node(n)
                if nd is None:
                    continue
                if kind == "HB":
                    nd["state"] = str(sig["State"])
                    if sig["State"] == "FAULT" and what != "info":
                        raise Fail(EXIT_FAULT, f"node {n} in FAULT {sig['Fault']}")
                if kind == "STATUS" and sig["Kind"] == "ERR" and what != "info":
                    err = str(sig["ErrCode"])
                    if err != "NOT_ALIVE":  # the heartbeat was not heard yet: retried
                        raise Fail(FINAL_ERRORS.get(err, EXIT_FAULT),
                                   f"node {n} ERR {err} detail {sig['ErrDetail']}")
                if pred(nd, kind, sig):
                    return nd, sig
        raise Fail(code, f"timeout waiting for {what}")

    @staticmethod
    def status(nd, kind_name):
        return lambda x, k, s: x is nd and k == "STATUS" and s["Kind"] == kind_name

    # -- protocol -------------------------------------------------------------------------
    def upload(self, nd):
        self.ctrl(nd, "BEGIN", BeginLen=len(nd["blob"]), BeginWindow=self.window,
                  BeginJoint=nd["joint"])
        _, sig = self.wait(lambda x, k, s: self.status(nd, "UPLOAD_ACK")(x, k, s)
                           and s["AckSid"] == nd["sid"], BEGIN_ACK_TIMEOUT_S, "BEGIN ack")
        nd["credits"] = max(2, sig["AckCredits"])
        last_progress, high = time.monotonic(), 0
        while nd["acked"] < nd["segs"]:
            while nd["next"] < nd["segs"] and nd["next"] - nd["acked"] < nd["credits"]:
                s = nd["next"]
                chunk = nd["blob"][SEG_BYTES * s:SEG_BYTES * (s + 1)].ljust(SEG_BYTES, b"\0")
                self.send(f"DATA_N{nd['node']}", Seg=s, Tag=nd["sid"] & self.tag_mask,
                          Data=int.from_bytes(chunk, "little"))
                nd["data_frames"] += 1
                nd["resent"] += s < high
                high = max(high, s + 1)
                nd["next"] += 1
            for n, kind, sig in self.pump():
                if (n != nd["node"] or kind != "STATUS" or sig["Kind"] != "UPLOAD_ACK"
                        or sig["AckSid"] != nd["sid"]):
                    continue
                seg = sig["AckNextSeg"]
                if seg < nd["acked"]:
                    continue  # a stale acknowledgement
                if seg > nd["acked"] or sig["AckReply"]:
                    last_progress = time.monotonic()
                nd["acked"] = seg
                if sig["AckNack"] or sig["AckReply"] or nd["next"] < seg:
                    nd["next"] = seg  # go-back-N
            if time.monotonic() - last_progress > ACK_SILENCE_S:
                self.ctrl(nd, "ACK_REQ")
                last_progress = time.monotonic()
        self.ctrl(nd, "COMMIT", CommitCrc=crc32c(nd["blob"]))
        _, sig = self.wait(self.status(nd, "LOADED"), REPLY_TIMEOUT_S, "LOADED")
        if sig["LdCrc"] != nd["crc"]:
            raise Fail(EXIT_MISMATCH, f"node {nd['node']}: LOADED crc differs")

    def arm(self, nd):
        for _ in range(MAX_CTRL_TRIES):
            if self.log_decimation:
                self.ctrl(nd, "LOG", LogDecimation=self.log_decimation, LogAlways=0)
            self.ctrl(nd, "ARM", ArmCrc=nd["crc"], ArmToken=self.token)
            try:
                self.wait(lambda x, k, s: self.status(nd, "RUN")(x, k, s)
                          and s["RunState"] == "ARMED", CTRL_RETRY_S, "ARMED")
                return
            except Fail as f:
                if f.code != EXIT_TIMEOUT:
                    raise
        raise Fail(EXIT_TIMEOUT, f"node {nd['node']} never armed")

    def start(self):
        """START copies every START_COPY_GAP_S, each naming the instant of the first."""
        t0 = time.monotonic()
        for i in range(START_COPIES):
            late = time.monotonic() - t0 if i else 0.0
            if late + self.period >= START_DELAY_S:
                break
            self.ctrl(None, "START", StartToken=self.token,
                      StartDelayUs=int(round((START_DELAY_S - late) * 1e6)))
            while time.monotonic() - t0 < (i + 1) * START_COPY_GAP_S:
                self.pump(0.0005)

    def run(self):
        t0 = time.monotonic()
        self.heartbeat(force=True)
        for nd in self.nodes:
            self.ctrl(nd, "QUERY", QueryWhat=0)
            _, sig = self.wait(self.status(nd, "INFO"), REPLY_TIMEOUT_S, "info", code=EXIT_NO_NODE)
            if sig["InfoProto"] != PROTO_VERSION or sig["InfoJoint"] != nd["joint"]:
                raise Fail(EXIT_NO_NODE, f"node {nd['node']}: protocol {sig['InfoProto']} "
                                         f"joint {sig['InfoJoint'] + 1}")
            if sig["InfoState"] == "FAULT":
                raise Fail(EXIT_FAULT, f"node {nd['node']} is in FAULT")
        for nd in self.nodes:
            self.upload(nd)
        t_up = time.monotonic() - t0
        self.host_state = "ARM"
        self.heartbeat(force=True)
        for nd in self.nodes:
            self.arm(nd)
        self.host_state = "RUN"
        self.start()
        left = {nd["node"] for nd in self.nodes}
        end = time.monotonic() + DONE_MARGIN_S + self.nodes[0]["n"] * self.period
        while left and time.monotonic() < end:
            nd, sig = self.wait(lambda x, k, s: k == "STATUS" and s["Kind"] == "DONE",
                                end - time.monotonic(), "DONE")
            nd["played"] = sig["DonePlayedCrc"]
            left.discard(nd["node"])
        bad = [nd["node"] for nd in self.nodes if nd["played"] != nd["crc"]]
        if bad:
            raise Fail(EXIT_MISMATCH, f"played CRC differs on nodes {bad}")
        return t_up


def parse_nodes(text, what, lo, hi):
    try:
        values = [int(x) for x in text.split(",")]
    except ValueError:
        raise Fail(cli.EXIT_USAGE, f"{what} '{text}': not a list of whole numbers") from None
    bad = [v for v in values if not lo <= v <= hi]
    if bad or len(set(values)) != len(values) or not 1 <= len(values) <= 4:
        raise Fail(cli.EXIT_USAGE, f"{what} '{text}': 1..4 distinct values in {lo}..{hi}")
    return values


def main(argv=None):
    ap = cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("table")
    ap.add_argument("--nodes", default="1")
    ap.add_argument("--joints", help="the table joint (1-based) each node plays")
    ap.add_argument("--window", type=int, default=32, choices=range(2, 129), metavar="2..128")
    ap.add_argument("--log-decimation", type=int, default=0, choices=range(0, 256),
                    metavar="0..255", help="drive log records every N samples (0: off)")
    ap.add_argument("--report")
    cli.add_bus_arguments(ap)
    a = ap.parse_args(argv)

    def go():
        nodes = parse_nodes(a.nodes, "--nodes", 1, 126)
        joints = ([j - 1 for j in parse_nodes(a.joints, "--joints", 1, 3)] if a.joints
                  else list(range(len(nodes))))
        if len(joints) != len(nodes):
            raise Fail(cli.EXIT_USAGE, f"--joints has {len(joints)} entries, --nodes {len(nodes)}")
        db = load_dbc()
        try:  # the table is read and checked before the bus is opened
            blobs = [joint_blob(a.table, j)[0] for j in joints]
        except OSError as e:
            raise Fail(EXIT_IO, f"{a.table}: {e.strerror or e}") from None
        except (VtabError, ValueError) as e:
            raise Fail(EXIT_INVALID_INPUT, str(e)) from None
        if len(blobs[0]) > upload_max_bytes(db):  # every joint's blob has one size
            raise Fail(EXIT_INVALID_INPUT, f"{a.table}: a {len(blobs[0])}-byte upload (one "
                                           f"upload carries at most {upload_max_bytes(db)} bytes)")
        flt = [{"can_id": (db.get_message_by_name(f"{k}_N1").frame_id - 1), "can_mask": FN_MASK}
               for k in ("EMCY", "STATUS", "HB")]
        code, why, t_up = 0, "ok", 0.0
        with cli.open_bus(PROG, a, can_filters=flt) as bus:
            s = Streamer(bus, db, nodes, joints, a.table, a.window, a.log_decimation)
            try:
                t_up = s.run()
            except (Fail, KeyboardInterrupt) as f:
                code = f.code if isinstance(f, Fail) else EXIT_INTERRUPTED
                why = str(f) if isinstance(f, Fail) else "interrupted"
                try:
                    s.send("NMT", NmtCmd="ABORT", NmtNode=0)  # everyone stops
                except Fail:
                    pass
        rep = dict(exit=code, why=why, upload_s=t_up, enobufs=s.enobufs,
                   nodes=[dict(node=n["node"], joint=n["joint"] + 1, table_crc=n["crc"],
                               played_crc=n["played"],
                               data_frames=n["data_frames"], resent=n["resent"])
                          for n in s.nodes])
        print(f"{PROG}: {why} (exit {code}), upload {t_up:.3f} s", file=sys.stderr)
        if a.report:
            try:
                cli.write_output(a.report, json.dumps(rep) + "\n")
            except Fail as f:
                print(f"{PROG}: --report {f}", file=sys.stderr)
                return code or f.code
        return code

    return cli.run(PROG, go)


if __name__ == "__main__":
    sys.exit(main())
