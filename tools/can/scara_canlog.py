"""Drive log records (LOG_N1..LOG_N4 of firmware/protocol/scara_can.dbc) to and from arrays.

A drive that logs sends one LOG_Nn frame per LogDecimation ticks: LogSeq (record index mod
256), LogPos (encoder counts on the motor side, 24-bit signed, wrapping), LogVolt (applied
voltage, V), LogCurr (measured armature current, A). The layout is read from the DBC through
cantools (scara_canlib.load_dbc); nothing here restates it. Files are read and written with
python-can (candump `.log`, Vector `.asc` / `.blf`: chosen by suffix).

    python tools/can/scara_canlog.py RUN.log -o RUN.npz      # a run as arrays

`read_log` is the one reader of these records; the CAN tools and tools/identify use it.
Every way a log can be unusable (no records, a node missing, lost records, nodes that do not
line up) raises LogError naming the file, the node and the record.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scara_canlib  # noqa: E402

LOG_BASE_ID = 0x380
MAX_NODES = 4
POS_BITS = 24  # LogPos width in the DBC; checked against it in _layout()


class LogError(ValueError):
    """A log that cannot be used; the message says which file, node and record."""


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
    db = db or scara_canlib.load_dbc()
    s = _layout(db)[0].get_signal_by_name(signal)
    return s.minimum, s.maximum, s.scale


def encode_run(t, counts, volts, amps, db=None, channel="vcan0"):
    """python-can Messages of a run: per record k and node j (1-based), one LOG_Nj frame at t[k].

    counts are wrapped to the 24-bit field; volts and amps are clipped to their fields (as a
    drive's fixed-point record would saturate: the reader reports such records). Frames are in
    time order, node 1 first within a tick."""
    db = db or scara_canlib.load_dbc()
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


def read_log(path, n_joints=None, db=None):
    """The LOG records of a log file as a LogRun (nodes 1..n_joints, or every node present).

    Raises LogError for: an unreadable file, no LOG records, a node missing, a record lost
    (LogSeq skips, or a timestamp step above 1.5 periods), nodes that do not cover the same
    ticks. Other frames on the bus are ignored."""
    file = str(path)
    db = db or scara_canlib.load_dbc()
    msgs = _layout(db)
    by_id = {m.frame_id: j for j, m in enumerate(msgs, start=1)}
    recs = {j: [] for j in range(1, MAX_NODES + 1)}
    try:
        for m in can.LogReader(file):
            j = by_id.get(m.arbitration_id)
            if j is None or m.is_extended_id or m.is_error_frame or m.is_remote_frame:
                continue
            if len(m.data) != msgs[j - 1].length:
                raise LogError(f"{file}: LOG_N{j} frame at t = {m.timestamp:.6f} s has "
                               f"{len(m.data)} bytes, expected {msgs[j - 1].length}")
            s = msgs[j - 1].decode(bytes(m.data), decode_choices=False, scaling=False)
            recs[j].append((m.timestamp, s["LogSeq"], s["LogPos"], s["LogVolt"], s["LogCurr"]))
    except (OSError, ValueError) as err:
        if isinstance(err, LogError):
            raise
        raise LogError(f"{file}: cannot read: {err}") from None
    present = [j for j in recs if recs[j]]
    if not present:
        raise LogError(f"{file}: no LOG_Nn records (drive logging is CTRL opcode 25)")
    nodes = tuple(range(1, (n_joints or max(present)) + 1))
    missing = [j for j in nodes if not recs[j]]
    if missing:
        raise LogError(f"{file}: no records from node(s) {', '.join(map(str, missing))} "
                       f"(LOG_N{missing[0]}); present: {', '.join(map(str, present))}")
    _, _, vscale = field_range(db, "LogVolt")
    _, _, ascale = field_range(db, "LogCurr")
    arrays = {j: np.array(recs[j], dtype=float) for j in nodes}
    period = float(np.median(np.diff(arrays[nodes[0]][:, 0]))) if len(arrays[nodes[0]]) > 1 else 0.0
    if not period > 0:
        raise LogError(f"{file}: node {nodes[0]}: fewer than 2 records with distinct times")
    start_index = {}
    for j in nodes:
        a = arrays[j]
        step = np.mod(np.diff(a[:, 1]), 256)
        dt = np.diff(a[:, 0])
        bad = np.flatnonzero((step != 1) | (dt > 1.5 * period) | (dt < 0.5 * period))
        if bad.size:
            i = bad[0]
            lost = int(max(step[i] - 1, round(dt[i] / period) - 1))
            raise LogError(f"{file}: node {j}: records lost after record {i} "
                           f"(t = {a[i, 0]:.6f} s, LogSeq {int(a[i, 1])} -> {int(a[i + 1, 1])}, "
                           f"{lost} missing, gap {dt[i] * 1e3:.3f} ms)")
        start_index[j] = (a[0, 0] - arrays[nodes[0]][0, 0]) / period
    # Nodes start on the same tick (one START) or not: line them up by time and LogSeq.
    ref = arrays[nodes[0]]
    offsets = {}
    for j in nodes:
        off = int(round(start_index[j]))
        if abs(start_index[j] - off) > 0.25 or (arrays[j][0, 1] - ref[0, 1] - off) % 256 != 0:
            raise LogError(f"{file}: node {j}'s records do not line up with node {nodes[0]}'s "
                           f"(first at {arrays[j][0, 0]:.6f} s, LogSeq {int(arrays[j][0, 1])})")
        offsets[j] = off
    lo = max(offsets.values())
    hi = min(offsets[j] + len(arrays[j]) for j in nodes)
    if hi - lo < 2:
        raise LogError(f"{file}: the nodes' records overlap in fewer than 2 ticks")
    cut = {j: arrays[j][lo - offsets[j]:hi - offsets[j]] for j in nodes}
    raw = np.stack([cut[j][:, 2] for j in nodes], axis=1).astype(np.int64)
    step = np.diff(raw, axis=0)
    half = 1 << (POS_BITS - 1)
    step = (step + half) % (1 << POS_BITS) - half  # unwrap the 24-bit counter
    counts = np.concatenate([raw[:1], raw[:1] + np.cumsum(step, axis=0)])
    return LogRun(file, cut[nodes[0]][:, 0].copy(), counts,
                  np.stack([cut[j][:, 3] for j in nodes], axis=1) * vscale,
                  np.stack([cut[j][:, 4] for j in nodes], axis=1) * ascale, period, nodes)


def main(argv=None):
    ap = argparse.ArgumentParser(description="LOG_Nn records of a CAN log as arrays (.npz)")
    ap.add_argument("log", help="candump .log, .asc or .blf")
    ap.add_argument("-o", "--out", required=True, help="output .npz (t, counts, volts, amps, period)")
    ap.add_argument("--joints", type=int, default=None, help="expect nodes 1..N (default: all present)")
    a = ap.parse_args(argv)
    try:
        run = read_log(a.log, a.joints)
    except LogError as err:
        print(f"scara_canlog: {err}", file=sys.stderr)
        return 2
    np.savez(a.out, t=run.t, counts=run.counts, volts=run.volts, amps=run.amps,
             period=run.period, nodes=np.array(run.nodes))
    print(f"{a.log}: {len(run.t)} records x {len(run.nodes)} nodes, period {run.period * 1e3:.3f} ms "
          f"-> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
