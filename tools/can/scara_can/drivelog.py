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
- A log with no records, or records whose decimation is unknown, raises ValueError saying
  what is missing; repeated records (the same LogSeq twice in a row) are dropped.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import can
import numpy as np

from . import cli
from .cli import Fail
from .protocol import kind_of, load_dbc, node_of

PROG = "scara-can-log"
POS_BITS = 24
SEQ_MOD = 256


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


def read_log(path, dbc=None, *, period_s=1e-3, decimation=None) -> dict:
    """See the module's docstring."""
    if dbc is None:
        db = load_dbc()
    elif isinstance(dbc, (str, Path)):
        db = load_dbc(dbc)
    else:
        db = dbc
    if not period_s > 0:
        raise ValueError(f"period_s must be positive, not {period_s!r}")
    records: dict[int, list] = {}
    dec_of: dict[int, int] = {}
    joint_of: dict[int, int] = {}
    try:
        reader = can.LogReader(str(path))
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot read the log: {e}") from None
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
        except (KeyError, ValueError):
            continue  # a frame that does not decode is no record
    if not records:
        raise ValueError(f"{path}: no drive log records (LOG_Nn) in the log")
    out = {}
    for node, recs in sorted(records.items()):
        dec = dec_of.get(node, decimation)
        if dec is None:
            raise ValueError(f"{path}: the decimation of node {node}'s records is unknown (no "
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
            raise ValueError(f"{path}: nodes {out[joint]['node']} and {node} both play joint "
                             f"{joint}")
        out[joint] = {
            "node": node, "decimation": int(dec), "period_s": float(period_s),
            "k": k, "t": k * period_s,
            "counts": _unwrap_counts(a[:, 1].astype(np.int64)),
            "volts": a[:, 2], "amps": a[:, 3], "t_rx": t_rx,
            "gaps": gaps.astype(np.int64), "missing": int(gaps[:, 1].sum()) if gaps.size else 0,
        }
    return out


def main(argv=None):
    ap = cli.Parser(prog=PROG, description="A recorded run's drive log records as NumPy arrays "
                                          "(.npz: j<joint>_<field>); prints what it found.")
    ap.add_argument("log", help="python-can log (candump .log, .asc, .blf, ...)")
    ap.add_argument("-o", "--out", help="write the arrays to this .npz")
    ap.add_argument("--period-us", type=int, default=1000, help="the drive tick (1000)")
    ap.add_argument("--decimation", type=int, help="if the log holds no CTRL LOG frame")
    a = ap.parse_args(argv)

    def go():
        if a.period_us <= 0 or (a.decimation is not None and not 1 <= a.decimation <= 255):
            raise Fail(cli.EXIT_USAGE, "--period-us must be > 0 and --decimation 1..255")
        try:
            runs = read_log(a.log, period_s=a.period_us * 1e-6, decimation=a.decimation)
        except ValueError as e:
            raise Fail(cli.EXIT_IO, str(e)) from None
        arrays = {}
        for j, r in runs.items():
            print(f"joint {j} (node {r['node']}): {len(r['k'])} records, k {r['k'][0]}..{r['k'][-1]}"
                  f" every {r['decimation']}, {r['missing']} missing in {len(r['gaps'])} gaps")
            for key in ("k", "t", "counts", "volts", "amps", "t_rx", "gaps"):
                arrays[f"j{j}_{key}"] = r[key]
        if a.out:
            buf = io.BytesIO()
            np.savez(buf, **arrays)
            cli.write_output(a.out, buf.getvalue())
        return 0

    return cli.run(PROG, go)


if __name__ == "__main__":
    sys.exit(main())
