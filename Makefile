# scara-mtp: minimum-time trajectory planning for SCARA arms.
#
#   make demo    plan the thesis case and report (installs what it needs first)
#   make test    every test suite; the last line is "N passed, N failed"
#   make help    all targets
#
# Builds go to build/ (git-ignored). UNITY_DIR=... uses a Unity checkout from elsewhere.

SHELL := /bin/bash
# V=1 shows the full compiler command lines.
Q := $(if $(filter 1,$(V)),,@)
.DEFAULT_GOAL := all
.SECONDARY:

BUILD     := build
UNITY_DIR ?= $(BUILD)/deps/unity
VENV      := .venv
PY        := $(VENV)/bin/python

CC       := gcc
ARM_CC   := arm-none-eabi-gcc
ARM_SIZE := arm-none-eabi-size

# The strict set for everything we write; Unity itself is compiled with plain flags.
WARN := -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wdouble-promotion \
        -Wstrict-prototypes -Wmissing-prototypes -Wundef -Wcast-align -Wswitch-enum
CSTD := -std=c11
INC  := -Ilib/core -Ilib/vtab -Ilib/task -Ilib/plan -Ilib/sim -Itools/cli -Itests/unit -I$(UNITY_DIR)/src
UNITY_DEFS := -DUNITY_SUPPORT_64  # doubles are on in the bundled unity_config.h

# Tests mix double reference arithmetic with scara_real_t on purpose: no conversion warnings.
TEST_WARN := -Wall -Wextra -Werror -Wshadow
warn_for = $(if $(filter tests/%,$(1)),$(TEST_WARN),$(WARN))

# Variants: host (double, optimised), float (the MCU's precision, on the host),
# asan (double under AddressSanitizer + UndefinedBehaviorSanitizer).
CFLAGS_host  := $(CSTD) -O3 -g -fPIC -fno-math-errno
CFLAGS_float := $(CSTD) -O2 -g -fno-math-errno -DSCARA_USE_FLOAT
CFLAGS_asan  := $(CSTD) -O1 -g -fno-omit-frame-pointer \
                -fsanitize=address,undefined -fno-sanitize-recover=all
LDFLAGS_asan := -fsanitize=address,undefined

CORE_SRC := $(sort $(wildcard lib/core/*.c) $(wildcard lib/vtab/*.c))
# Host-only modules, each with its one external library: task reader (cJSON), planner
# (NLopt), simulator (SUNDIALS CVODE).
TASK_SRC := $(sort $(wildcard lib/task/*.c) $(wildcard lib/plan/*.c) $(wildcard lib/sim/*.c))
HOST_LIBS := -lnlopt -lsundials_cvode -lsundials_nvecserial -lcjson -lm

# Unity suites: every tests/unit/test_*.c; the core ones also run in float.
UNIT_TESTS  := $(notdir $(basename $(wildcard tests/unit/test_*.c)))
CORE_TESTS  := $(filter test_path test_kin test_dyn test_eval test_proj test_motor test_robot test_vtab,$(UNIT_TESTS))
UNIT_SUPPORT := $(filter-out $(wildcard tests/unit/test_*.c),$(wildcard tests/unit/*.c))

obj = $(patsubst %.c,$(BUILD)/obj/$(1)/%.o,$(2))

.PHONY: all help deps lib tools fw-bins unit-tests test demo bench lib-cortexm check-embedded clean

help:
	@echo "make demo          the main job on thesis_spiral: plan, table, plots, CVODE replay, CAN streaming"
	@echo "make test          all tests (Unity double/float/ASan, pytest, Cortex-M build, checks)"
	@echo "make deps          install Debian packages, Unity, the Python venv (idempotent)"
	@echo "make all           build the library and the tools"
	@echo "make lib-cortexm   cross-compile the core for Cortex-M4 (float) and print its size"
	@echo "make bench         benchmarks (not tests): kernel vs NumPy, planner vs toppra, CAN upload"
	@echo "make firmware      the Cortex-M4 drive image, with flash and RAM"
	@echo "make fuzz          libFuzzer budgets (FUZZ_SECONDS=N) on drive frames and the table reader"
	@echo "make clean         remove build/"

deps:
	@bash tools/setup/deps.sh

all: lib tools fw-bins

# ---- objects ---------------------------------------------------------------------------

$(BUILD)/obj/%/unity.o: $(UNITY_DIR)/src/unity.c
	@mkdir -p $(@D)
	$(CC) $(CSTD) -O1 -g $(UNITY_DEFS) $(if $(filter asan,$*),$(LDFLAGS_asan)) -c $< -o $@

define variant_rules
$(BUILD)/obj/$(1)/%.o: %.c $(wildcard lib/*/*.h) $(wildcard tests/unit/*.h)
	@mkdir -p $$(@D)
	@echo "  CC [$(1)] $$<"
	$(Q)$(CC) $(CFLAGS_$(1)) $$(call warn_for,$$<) $(UNITY_DEFS) $(INC) -c $$< -o $$@
endef
$(foreach v,host float asan,$(eval $(call variant_rules,$(v))))

# ---- library and tools (host) -----------------------------------------------------------

LIB_A  := $(BUILD)/lib/libscara.a
LIB_SO := $(BUILD)/lib/libscara_probe.so

lib: $(LIB_A)

$(LIB_A): $(call obj,host,$(CORE_SRC) $(TASK_SRC))
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# The shared library pytest loads with ctypes: the library plus a thin probe API.
$(LIB_SO): $(call obj,host,$(CORE_SRC) $(TASK_SRC) tests/shim/scara_probe.c)
	@mkdir -p $(@D)
	$(CC) -shared -o $@ $^ $(HOST_LIBS)

# Every tools/cli/scara_<name>.c is a program build/bin/scara-<name>; the other .c files in
# tools/cli are helpers linked into every program.
TOOL_SRCS := $(sort $(wildcard tools/cli/scara_*.c) $(wildcard tools/bench/scara_*.c))
CLI_SUPPORT := $(filter-out tools/cli/scara_%.c,$(wildcard tools/cli/*.c))
tool_bin = $(BUILD)/bin/$(subst _,-,$(notdir $(basename $(1))))
define tool_rule
$(call tool_bin,$(1)): $(call obj,host,$(1) $(CLI_SUPPORT)) $(LIB_A)
	@mkdir -p $$(@D)
	@echo "  LD $$@"
	$(Q)$(CC) -o $$@ $$(filter-out %.a,$$^) $$(filter %.a,$$^) $(HOST_LIBS)
endef
$(foreach s,$(TOOL_SRCS),$(eval $(call tool_rule,$(s))))
TOOLS := $(foreach s,$(TOOL_SRCS),$(call tool_bin,$(s)))

tools: $(TOOLS)

.SECONDEXPANSION:
fw-bins: $$(FW_BINS)

# ---- Unity suites -----------------------------------------------------------------------

$(BUILD)/tests/host/%: $(BUILD)/obj/host/tests/unit/%.o $(call obj,host,$(CORE_SRC) $(TASK_SRC) $(UNIT_SUPPORT)) $(BUILD)/obj/host/unity.o
	@mkdir -p $(@D)
	$(CC) -o $@ $^ $(HOST_LIBS)

$(BUILD)/tests/float/%: $(BUILD)/obj/float/tests/unit/%.o $(call obj,float,$(CORE_SRC) $(UNIT_SUPPORT)) $(BUILD)/obj/float/unity.o
	@mkdir -p $(@D)
	$(CC) -o $@ $^ -lm

$(BUILD)/tests/asan/%: $(BUILD)/obj/asan/tests/unit/%.o $(call obj,asan,$(CORE_SRC) $(TASK_SRC) $(UNIT_SUPPORT)) $(BUILD)/obj/asan/unity.o
	@mkdir -p $(@D)
	$(CC) $(LDFLAGS_asan) -o $@ $^ $(HOST_LIBS)

UNIT_BINS := $(addprefix $(BUILD)/tests/host/,$(UNIT_TESTS)) \
             $(addprefix $(BUILD)/tests/float/,$(CORE_TESTS)) \
             $(addprefix $(BUILD)/tests/asan/,$(UNIT_TESTS))

# The drive firmware (firmware/firmware.mk) adds its programs to FW_BINS and its suites to
# FW_TEST_BINS (build/tests/firmware/test_*).
FW_BINS :=
FW_TEST_BINS :=
-include firmware/firmware.mk

unit-tests: $(UNIT_BINS) $(FW_TEST_BINS)

# ---- fuzzing: the table reader (the drive's frame handling is in firmware/firmware.mk) --------

VTAB_FUZZ_SRC := tests/fuzz/fuzz_vtab.c $(wildcard lib/vtab/*.c) lib/core/scara_status.c
$(BUILD)/fuzz/fuzz_vtab: $(VTAB_FUZZ_SRC) $(wildcard lib/vtab/*.h)
	@mkdir -p $(@D)
	clang -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    -Ilib/core -Ilib/vtab -o $@ $(VTAB_FUZZ_SRC) -lm

.PHONY: fuzz-vtab
fuzz-vtab: $(BUILD)/fuzz/fuzz_vtab
	@mkdir -p $(BUILD)/fuzz/corpus-vtab
	$(BUILD)/fuzz/fuzz_vtab -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    $(BUILD)/fuzz/corpus-vtab tests/fuzz/seeds

fuzz: fuzz-vtab

# ---- embedded proof ---------------------------------------------------------------------

ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 $(CSTD) $(WARN) \
             -Os -ffunction-sections -fdata-sections -DSCARA_USE_FLOAT -Ilib/core -Ilib/vtab
ARM_OBJS  := $(patsubst %.c,$(BUILD)/cortexm/%.o,$(CORE_SRC))

$(BUILD)/cortexm/%.o: %.c $(wildcard lib/*/*.h)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) -c $< -o $@

lib-cortexm: $(ARM_OBJS)
	@rm -f $(BUILD)/cortexm/libscara_core.a && arm-none-eabi-ar rcs $(BUILD)/cortexm/libscara_core.a $(ARM_OBJS)
	@$(ARM_SIZE) -t $(ARM_OBJS)

# The core and the firmware must not allocate, print or exit: neither in the source nor in
# what the cross-compiled objects link against.
check-embedded: $(ARM_OBJS)
	@bash tests/check_embedded.sh $(ARM_OBJS)

# ---- the two README commands ------------------------------------------------------------

test: deps
	@$(MAKE) --no-print-directory all unit-tests $(LIB_SO)
	@bash tests/run_tests.sh

demo: deps
	@$(MAKE) --no-print-directory all
	@bash tools/demo.sh tools/tasks/thesis_spiral.json

# Benchmarks print ratios measured side by side in one run; they are not tests.
bench: deps
	@$(MAKE) --no-print-directory all
	@echo "== model kernel: C vs NumPy"
	@$(PY) tools/bench/bench_eval.py
	@echo "== planner (toppra from PyPI as the peer: installed into .venv for benchmarks only)"
	@$(PY) -c "import toppra" 2>/dev/null || $(PY) -m pip install -q toppra
	@$(PY) tools/bench/bench_plan.py
	@echo "== CAN upload, firmware tick, Cortex-M4 footprint"
	@$(PY) tools/bench/bench_can.py

clean:
	rm -rf $(BUILD)
