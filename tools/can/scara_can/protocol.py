"""The DBC, the names of its messages, and the upload blob of a joint.

Every number of the protocol (identifiers, layouts, opcodes, kinds, states, error codes,
periods) is the DBC's; this module only adds what the DBC cannot say: that a per-node message
is named KIND_N<node> and has the identifier function | node, and how a table becomes the
blob a drive receives (firmware/protocol/README.md, "Upload").
"""

from __future__ import annotations

import functools
from pathlib import Path

import cantools
from scara_ref import vtab

DBC_PATH = Path(__file__).resolve().with_name("scara_can.dbc")

# What the DBC cannot say (firmware/protocol/scara_proto.h has the same; tests/py/test_can_dbc.py
# compares them): an identifier is function << 7 | node, and the protocol version a drive's INFO
# report names.
NODE_MASK = 0x7F   # SCARA_PROTO_NODE_MASK
FN_MASK = 0x780    # SCARA_PROTO_FN_MASK
PROTO_VERSION = 1  # SCARA_PROTO_VERSION


@functools.cache
def _load(path: str):
    return cantools.database.load_file(path, strict=True)


def load_dbc(path: Path | str = DBC_PATH):
    """The protocol database (cantools, strict), loaded once per path."""
    return _load(str(path))


def seg_bytes(db) -> int:
    """Bytes of upload blob per DATA frame: the DBC's Data signal of DATA_N1 (48 bits: 6)."""
    return db.get_message_by_name("DATA_N1").get_signal_by_name("Data").length // 8


def signal_max(db, message: str, signal: str) -> int:
    """The largest raw value of an unsigned signal: signal_max(db, 'HOST_HB', 'HostSeq') == 255."""
    return (1 << db.get_message_by_name(message).get_signal_by_name(signal).length) - 1


# SCARA_PROTO_SEG_BYTES, from the DBC
SEG_BYTES = seg_bytes(load_dbc())


def node_of(frame_id: int) -> int:
    return frame_id & NODE_MASK


def kind_of(message) -> str:
    """'STATUS' for STATUS_N2, 'HOST_HB' for HOST_HB: the message's kind without its node."""
    name = message.name
    head, sep, tail = name.rpartition("_N")
    return head if sep and tail.isdigit() else name


def per_node(db, kind: str, node: int):
    """The message KIND for a node. The DBC spells out nodes 1..4 (as ODrive's does per axis);
    every copy has the node-1 layout, so any other node uses that layout at function | node."""
    try:
        return db.get_message_by_name(f"{kind}_N{node}")
    except KeyError:
        return db.get_message_by_name(f"{kind}_N1")


def frame_id(db, kind: str, node: int) -> int:
    return (per_node(db, kind, 1).frame_id - 1) | node


def choice_value(db, message: str, signal: str, name: str) -> int:
    """The number of a named value: choice_value(db, 'HB_N1', 'State', 'RUNNING') == 5."""
    sig = db.get_message_by_name(message).get_signal_by_name(signal)
    for value, named in sig.choices.items():
        if str(named) == name:
            return int(value)
    raise KeyError(f"{message}.{signal} has no value named {name}")


def cycle_time_s(db, message: str) -> float:
    """The DBC's GenMsgCycleTime of a message, in seconds."""
    ms = db.get_message_by_name(message).cycle_time
    if not ms:
        raise KeyError(f"{message} has no cycle time in the DBC")
    return ms / 1000.0


def upload_max_bytes(db) -> int:
    """The largest blob one upload carries, header included: 2^Seg segments of Data bytes
    (the DBC's DATA_N1 layout: 16384 x 6 = 98304)."""
    return (signal_max(db, "DATA_N1", "Seg") + 1) * seg_bytes(db)


def joint_blob(table, joint: int):
    """The upload blob of one joint: the table's whole header (64 bytes in version 1, 192 in
    version 2) followed by that joint's block of records (2 or 4 bytes a sample), as
    scara_vtab_blob cuts it (scara_ref.vtab.joint_blob, checked against the C there).

    table: a path or the bytes of a .vtab file, checked whole by scara_ref.vtab (a VtabError,
    which is a ValueError, names what is wrong). Returns (blob, joint_crc, header)."""
    if isinstance(table, (bytes, bytearray, memoryview)):
        data, name = bytes(table), "<bytes>"
    else:
        data, name = Path(table).read_bytes(), str(table)
    header, _ = vtab.decode_vtab(data, name)
    if not 0 <= joint < header["n_joints"]:
        raise ValueError(f"{name}: no joint {joint + 1} (the table has {header['n_joints']})")
    return vtab.joint_blob(data, joint), header["joint_crc"][joint], header


crc32c = vtab.crc32c
