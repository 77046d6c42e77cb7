"""The DBC is the single source of truth: per-node copies agree, every message round-trips,
the committed C code is what cantools generates from it, and golden frames match the C
test (tests/firmware/test_fw_drive.c, test_fw_proto_GoldenFrames)."""
import re
import subprocess
from pathlib import Path

import pytest
import scara_can
from scara_can.protocol import crc32c

REPO = Path(__file__).resolve().parents[2]
DB = scara_can.load_dbc()
PER_NODE = ["EMCY", "STATUS", "CTRL", "DATA", "LOG", "HB"]
BASE = {"EMCY": 0x080, "STATUS": 0x180, "CTRL": 0x200, "DATA": 0x280, "LOG": 0x380, "HB": 0x700}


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
    assert h.encode({"State": 5, "Seq": 9, "Proto": 1, "FlagFault": 0, "FlagHostAlive": 1,
                     "FlagLoaded": 0, "FlagBusErr": 0, "Fault": 0xFF05}) == \
        bytes([5, 9, 1, 2, 5, 0xFF])
    assert crc32c(b"123456789") == 0xE3069283


def test_can_dbc_generated_c_is_up_to_date():
    r = subprocess.run(["bash", "firmware/protocol/regen.sh", "--check"], cwd=REPO,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_can_dbc_shipped_in_the_package_is_the_protocols_one_file():
    assert scara_can.DBC_PATH.resolve() == (REPO / "firmware/protocol/scara_can.dbc").resolve()


def test_can_dbc_periodic_frames_carry_their_cycle_times():
    assert DB.get_message_by_name("HOST_HB").cycle_time == 10
    for n in range(1, 5):
        assert DB.get_message_by_name(f"HB_N{n}").cycle_time == 100
        assert DB.get_message_by_name(f"LOG_N{n}").cycle_time == 1


def test_can_dbc_emergency_codes_are_a_value_table_shared_by_emcy_and_heartbeat():
    for n in range(1, 5):
        code = DB.get_message_by_name(f"EMCY_N{n}").get_signal_by_name("Code").choices
        fault = DB.get_message_by_name(f"HB_N{n}").get_signal_by_name("Fault").choices
        assert {k: str(v) for k, v in code.items()} == {k: str(v) for k, v in fault.items()}
    assert str(code[0x8130]) == "HB_LOST" and str(code[0xFF09]) == "HALT"


def test_can_dbc_flag_bytes_are_bit_signals():
    hb = DB.get_message_by_name("HB_N1")
    flags = [s for s in hb.signals if s.name.startswith("Flag")]
    assert [(s.name, s.start, s.length) for s in flags] == [
        ("FlagFault", 24, 1), ("FlagHostAlive", 25, 1), ("FlagLoaded", 26, 1), ("FlagBusErr", 27, 1)]
    st = DB.get_message_by_name("STATUS_N1")
    assert {s.name: s.start for s in st.signals if s.name.startswith("Ack") and s.length == 1} == {
        "AckNack": 40, "AckComplete": 41, "AckReply": 42}


def test_can_dbc_counter_names_of_the_linux_drive_are_the_dbcs():
    """scara-drive's END line names the counters; they are the DBC's CntIndex values, in order
    (the C enum is checked against the same table at compile time)."""
    choices = DB.get_message_by_name("STATUS_N1").get_signal_by_name("CntIndex").choices
    want = [str(choices[i]).lower() for i in sorted(choices)]
    src = (REPO / "firmware/port/linux/main.c").read_text()
    block = re.search(r"names\[SCARA_CNT_LAST\] = \{(.*?)\};", src, re.S).group(1)
    assert re.findall(r'"(\w+)"', block) == want


def test_can_dbc_every_emergency_code_is_the_drives_and_the_readmes():
    """The drive raises the DBC's codes by name (scara_proto.h's SCARA_EMCY_* are the generated
    *_CHOICE macros, so a code missing from the DBC does not compile); this checks the other
    direction and the places a number is written again for the reader: every DBC code has its
    alias and is raised by the drive core, the hex in the alias comments is the DBC's, and the
    protocol README's fault table lists exactly the DBC's codes with their names."""
    code = {int(v): str(n) for v, n in
            DB.get_message_by_name("EMCY_N1").get_signal_by_name("Code").choices.items()}
    assert code[0x8611] == "FOLLOWING" and code[0x7305] == "ENCODER"  # the closed loop's
    proto = (REPO / "firmware/protocol/scara_proto.h").read_text()
    alias = re.findall(r"#define SCARA_EMCY_(\w+)[ \t]+SCARA_CAN_EMCY_N1_CODE_(\w+)_CHOICE"
                       r"[ \t]*(?:/\* (0x[0-9A-Fa-f]{4}))?", proto)
    assert all(a == c for a, c, _ in alias), alias
    assert sorted(a for a, _, _ in alias) == sorted(code.values())
    names = {n: v for v, n in code.items()}
    for a, _, hexv in alias:
        assert not hexv or int(hexv, 16) == names[a], (a, hexv)
    core = (REPO / "firmware/core/scara_drive.c").read_text()
    raised = set(re.findall(r"(?:fault|send_emcy)\(d, SCARA_EMCY_(\w+)", core))
    assert raised == set(code.values()), raised  # NONE too: Code 0 when cleared
    readme = (REPO / "firmware/protocol/README.md").read_text()
    table = readme[readme.index("| cause | detection | EMCY code"):]
    table = table[:table.index("\n\n")]
    rows = re.findall(r"\| (0x[0-9A-F]{4}) (\w+)", table)
    assert sorted((int(h, 16), n) for h, n in rows) == sorted(
        (v, n) for v, n in code.items() if v != 0)


# The numbers the Python host (scara_can.protocol, scara_can.stream) shares with the C side,
# printed by a program compiled against firmware/protocol and the C host engine
# (scara_host_default_opts) and against the kernel's SocketCAN header.
C_CONSTANTS = r"""
#include <linux/can/error.h>
#include <stdio.h>
#include "scara_host.h"
#include "scara_proto.h"
int main(void)
{
    scara_host_opts_t o;
    scara_host_default_opts(&o);
    printf("SEG_BYTES %u\nMAX_SEGS %u\nNODE_MASK %u\nFN_MASK %u\nPROTO_VERSION %u\n",
           SCARA_PROTO_SEG_BYTES, SCARA_PROTO_MAX_SEGS, SCARA_PROTO_NODE_MASK, SCARA_PROTO_FN_MASK,
           SCARA_PROTO_VERSION);
    printf("start_copies %u\nstart_copy_gap_us %u\nstart_delay_us %u\nctrl_retry_us %u\n"
           "max_ctrl_tries %u\nCAN_ERR_BUSOFF %u\n", o.start_copies, o.start_copy_gap_us,
           o.start_delay_us, o.ctrl_retry_us, o.max_ctrl_tries, (unsigned)CAN_ERR_BUSOFF);
    return 0;
}
"""


@pytest.fixture(scope="module")
def c_constants(tmp_path_factory):
    d = tmp_path_factory.mktemp("c_constants")
    (d / "main.c").write_text(C_CONSTANTS)
    srcs = ["firmware/host/scara_host.c", "firmware/protocol/generated/scara_can.c", "lib/vtab/scara_vtab.c",
            "lib/vtab/scara_crc32c.c", "lib/core/scara_status.c"]
    inc = [f"-I{REPO / p}" for p in ("firmware/host", "firmware/protocol", "firmware/protocol/generated",
                                     "lib/core", "lib/vtab")]
    cc = subprocess.run(["gcc", "-std=c11", "-O1", *inc, str(d / "main.c"), *(str(REPO / s) for s in srcs),
                         "-lm", "-o", str(d / "consts")], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    out = subprocess.run([str(d / "consts")], capture_output=True, text=True, check=True).stdout
    return {k: int(v) for k, v in (line.split() for line in out.splitlines())}


def test_can_python_protocol_numbers_are_the_c_protocols_and_the_dbcs(c_constants):
    from scara_can import protocol
    assert protocol.SEG_BYTES == c_constants["SEG_BYTES"] == 6  # Data:48
    assert protocol.seg_bytes(DB) == protocol.SEG_BYTES
    assert protocol.upload_max_bytes(DB) == c_constants["MAX_SEGS"] * c_constants["SEG_BYTES"] == 98304
    assert protocol.NODE_MASK == c_constants["NODE_MASK"]
    assert protocol.FN_MASK == c_constants["FN_MASK"]
    assert protocol.PROTO_VERSION == c_constants["PROTO_VERSION"]
    # the masks split every identifier of the DBC into function and node without overlap
    assert protocol.NODE_MASK & protocol.FN_MASK == 0
    for m in DB.messages:
        assert m.frame_id & (protocol.NODE_MASK | protocol.FN_MASK) == m.frame_id


def test_can_python_streamer_defaults_are_the_c_hosts(c_constants):
    from scara_can import stream
    assert stream.START_COPIES == c_constants["start_copies"]
    assert round(stream.START_COPY_GAP_S * 1e6) == c_constants["start_copy_gap_us"]
    assert round(stream.START_DELAY_S * 1e6) == c_constants["start_delay_us"]
    assert round(stream.CTRL_RETRY_S * 1e6) == c_constants["ctrl_retry_us"]
    assert stream.MAX_CTRL_TRIES == c_constants["max_ctrl_tries"]
    assert stream.CAN_ERR_BUSOFF == c_constants["CAN_ERR_BUSOFF"]
