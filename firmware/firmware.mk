# firmware/firmware.mk: the drive firmware, the CAN host tools and their tests.
# Included by the top Makefile; only adds programs, test suites and the targets
# `firmware` (Cortex-M4 image + size) and `fuzz` (libFuzzer budget).
#
#   build/bin/scara-drive              Linux sim-drive (SocketCAN + timerfd)
#   build/tests/firmware/test_fw_*     Unity suites (core, protocol, fault matrix)
#   build/cortexm-fw/scara-drive.elf   Cortex-M4 image (STM32F4-like), `make firmware`
#   build/fuzz/fuzz_drive_frames       libFuzzer harness, `make fuzz [FUZZ_SECONDS=N]`
#   build/fwbench/tick_bench           host build of the core for callgrind (tools/bench)

# Include paths by layer: the drive core and the Cortex-M image see only the protocol, the core
# and the table format; the host engine and the Linux port add their folders; only the test
# sources see tests/firmware and Unity.
FW_CORE_INC := -Ifirmware/core -Ifirmware/protocol -Ifirmware/protocol/generated -Ilib/core \
               -Ilib/vtab
FW_HOST_INC := $(FW_CORE_INC) -Ifirmware/host -Ifirmware/port/linux
FW_TEST_INC := $(FW_HOST_INC) -Ifirmware/port/fake -Itests/firmware -I$(UNITY_DIR)/src
FW_HDRS  := $(wildcard firmware/core/*.h firmware/protocol/*.h firmware/protocol/generated/*.h \
              firmware/host/*.h firmware/port/linux/*.h firmware/port/fake/*.h tests/firmware/*.h lib/vtab/*.h \
              lib/core/scara_status.h)
FW_CFLAGS := $(CSTD) $(WARN) -O2 -g

# the drive core and what it shares with the host: generated pack/unpack, table format, CRC
FW_CORE_SRC := firmware/core/scara_drive.c firmware/core/scara_ctrl.c firmware/protocol/generated/scara_can.c \
               lib/vtab/scara_vtab.c lib/vtab/scara_crc32c.c
FW_CORE_OBJS := $(patsubst %.c,$(BUILD)/obj/fw/%.o,$(FW_CORE_SRC))
# the host protocol engine (firmware/host) and the Linux SocketCAN socket (firmware/port/linux)
FW_HOST_OBJS := $(BUILD)/obj/fw/firmware/host/scara_host.o
FW_SOCKETCAN_OBJS := $(BUILD)/obj/fw/firmware/port/linux/scara_socketcan.o

$(BUILD)/obj/fw/%.o: %.c $(FW_HDRS)
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) $(FW_CORE_INC) -c $< -o $@

$(BUILD)/obj/fw/firmware/host/%.o: firmware/host/%.c $(FW_HDRS)
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) $(FW_HOST_INC) -c $< -o $@

$(BUILD)/obj/fw/firmware/port/linux/%.o: firmware/port/linux/%.c $(FW_HDRS)
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) -D_GNU_SOURCE $(FW_HOST_INC) -c $< -o $@

$(BUILD)/obj/fwunity/%.o: %.c $(FW_HDRS)
	@mkdir -p $(@D)
	$(CC) $(FW_CFLAGS) $(UNITY_DEFS) $(FW_TEST_INC) -c $< -o $@

# ---- Linux sim-drive --------------------------------------------------------------------

# scara-drive is a program of the CLI layer too (tools/cli/cli.c: arguments, exit codes)
$(BUILD)/obj/fw/firmware/port/linux/main.o: FW_HOST_INC += -Itools/cli
$(BUILD)/obj/fwasan/firmware/port/linux/main.o: FW_HOST_INC += -Itools/cli
$(BUILD)/bin/scara-drive: $(BUILD)/obj/fw/firmware/port/linux/main.o \
                          $(BUILD)/obj/fw/firmware/port/linux/sim_plant.o $(FW_SOCKETCAN_OBJS) \
                          $(FW_CORE_OBJS) $(BUILD)/obj/host/tools/cli/cli.o
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

FW_BINS += $(BUILD)/bin/scara-drive

# ---- scara-stream: the top Makefile builds it from tools/cli/scara_stream.c + libscara.a;
# the host engine, the socket and the generated pack/unpack go in front of the library.
STREAM_EXTRA_OBJS := $(FW_HOST_OBJS) $(FW_SOCKETCAN_OBJS) \
                     $(BUILD)/obj/fw/firmware/protocol/generated/scara_can.o
$(BUILD)/bin/scara-stream: $(STREAM_EXTRA_OBJS)
$(foreach v,host float asan,$(BUILD)/obj/$(v)/tools/cli/scara_stream.o): EXTRA_INC := $(FW_HOST_INC)
$(foreach v,host float asan,$(BUILD)/obj/$(v)/tools/cli/scara_stream.o): $(FW_HDRS)

# ---- the CAN programs under AddressSanitizer + UBSan (leak checks on), engine and socket
# sanitized too: build/asan/bin/scara-stream (the top Makefile's rule, these extra objects) and
# build/asan/bin/scara-drive, both part of `make asan-tools`; tests/py/test_can_cli.py runs
# their error paths, where a leak would turn a documented exit code into 1.
FW_ASAN_CFLAGS := $(CFLAGS_asan) $(WARN) -D_GNU_SOURCE
$(BUILD)/obj/fwasan/%.o: %.c $(FW_HDRS)
	@mkdir -p $(@D)
	$(CC) $(FW_ASAN_CFLAGS) $(FW_HOST_INC) -c $< -o $@

fwasan = $(patsubst %.c,$(BUILD)/obj/fwasan/%.o,$(1))
STREAM_EXTRA_OBJS_asan := $(call fwasan,firmware/host/scara_host.c \
                            firmware/port/linux/scara_socketcan.c \
                            firmware/protocol/generated/scara_can.c)
$(BUILD)/asan/bin/scara-drive: $(call fwasan,firmware/port/linux/main.c \
                                 firmware/port/linux/sim_plant.c \
                                 firmware/port/linux/scara_socketcan.c $(FW_CORE_SRC)) \
                               $(BUILD)/obj/asan/tools/cli/cli.o
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS_asan) -o $@ $^ -lm
asan-tools: $(BUILD)/asan/bin/scara-drive

# ---- scara-sim: version-2 tables play through the real drive cores (tools/cosim), so these
# objects (built by the generic host/asan rules, with the drive's headers on their include
# path) go in front of the library on its link line, in the host and the ASan build.
COSIM_INC := $(FW_CORE_INC) -Itools/cosim
sim_extra_objs = $(BUILD)/obj/$(1)/tools/cosim/scara_cosim.o $(BUILD)/obj/$(1)/firmware/core/scara_drive.o \
                 $(BUILD)/obj/$(1)/firmware/core/scara_ctrl.o \
                 $(BUILD)/obj/$(1)/firmware/protocol/generated/scara_can.o
$(BUILD)/bin/scara-sim: $(call sim_extra_objs,host)
$(BUILD)/asan/bin/scara-sim: $(call sim_extra_objs,asan)
$(foreach v,host asan,$(BUILD)/obj/$(v)/tools/cli/scara_sim.o $(call sim_extra_objs,$(v))): EXTRA_INC := $(COSIM_INC)
$(foreach v,host asan,$(BUILD)/obj/$(v)/tools/cli/scara_sim.o $(call sim_extra_objs,$(v))): $(FW_HDRS) $(wildcard tools/cosim/*.h)

# ---- Unity suites -----------------------------------------------------------------------

# the fake port (firmware/port/fake: a clock the caller sets, frames into one drive) of the
# fixtures and of the tick benchmark; built like the core, without Unity
FW_FAKE_PORT_OBJ := $(BUILD)/obj/fw/firmware/port/fake/fw_fake_port.o
FW_TEST_SUPPORT := $(BUILD)/obj/fwunity/tests/firmware/fw_sim.o $(FW_FAKE_PORT_OBJ) $(FW_HOST_OBJS) \
                   $(FW_CORE_OBJS) $(BUILD)/obj/host/unity.o

$(BUILD)/tests/firmware/test_fw_%: $(BUILD)/obj/fwunity/tests/firmware/test_fw_%.o $(FW_TEST_SUPPORT)
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

# the Cortex-M port's pure parts (clock, watchdog policy) on the host, with the real core
FW_PORT_HOST_OBJS := $(BUILD)/obj/fw/firmware/port/cortexm/cm_clock.o \
                     $(BUILD)/obj/fw/firmware/port/cortexm/cm_wdg.o
$(BUILD)/obj/fwunity/tests/firmware/test_fw_cortexm.o: FW_CFLAGS += -Ifirmware/port/cortexm
$(BUILD)/obj/fw/firmware/port/cortexm/%.o: FW_CFLAGS += -Ifirmware/port/cortexm
$(BUILD)/tests/firmware/test_fw_cortexm: $(BUILD)/obj/fwunity/tests/firmware/test_fw_cortexm.o \
        $(FW_PORT_HOST_OBJS) $(FW_FAKE_PORT_OBJ) $(FW_CORE_OBJS) $(BUILD)/obj/host/unity.o
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

FW_TEST_BINS += $(patsubst tests/firmware/%.c,$(BUILD)/tests/firmware/%,$(wildcard tests/firmware/test_fw_*.c))

# ---- callgrind bench build (host, -O2, no sanitizers) ------------------------------------

$(BUILD)/obj/fw/firmware/bench/tick_bench.o: FW_CFLAGS += -Ifirmware/port/fake
$(BUILD)/fwbench/tick_bench: $(BUILD)/obj/fw/firmware/bench/tick_bench.o $(FW_FAKE_PORT_OBJ) $(FW_CORE_OBJS)
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

# ---- Cortex-M4 image -------------------------------------------------------------------

FW_ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 $(CSTD) $(WARN) -Os \
                -ffunction-sections -fdata-sections -DSCARA_USE_FLOAT $(FW_CORE_INC)
FW_ARM_LDFLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -nostartfiles \
                  --specs=nano.specs -Wl,--gc-sections -T firmware/port/cortexm/stm32f4.ld
FW_PORT_SRC := $(addprefix firmware/port/cortexm/,main.c startup.c board.c cm_clock.c cm_wdg.c)
FW_PORT_HDRS := $(wildcard firmware/port/cortexm/*.h)
FW_ARM_SRC := $(FW_CORE_SRC) $(FW_PORT_SRC)
FW_ARM_OBJS := $(patsubst %.c,$(BUILD)/cortexm-fw/%.o,$(FW_ARM_SRC))
FW_ARM_CORE_OBJS := $(patsubst %.c,$(BUILD)/cortexm-fw/%.o,$(FW_CORE_SRC))
FW_ELF := $(BUILD)/cortexm-fw/scara-drive.elf

$(BUILD)/cortexm-fw/%.o: %.c $(FW_HDRS) $(FW_PORT_HDRS)
	@mkdir -p $(@D)
	$(ARM_CC) $(FW_ARM_FLAGS) -c $< -o $@

$(FW_ELF): $(FW_ARM_OBJS) firmware/port/cortexm/stm32f4.ld
	$(ARM_CC) $(FW_ARM_LDFLAGS) -Wl,-Map=$(BUILD)/cortexm-fw/scara-drive.map -o $@ $(FW_ARM_OBJS)

.PHONY: firmware firmware-qemu fuzz fw-regen-check
firmware: $(FW_ELF)
	@$(ARM_SIZE) $(FW_ELF)
	@bash firmware/port/cortexm/size_report.sh $(FW_ELF)

# ---- the same image for QEMU's netduinoplus2 (STM32F405), playing an embedded table --------
#   make firmware-qemu FW_QEMU_TABLE=OUT/table.vtab [FW_QEMU_NODE=1] [FW_QEMU_DIR=DIR]
# builds DIR/scara-drive-selftest.elf (SCARA_FW_SELFTEST: selftest.c stands in for the CAN
# bus, which QEMU does not model); firmware/port/cortexm/qemu_run.sh runs it.
FW_QEMU_NODE ?= 1
FW_QEMU_DIR ?= $(BUILD)/cortexm-qemu/n$(FW_QEMU_NODE)
FW_QEMU_ELF := $(FW_QEMU_DIR)/scara-drive-selftest.elf
FW_QEMU_OBJS := $(patsubst firmware/port/cortexm/%.c,$(FW_QEMU_DIR)/%.o,\
                  $(FW_PORT_SRC) firmware/port/cortexm/selftest.c)

$(FW_QEMU_DIR)/selftest_table.h: $(FW_QEMU_TABLE) $(BUILD)/bin/scara-vtab-tool
	@[ -n "$(FW_QEMU_TABLE)" ] || { echo "firmware-qemu: set FW_QEMU_TABLE=TABLE.vtab" >&2; exit 1; }
	@mkdir -p $(@D)
	$(BUILD)/bin/scara-vtab-tool export-c $(FW_QEMU_TABLE) -o $@ --name selftest_table

$(FW_QEMU_DIR)/%.o: firmware/port/cortexm/%.c $(FW_QEMU_DIR)/selftest_table.h $(FW_HDRS) $(FW_PORT_HDRS)
	$(ARM_CC) $(FW_ARM_FLAGS) -DSCARA_FW_SELFTEST -DDRIVE_NODE=$(FW_QEMU_NODE)u -I$(FW_QEMU_DIR) \
	    -c $< -o $@

$(FW_QEMU_ELF): $(FW_QEMU_OBJS) $(FW_ARM_CORE_OBJS) firmware/port/cortexm/stm32f4.ld
	$(ARM_CC) $(FW_ARM_LDFLAGS) -Wl,-Map=$(FW_QEMU_DIR)/scara-drive-selftest.map -o $@ \
	    $(FW_QEMU_OBJS) $(FW_ARM_CORE_OBJS)

firmware-qemu: $(FW_QEMU_ELF)
	@$(ARM_SIZE) $(FW_QEMU_ELF)

# ---- libFuzzer ---------------------------------------------------------------------------
# make fuzz-drive [FUZZ_SECONDS=N | FUZZ_RUNS=N] [FUZZ_JOBS=J]: a time or an execution budget
# (FUZZ_RUNS is the total over J parallel jobs); the seeds are tests/fuzz/seeds-drive, new
# units go to build/fuzz/corpus-drive. The last line is the total of executions.

FUZZ_SECONDS ?= 60
FUZZ_RUNS ?=
FUZZ_JOBS ?= 1
FUZZ_CC ?= clang
FUZZ_SRC := tests/fuzz/fuzz_drive_frames.c $(FW_CORE_SRC)
$(BUILD)/fuzz/fuzz_drive_frames: $(FUZZ_SRC) $(FW_HDRS)
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    $(FW_CORE_INC) -DSCARA_DRIVE_MAX_SAMPLES=512u -Itests/fuzz -o $@ $(FUZZ_SRC) -lm

.PHONY: fuzz-drive
fuzz-drive: $(BUILD)/fuzz/fuzz_drive_frames
	@bash tests/fuzz/run_budget.sh $(BUILD)/fuzz/fuzz_drive_frames "$(FUZZ_SECONDS)" \
	    "$(FUZZ_RUNS)" "$(FUZZ_JOBS)" $(BUILD)/fuzz/corpus-drive tests/fuzz/seeds-drive -- \
	    -max_len=512

fuzz: fuzz-drive

fw-regen-check:
	@bash firmware/protocol/regen.sh --check
