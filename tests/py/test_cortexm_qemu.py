"""The Cortex-M4 image runs: booted on QEMU's netduinoplus2 (STM32F405), it plays an embedded
table through the drive core and the protocol's frames (firmware/port/cortexm/selftest.h).

Each case exports a table with `scara-vtab-tool export-c`, builds the image for one node
(`make firmware-qemu`), boots it (firmware/port/cortexm/qemu_run.sh, deterministic icount
time, bounded by a timeout) and checks, against the table read here by the NumPy reference's
own reader and CRC (scara_ref.vtab), never against the firmware's figures:
  - the UART: reset handler (.data copied, .bss zeroed, on power-on and again after a warm
    reset through SYSRESETREQ, the vector an IWDG reset takes), SysTick-driven playback to
    DONE, the played-sample CRC (port, core and DONE frame) equal to the joint's CRC, no
    voltage outside RUNNING, the watchdog fed after every tick, the stack high-water mark
    within the linker's reservation;
  - QEMU's log of the registers it does not model (RCC, GPIO, TIM1, IWDG): every boot
    drives the bridge pins low before touching anything else, PA8 reaches TIM1 only at duty
    0, the IWDG is started with the documented prescaler and reload and fed once per healthy
    tick, and the PWM duty and direction written for every sample are the table's.
"""

import os
import re
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from scara_ref.vtab import crc32c, decode_vtab, encode_vtab

RUN = ROOT / "firmware" / "port" / "cortexm" / "qemu_run.sh"
BUILD_TIMEOUT = 300  # s: compiles six files and links; a wedged make fails the test
QEMU_TIMEOUT = 120  # s: the longest case plays 33 s of virtual time in about a second
STACK_RESERVED = 768  # firmware/port/cortexm/stm32f4.ld: _stack_size
# firmware/port/cortexm/board.h: pins, PWM and watchdog settings
PWM_TOP, VBUS_MV = 4199, 24000
PA8, PB0 = 8, 0
IWDG_PRESCALER_CODE, IWDG_RELOAD = 0, 39
# register offsets (RM0090)
RCC_AHB1ENR, GPIO_MODER, GPIO_BSRR, GPIO_AFRH = 0x30, 0x00, 0x18, 0x24
TIM_CCR1 = 0x34
IWDG_KR, IWDG_PR, IWDG_RLR = 0x0, 0x4, 0x8
# QEMU 7.2 maps "IWDG" and "I2S2ext" at the same address; the log may name either
IWDG_NAMES = {"IWDG", "I2S2ext"}

LOG_LINE = re.compile(r"^(?P<dev>\S+): unimplemented device (?P<op>read|write)\s+\(size \d+, "
                      r"offset 0x(?P<off>[0-9a-f]+)(?:, value 0x(?P<val>[0-9a-f]+))?\)")


def build_and_boot(table_file, node, workdir):
    outdir = workdir / f"n{node}"
    make = subprocess.run(["make", "--no-print-directory", "firmware-qemu", f"FW_QEMU_TABLE={table_file}",
                           f"FW_QEMU_NODE={node}", f"FW_QEMU_DIR={outdir}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    assert make.returncode == 0, make.stdout + make.stderr
    elf = outdir / "scara-drive-selftest.elf"
    log = outdir / "unimp.log"
    run = subprocess.run(["bash", str(RUN), str(elf), str(log)], capture_output=True, text=True,
                         timeout=QEMU_TIMEOUT + 30, env={**os.environ, "QEMU_TIMEOUT": str(QEMU_TIMEOUT)})
    return run, log


def fields(uart, kind):
    """key=value fields of the first 'selftest: KIND ...' line."""
    for line in uart.splitlines():
        if line.startswith(f"selftest: {kind}"):
            return dict(f.split("=", 1) for f in line.split()[1:] if "=" in f)
    raise AssertionError(f"no 'selftest: {kind}' line in:\n{uart}")


def writes_per_boot(log):
    """The register writes of each boot: lists of (device, offset, value). A boot begins with
    the reset handler's RCC_AHB1ENR write (nothing else writes that register)."""
    boots = []
    for line in log.read_text().splitlines():
        m = LOG_LINE.match(line)
        if not m or m["op"] != "write":
            continue
        w = (m["dev"], int(m["off"], 16), int(m["val"], 16))
        if w[0] == "RCC" and w[1] == RCC_AHB1ENR:
            boots.append([])
        assert boots, f"a register write before the reset handler's first: {line}"
        boots[-1].append(w)
    return boots


def expected_outputs(samples, lsb_uv):
    """(PB0 BSRR value, TIM1 CCR1) for each sample, from board.h's documented formula."""
    uv = samples.astype(np.int64) * lsb_uv
    mv = np.abs(uv) // 1000
    duty = np.minimum(mv * PWM_TOP // VBUS_MV, PWM_TOP)
    direction = np.where(uv < 0, 1 << PB0, 1 << (PB0 + 16))
    return list(zip(direction.tolist(), duty.tolist()))


def check_run(table_file, node, workdir):
    data = table_file.read_bytes()
    header, samples = decode_vtab(data, str(table_file))
    joint = node - 1
    n = header["n_samples"]
    joint_samples = samples[joint]
    joint_crc = crc32c(joint_samples.astype("<i2").tobytes())
    assert joint_crc == header["joint_crc"][joint]

    run, log = build_and_boot(table_file, node, workdir)
    uart = run.stdout
    assert run.returncode == 0, f"QEMU exited {run.returncode}\n{uart}\n{run.stderr}"

    # ---- UART ----
    boot1, boot2 = fields(uart, "boot=1"), fields(uart, "boot=2")
    for b in (boot1, boot2):
        assert b["data"] == "ok" and b["bss"] == "ok", uart
        assert (b["can"], b["node"], b["joint"]) == ("absent", str(node), str(joint))
    assert int(fields(uart, "loaded")["crc"], 16) == joint_crc
    done = fields(uart, "done")
    assert int(done["samples"]) == n
    for key in ("port_crc", "core_crc", "done_crc"):
        assert int(done[key], 16) == joint_crc, f"{key} {done[key]} != table 0x{joint_crc:08X}"
    assert done["state"] == "DONE" and int(done["fault"], 16) == 0
    assert int(done["outside_running"]) == 0
    ticks, fed = int(done["ticks"]), int(done["fed"])
    assert ticks > n and fed == ticks, "every tick of a clean run is healthy"
    assert int(done["stack"]) <= STACK_RESERVED
    assert "selftest: end ok" in uart

    # ---- registers QEMU does not model ----
    boots = writes_per_boot(log)
    assert len(boots) == 2, f"{len(boots)} boots in the register log"
    outputs_off = [("RCC", RCC_AHB1ENR, 0x3), ("GPIOA", GPIO_BSRR, 1 << (PA8 + 16)),
                   ("GPIOB", GPIO_BSRR, 1 << (PB0 + 16)), ("GPIOA", GPIO_MODER, 1 << (2 * PA8)),
                   ("GPIOB", GPIO_MODER, 1 << (2 * PB0))]
    for w in boots:
        assert w[:5] == outputs_off, f"a boot does not begin with 0 V: {w[:6]}"
        ccr1 = [i for i, x in enumerate(w) if x[:2] == ("timer[1]", TIM_CCR1)]
        af = [i for i, x in enumerate(w) if x[:2] == ("GPIOA", GPIO_AFRH)]
        assert ccr1 and af and w[ccr1[0]][2] == 0 and ccr1[0] < af[0], "PA8 reached TIM1 before duty 0"
    w = boots[0]
    iwdg = [(off, val) for dev, off, val in w if dev in IWDG_NAMES]
    assert iwdg[:5] == [(IWDG_KR, 0xCCCC), (IWDG_KR, 0x5555), (IWDG_PR, IWDG_PRESCALER_CODE),
                        (IWDG_RLR, IWDG_RELOAD), (IWDG_KR, 0xAAAA)]
    feeds = sum(1 for x in iwdg if x == (IWDG_KR, 0xAAAA))
    assert feeds == fed + 1, "one feed in board_init, then one per healthy tick"
    assert all(x == (IWDG_KR, 0xAAAA) for x in iwdg[5:]), "the IWDG set-up is never changed"

    # every b_output writes PB0 (BSRR) then CCR1: the last n + 1 are the samples, then DONE's 0 V
    pairs = [(w[i][2], w[i + 1][2]) for i in range(len(w) - 1)
             if w[i][:2] == ("GPIOB", GPIO_BSRR) and w[i + 1][:2] == ("timer[1]", TIM_CCR1)]
    want = expected_outputs(joint_samples, header["lsb_uv"][joint]) + [(1 << (PB0 + 16), 0)]
    got = pairs[-(n + 1):]
    assert len(got) == n + 1
    bad = [k for k in range(n + 1) if got[k] != want[k]]
    assert not bad, f"{len(bad)} outputs differ, first at sample {bad[0]}: {got[bad[0]]} != {want[bad[0]]}"
    assert all(p == (1 << (PB0 + 16), 0) for p in pairs[:-(n + 1)]), "a voltage before RUNNING"
    return done


@pytest.mark.parametrize("node", [1, 2])
def test_cortexm_image_plays_the_planned_thesis_table_in_qemu(node, planned, tmp_path):
    # a version-1 table: this image's port has no encoder, and a drive without one refuses a
    # version-2 (closed-loop) table (firmware/protocol/README.md, "Upload")
    outdir = planned("thesis_spiral", "--table-version", "1")
    check_run(outdir / "table.vtab", node, tmp_path)


def test_cortexm_image_plays_a_full_capacity_table_on_its_third_joint_in_qemu(tmp_path):
    """32 768 samples (SCARA_DRIVE_MAX_SAMPLES) of a 3-joint table, node 3 (joint 2): a
    random walk over the whole +-24 V range of the bridge (both signs, the clamp at 100 %)."""
    rng = np.random.default_rng(20240612)
    n = 32768
    walk = np.cumsum(rng.integers(-900, 901, size=(3, n)), axis=1)
    samples = np.clip(walk, -24000, 24000)
    samples[:, [0, -1]] = 0
    samples[2, 100:110] = [24000, -24000, 23999, -23999, 1, -1, 999, -999, 1000, -1000]
    table = tmp_path / "walk.vtab"
    table.write_bytes(encode_vtab(samples.astype(np.int64), period_ns=1_000_000, lsb_uv=[1000] * 3))
    done = check_run(table, 3, tmp_path)
    print(f"stack high-water {done['stack']} B of {STACK_RESERVED}")
