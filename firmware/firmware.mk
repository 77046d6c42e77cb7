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
FW_TEST_INC := $(FW_HOST_INC) -Itests/firmware -I$(UNITY_DIR)/src
FW_HDRS  := $(wildcard firmware/core/*.h firmware/protocol/*.h firmware/protocol/generated/*.h \
              firmware/host/*.h firmware/port/linux/*.h tests/firmware/*.h lib/vtab/*.h \
              lib/core/scara_status.h)
FW_CFLAGS := $(CSTD) $(WARN) -O2 -g

# the drive core and what it shares with the host: generated pack/unpack, table format, CRC
FW_CORE_SRC := firmware/core/scara_drive.c firmware/protocol/generated/scara_can.c \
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

$(BUILD)/bin/scara-drive: $(BUILD)/obj/fw/firmware/port/linux/main.o $(FW_SOCKETCAN_OBJS) \
                          $(FW_CORE_OBJS)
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

# ---- Unity suites -----------------------------------------------------------------------

FW_TEST_SUPPORT := $(BUILD)/obj/fwunity/tests/firmware/fw_sim.o $(FW_HOST_OBJS) $(FW_CORE_OBJS) \
                   $(BUILD)/obj/host/unity.o

$(BUILD)/tests/firmware/test_fw_%: $(BUILD)/obj/fwunity/tests/firmware/test_fw_%.o $(FW_TEST_SUPPORT)
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

FW_TEST_BINS += $(patsubst tests/firmware/%.c,$(BUILD)/tests/firmware/%,$(wildcard tests/firmware/test_fw_*.c))

# ---- callgrind bench build (host, -O2, no sanitizers) ------------------------------------

$(BUILD)/fwbench/tick_bench: $(BUILD)/obj/fw/firmware/bench/tick_bench.o $(FW_CORE_OBJS)
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

# ---- Cortex-M4 image -------------------------------------------------------------------

FW_ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 $(CSTD) $(WARN) -Os \
                -ffunction-sections -fdata-sections -DSCARA_USE_FLOAT $(FW_CORE_INC)
FW_ARM_SRC := $(FW_CORE_SRC) firmware/port/cortexm/main.c firmware/port/cortexm/startup.c
FW_ARM_OBJS := $(patsubst %.c,$(BUILD)/cortexm-fw/%.o,$(FW_ARM_SRC))
FW_ELF := $(BUILD)/cortexm-fw/scara-drive.elf

$(BUILD)/cortexm-fw/%.o: %.c $(FW_HDRS) $(wildcard firmware/port/cortexm/*.h)
	@mkdir -p $(@D)
	$(ARM_CC) $(FW_ARM_FLAGS) -c $< -o $@

$(FW_ELF): $(FW_ARM_OBJS) firmware/port/cortexm/stm32f4.ld
	$(ARM_CC) -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -nostartfiles \
	    --specs=nano.specs -Wl,--gc-sections -Wl,-Map=$(BUILD)/cortexm-fw/scara-drive.map \
	    -T firmware/port/cortexm/stm32f4.ld -o $@ $(FW_ARM_OBJS)

.PHONY: firmware fuzz fw-regen-check
firmware: $(FW_ELF)
	@$(ARM_SIZE) $(FW_ELF)
	@bash firmware/port/cortexm/size_report.sh $(FW_ELF)

# ---- libFuzzer ---------------------------------------------------------------------------

FUZZ_SECONDS ?= 60
FUZZ_CC ?= clang
FUZZ_SRC := tests/fuzz/fuzz_drive_frames.c $(FW_CORE_SRC)
$(BUILD)/fuzz/fuzz_drive_frames: $(FUZZ_SRC) $(FW_HDRS)
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    $(FW_CORE_INC) -DSCARA_DRIVE_MAX_SAMPLES=512u -Itests/fuzz -o $@ $(FUZZ_SRC) -lm

fuzz: $(BUILD)/fuzz/fuzz_drive_frames
	@mkdir -p $(BUILD)/fuzz/corpus
	$(BUILD)/fuzz/fuzz_drive_frames -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -max_len=4096 $(BUILD)/fuzz/corpus

fw-regen-check:
	@bash firmware/protocol/regen.sh --check
