"""The DBC is the single source of truth: per-node copies agree, every message round-trips,
the committed C code is what cantools generates from it, and golden frames match the C
test (tests/firmware/test_fw_drive.c, test_fw_proto_GoldenFrames)."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools" / "can"))
import scara_canlib as lib  # noqa: E402

DB = lib.load_dbc()
PER_NODE = ["EMCY", "STATUS", "CTRL", "DATA", "HB"]
BASE = {"EMCY": 0x080, "STATUS": 0x180, "CTRL": 0x200, "DATA": 0x280, "HB": 0x700}


def layout(m):
    return [(s.name, s.start, s.length, s.byte_order, s.is_signed, s.multiplexer_ids)
            for s in m.signals], m.length


@pytest.mark.parametrize("kind", PER_NODE)
def test_can_dbc_per_node_copies_identical(kind):
    ref = DB.get_message_by_name(f"{kind}_N1")
    for n in range(2, 5):
        m = DB.get_message_by_name(f"{kind}_N{n}")
        assert m.frame_id == BASE[kind] + n
        assert layout(m) == layout(ref)
    if kind == "CTRL":
        assert layout(DB.get_message_by_name("CTRL_ALL")) == layout(ref)


def test_can_dbc_ids_follow_function_node_and_abort_is_highest():
    assert DB.get_message_by_name("NMT").frame_id == 0
    assert min(m.frame_id for m in DB.messages) == 0
    assert all(m.byte_order == "little_endian" for m in DB.messages for m in m.signals)


def test_can_dbc_every_message_round_trips():
    for m in DB.messages:
        if m.is_multiplexed():
            mux = m.signal_tree[0]
            (name, choices), = mux.items()
            for val, names in choices.items():
                sig = {name: val}
                sig.update({s: 1 for s in names})
                sig.update({s.name: 1 for s in m.signals if not s.multiplexer_ids and s.name != name})
                assert m.decode(m.encode(sig), decode_choices=False) == sig
        else:
            # the extreme raw value of each signal, negative for signed ones
            sig = {s.name: -(1 << (s.length - 1)) if s.is_signed else (1 << s.length) - 1 for s in m.signals}
            assert m.decode(m.encode(sig, scaling=False), decode_choices=False, scaling=False) == sig


def test_can_dbc_golden_frames_match_c():
    c = DB.get_message_by_name("CTRL_N1")
    assert c.encode({"Opcode": 16, "Sid": 0x21, "BeginLen": 30064, "BeginWindow": 64,
                     "BeginJoint": 1}) == bytes([0x10, 0x21, 0x70, 0x75, 0, 0, 0x40, 0x01])
    d = DB.get_message_by_name("DATA_N1")
    assert d.encode({"Seg": 0x1234, "Tag": 2, "Data": 0x665544332211}) == \
        bytes([0x34, 0x92, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66])
    h = DB.get_message_by_name("HB_N1")
    assert h.encode({"State": 5, "Seq": 9, "Proto": 1, "Flags": 2, "Fault": 0xFF05}) == \
        bytes([5, 9, 1, 2, 5, 0xFF])
    assert lib.crc32c(b"123456789") == 0xE3069283


def test_can_dbc_generated_c_is_up_to_date():
    r = subprocess.run(["bash", "firmware/protocol/regen.sh", "--check"], cwd=REPO,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
