"""The drives' log records of a recorded run, as NumPy arrays per joint.

Record a run with python-can's own logger (any format it writes: candump .log, .asc, .blf):

    python -m can.logger -i socketcan -c vcan0 -f run.log &
    scara-stream TABLE.vtab --if vcan0 --nodes 1,2 --log-decimation 1
    kill -INT %1

then read it:

    runs = scara_can.read_log("run.log")
    j0 = runs[0]                      # joint 0 (table numbering)
    j0["t"], j0["counts"], j0["volts"], j0["amps"]

Contract of read_log(path, dbc=None, *, period_s=1e-3, decimation=None) -> dict:

- The keys are table joints (0-based, as in the .vtab file). A node's joint is the one its
  INFO, LOADED or DONE reports in the log name; a log without them maps node n to joint n-1.
- Each value is a dict of arrays of equal length, one element per record received, in
  order: "k" (int64: the tick index of the record; in RUNNING the index of the table sample
  applied at that tick, so "k" points straight into the table), "t" (float64 s: k * period_s),
  "counts" (int64: encoder counts, the 24-bit field unwrapped, starting from the first
  record's value), "volts" and "amps" (float64: applied voltage and measured current), and
  "t_rx" (float64 s: the log's receive time stamps); plus "node", "decimation", "period_s",
  "gaps" (int64 (m, 2): for every gap, the k of the record before it and how many records are
  missing) and "missing" (their total).
- LogSeq is 8 bits: it is unwrapped with the receive time stamps (a gap of any length comes
  out right as long as the time stamps are good to half of 256 records). The first record
  received is taken to be less than 256 records into the run.
- The decimation is the LogDecimation of the last CTRL LOG frame sent to the node before its
  records (the log holds it when it was recorded from the whole bus); `decimation` gives it
  when the log does not. period_s is the drive's tick (the table's period; 1 ms by default).
- A log with no records, or records whose decimation is unknown, raises LogError (a
  ValueError) saying what is missing; a file that cannot be opened raises OSError; repeated
  records (the same LogSeq twice in a row) are dropped.

For identification, which needs every tick of every joint, read_run(path, n_joints=None) ->
LogRun gives the records of nodes 1..n aligned on one time base (record k of every node is
the same drive tick) and refuses a log with a lost record; encode_run / write_log write such
runs (the simulated plant's records, tools/identify); field_range gives a LOG field's range.
"""

from __future__ import annotations

import io
import sys
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from . import cli
from .cli import Fail
from .protocol import kind_of, load_dbc, node_of

PROG = "scara-can-log"
POS_BITS = 24  # LogPos width in the DBC; checked against it in _layout()
SEQ_MOD = 256
LOG_BASE_ID = 0x380
MAX_NODES = 4


class LogError(ValueError):
    """A log that cannot be used; the message says which file, node and record."""


def _unwrap_counts(raw: np.ndarray) -> np.ndarray:
    """The 24-bit signed position field, unwrapped: each step is taken as the shortest way
    round the 2^24 circle."""
    raw = raw.astype(np.int64)
    if raw.size == 0:
        return raw
    half, full = 1 << (POS_BITS - 1), 1 << POS_BITS
    step = (np.diff(raw) + half) % full - half
    return np.concatenate(([raw[0]], raw[0] + np.cumsum(step)))


def _unwrap_seq(seq, t_rx, decimation, period_s):
    """Record indices from the 8-bit LogSeq, using the time stamps for whole turns."""
    idx = [int(seq[0])]
    keep = [0]
    record_s = decimation * period_s
    for i in range(1, len(seq)):
        d = (int(seq[i]) - int(seq[i - 1])) % SEQ_MOD
        if d == 0:
            continue  # the same record twice
        expected = (t_rx[i] - t_rx[keep[-1]]) / record_s
        turns = max(0, round((expected - d) / SEQ_MOD))
        idx.append(idx[-1] + d + SEQ_MOD * turns)
        keep.append(i)
    return np.array(idx, dtype=np.int64), np.array(keep, dtype=np.int64)


def _scan(path, db):
    """One pass over a log: the LOG records of each node as (LogSeq, LogPos, LogVolt,
    LogCurr, t_rx) in SI units, the decimation of each node's last CTRL LOG, the joint each
    node's INFO/LOADED/DONE names."""
    records: dict[int, list] = {}
    dec_of: dict[int, int] = {}
    joint_of: dict[int, int] = {}
    try:
        reader = can.LogReader(str(path))
    except ValueError as e:
        raise LogError(f"{path}: cannot read the log: {e}") from None
    for msg in reader:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            continue
        try:
            m = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            continue
        kind, node = kind_of(m), node_of(msg.arbitration_id)
        try:
            if kind == "LOG":
                if len(msg.data) != m.length:
                    raise LogError(f"{path}: {m.name} frame at t = {msg.timestamp:.6f} s has "
                                   f"{len(msg.data)} bytes, expected {m.length}")
                s = m.decode(msg.data, decode_choices=False, allow_excess=False)
                records.setdefault(node, []).append(
                    (s["LogSeq"], s["LogPos"], s["LogVolt"], s["LogCurr"], msg.timestamp))
            elif kind == "CTRL" and m.name != "CTRL_ALL" and node not in records:
                s = m.decode(msg.data, decode_choices=True, allow_excess=False)
                if s["Opcode"] == "LOG" and s["LogDecimation"] > 0:
                    dec_of[node] = int(s["LogDecimation"])
            elif kind == "STATUS":
                s = m.decode(msg.data, decode_choices=True, allow_excess=False)
                for kind_name, field in (("INFO", "InfoJoint"), ("LOADED", "LdJoint"),
                                         ("DONE", "DoneJoint")):
                    if s["Kind"] == kind_name:
                        joint_of[node] = int(s[field])
        except LogError:
            raise
        except (KeyError, ValueError):
            continue  # a frame that does not decode is no record
    return records, dec_of, joint_of


def read_log(path, dbc=None, *, period_s=1e-3, decimation=None) -> dict:
    """See the module's docstring."""
    if dbc is None:
        db = load_dbc()
    elif isinstance(dbc, (str, Path)):
        db = load_dbc(dbc)
    else:
        db = dbc
    if not period_s > 0:
        raise LogError(f"period_s must be positive, not {period_s!r}")
    records, dec_of, joint_of = _scan(path, db)
    if not records:
        raise LogError(f"{path}: no drive log records (LOG_Nn) in the log")
    out = {}
    for node, recs in sorted(records.items()):
        dec = dec_of.get(node, decimation)
        if dec is None:
            raise LogError(f"{path}: the decimation of node {node}'s records is unknown (no "
                           f"CTRL LOG frame to it in the log): pass decimation=")
        a = np.array(recs, dtype=np.float64)
        t_rx = a[:, 4]
        idx, keep = _unwrap_seq(a[:, 0].astype(np.int64), t_rx, dec, period_s)
        a, t_rx = a[keep], t_rx[keep]
        k = idx * dec
        steps = np.diff(idx)
        where = np.flatnonzero(steps > 1)
        gaps = np.stack([k[where], steps[where] - 1], axis=1) if where.size else \
            np.zeros((0, 2), dtype=np.int64)
        joint = joint_of.get(node, node - 1)
        if joint in out:
            raise LogError(f"{path}: nodes {out[joint]['node']} and {node} both play joint "
                           f"{joint}")
        out[joint] = {
            "node": node, "decimation": int(dec), "period_s": float(period_s),
            "k": k, "t": k * period_s,
            "counts": _unwrap_counts(a[:, 1].astype(np.int64)),
            "volts": a[:, 2], "amps": a[:, 3], "t_rx": t_rx,
            "gaps": gaps.astype(np.int64), "missing": int(gaps[:, 1].sum()) if gaps.size else 0,
        }
    return out


# ---- aligned runs, for identification (from tools/identify's codec) -------------------------

@dataclass
class LogRun:
    """One logged run, aligned across nodes: record k of every node is the same drive tick.

    t (K,) s (the first node's timestamps), counts (K, n) encoder counts unwrapped (int64),
    volts (K, n) V, amps (K, n) A, period s (between records), nodes (n,) node ids."""

    file: str
    t: np.ndarray
    counts: np.ndarray
    volts: np.ndarray
    amps: np.ndarray
    period: float
    nodes: tuple


def _layout(db):
    msgs = [db.get_message_by_name(f"LOG_N{j}") for j in range(1, MAX_NODES + 1)]
    for j, m in enumerate(msgs, start=1):
        if m.frame_id != LOG_BASE_ID + j:
            raise LogError(f"DBC: LOG_N{j} has id {m.frame_id:#x}, expected {LOG_BASE_ID + j:#x}")
    pos = msgs[0].get_signal_by_name("LogPos")
    if pos.length != POS_BITS or not pos.is_signed:
        raise LogError(f"DBC: LogPos is {pos.length} bits, this reader unwraps {POS_BITS}")
    return msgs


def field_range(db=None, signal="LogVolt"):
    """(minimum, maximum, scale) of a LOG signal, from the DBC."""
    db = db or load_dbc()
    s = _layout(db)[0].get_signal_by_name(signal)
    return s.minimum, s.maximum, s.scale


def encode_run(t, counts, volts, amps, db=None, channel="vcan0"):
    """python-can Messages of a run: per record k and node j (1-based), one LOG_Nj frame at t[k].

    counts are wrapped to the 24-bit field; volts and amps are clipped to their fields (as a
    drive's fixed-point record would saturate: the reader reports such records). Frames are in
    time order, node 1 first within a tick."""
    db = db or load_dbc()
    msgs = _layout(db)
    counts = np.asarray(counts, dtype=np.int64)
    volts, amps = np.asarray(volts, dtype=float), np.asarray(amps, dtype=float)
    K, n = counts.shape
    if n > MAX_NODES:
        raise LogError(f"{n} joints: the DBC has LOG frames for {MAX_NODES} nodes")
    vmin, vmax, _ = field_range(db, "LogVolt")
    amin, amax, _ = field_range(db, "LogCurr")
    half = 1 << (POS_BITS - 1)
    wrapped = (counts + half) % (1 << POS_BITS) - half
    out = []
    for k in range(K):
        for j in range(n):
            data = msgs[j].encode({"LogSeq": k % 256, "LogPos": int(wrapped[k, j]),
                                   "LogVolt": float(np.clip(volts[k, j], vmin, vmax)),
                                   "LogCurr": float(np.clip(amps[k, j], amin, amax))})
            out.append(can.Message(timestamp=float(t[k]), arbitration_id=msgs[j].frame_id,
                                   is_extended_id=False, data=data, channel=channel))
    return out


def write_log(path, messages):
    """Write messages with python-can's writer for the suffix (.log candump, .asc, .blf).

    The file is written whole to a temporary name beside it and renamed over the target, so a
    failed write leaves the old file; a special file (FIFO, /dev/null) is written into."""
    path = Path(path)
    special = path.exists() and not path.is_file()
    target = path if special else path.with_name(f".{path.name}.tmp{path.suffix}")
    with can.Logger(str(target)) as writer:
        for m in messages:
            writer.on_message_received(m)
    if not special:
        target.replace(path)


def read_run(path, n_joints=None, db=None):
    """The LOG records of a log file as a LogRun (nodes 1..n_joints, or every node present),
    aligned: record k of every node is the same tick. For identification, which needs every
    record: where read_log reports gaps, this refuses them.

    The record period is the median spacing of node 1's time stamps; lost records are found
    from LogSeq (unwrapped with the time stamps, as in read_log), so time-stamp jitter is no
    loss. Raises LogError for: an unreadable log, no LOG records, a node missing, a record
    lost, nodes that do not cover the same ticks. Other frames on the bus are ignored."""
    file = str(path)
    db = db or load_dbc()
    _layout(db)
    records, _, _ = _scan(path, db)
    present = sorted(records)
    if not present:
        raise LogError(f"{file}: no LOG_Nn records (drive logging is CTRL opcode 25)")
    nodes = tuple(range(1, (n_joints or max(present)) + 1))
    missing = [j for j in nodes if j not in records]
    if missing:
        raise LogError(f"{file}: no records from node(s) {', '.join(map(str, missing))} "
                       f"(LOG_N{missing[0]}); present: {', '.join(map(str, present))}")
    arrays = {j: np.array(records[j], dtype=float) for j in nodes}
    ref = arrays[nodes[0]]
    period = float(np.median(np.diff(ref[:, 4]))) if len(ref) > 1 else 0.0
    if not period > 0:
        raise LogError(f"{file}: node {nodes[0]}: fewer than 2 records with distinct times")
    index = {}
    for j in nodes:
        a = arrays[j]
        idx, keep = _unwrap_seq(a[:, 0].astype(np.int64), a[:, 4], 1, period)
        a = arrays[j] = a[keep]
        step = np.diff(idx)
        bad = np.flatnonzero(step != 1)
        if bad.size:
            i = bad[0]
            raise LogError(f"{file}: node {j}: records lost after record {i} "
                           f"(t = {a[i, 4]:.6f} s, LogSeq {int(a[i, 0])} -> {int(a[i + 1, 0])}, "
                           f"{int(step[i] - 1)} missing, gap {(a[i + 1, 4] - a[i, 4]) * 1e3:.3f} ms)")
        index[j] = (a[0, 4] - ref[0, 4]) / period
    # Nodes start on the same tick (one START) or not: line them up by time and LogSeq.
    offsets = {}
    for j in nodes:
        off = int(round(index[j]))
        if abs(index[j] - off) > 0.25 or (arrays[j][0, 0] - arrays[nodes[0]][0, 0] - off) % 256 != 0:
            raise LogError(f"{file}: node {j}'s records do not line up with node {nodes[0]}'s "
                           f"(first at {arrays[j][0, 4]:.6f} s, LogSeq {int(arrays[j][0, 0])})")
        offsets[j] = off
    lo = max(offsets.values())
    hi = min(offsets[j] + len(arrays[j]) for j in nodes)
    if hi - lo < 2:
        raise LogError(f"{file}: the nodes' records overlap in fewer than 2 ticks")
    cut = {j: arrays[j][lo - offsets[j]:hi - offsets[j]] for j in nodes}
    counts = np.stack([_unwrap_counts(cut[j][:, 1].astype(np.int64)) for j in nodes], axis=1)
    return LogRun(file, cut[nodes[0]][:, 4].copy(), counts,
                  np.stack([cut[j][:, 2] for j in nodes], axis=1),
                  np.stack([cut[j][:, 3] for j in nodes], axis=1), period, nodes)


def main(argv=None):
    ap = cli.Parser(prog=PROG, description="A recorded run's drive log records: per joint, what "
                                          "arrived and what is missing; -o writes the run, "
                                          "aligned, as arrays (.npz: t, counts, volts, amps, "
                                          "period, nodes) for scara-identify.")
    ap.add_argument("log", help="python-can log (candump .log, .asc, .blf, ...)")
    ap.add_argument("-o", "--out", help="write the aligned run to this .npz (every record needed)")
    ap.add_argument("--joints", type=int, help="expect nodes 1..N (default: every node present)")
    ap.add_argument("--period-us", type=int, default=1000, help="the drive tick (1000)")
    ap.add_argument("--decimation", type=int, help="if the log holds no CTRL LOG frame")
    a = ap.parse_args(argv)

    def go():
        if a.period_us <= 0 or (a.decimation is not None and not 1 <= a.decimation <= 255):
            raise Fail(cli.EXIT_USAGE, "--period-us must be > 0 and --decimation 1..255")
        try:
            runs = read_log(a.log, period_s=a.period_us * 1e-6, decimation=a.decimation or 1)
            for j, r in runs.items():
                print(f"joint {j + 1} (node {r['node']}): {len(r['k'])} records, k {r['k'][0]}.."
                      f"{r['k'][-1]} every {r['decimation']}, {r['missing']} missing in "
                      f"{len(r['gaps'])} gaps")
            if a.out:
                run = read_run(a.log, a.joints)
                buf = io.BytesIO()
                np.savez(buf, t=run.t, counts=run.counts, volts=run.volts, amps=run.amps,
                         period=run.period, nodes=np.array(run.nodes))
                cli.write_output(a.out, buf.getvalue())
                print(f"{a.log}: {len(run.t)} records x {len(run.nodes)} nodes, period "
                      f"{run.period * 1e3:.3f} ms -> {a.out}")
        except LogError as e:
            raise Fail(cli.EXIT_INVALID_INPUT, str(e)) from None
        return 0

    return cli.run(PROG, go)


if __name__ == "__main__":
    sys.exit(main())
