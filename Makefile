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
# The release, from lib/core/scara_version.h; for 0.x every minor release may change the ABI
# (the shared libraries' soname is MAJOR.MINOR).
SCARA_VERSION   := $(shell sed -n 's/^\#define SCARA_VERSION[[:space:]]*"\(.*\)"$$/\1/p' lib/core/scara_version.h)
SCARA_SOVERSION := $(basename $(SCARA_VERSION))
comma := ,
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
INC  := -Ilib/core -Ilib/vtab -Ilib/task -Ilib/plan -Ilib/sim -Itools/cli
# Only test sources see the test support headers and Unity (never a library object).
TEST_INC := -Itests/unit -I$(UNITY_DIR)/src
inc_for = $(INC) $(if $(filter tests/%,$(1)),$(TEST_INC))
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
# The host modules' libraries through pkg-config (Debian 12 ships nlopt.pc and libcjson.pc);
# SUNDIALS 6.4 on Debian 12 has no .pc file (CMake config only), so its two libraries are
# named here unless a sundials-cvode.pc appears.
PKG_CONFIG ?= pkg-config
pc_or = $(shell $(PKG_CONFIG) --exists $(1) 2>/dev/null && $(PKG_CONFIG) --$(2) $(1) || echo $(3))
DEP_CFLAGS := $(call pc_or,nlopt libcjson,cflags,)
NLOPT_LIBS := $(call pc_or,nlopt,libs,-lnlopt)
CJSON_LIBS := $(call pc_or,libcjson,libs,-lcjson)
SUNDIALS_LIBS := $(call pc_or,sundials-cvode sundials-nvecserial,libs,-lsundials_cvode -lsundials_nvecserial)
HOST_LIBS := $(NLOPT_LIBS) $(SUNDIALS_LIBS) $(CJSON_LIBS) -lm
INC += $(DEP_CFLAGS)

# The build identity compiled into scara_version_str() (lib/core/scara_version.h,
# tools/setup/build_id.sh): the sources and headers of everything linked into the shipped
# libraries and programs (lib/; tools/cli; tools/cosim and the drive cores in libscara_cosim.so;
# the CAN protocol, the host engine and the Linux port in scara-stream and scara-drive), the
# compiler, the flags (host and firmware/firmware.mk's) and the external libraries' versions.
# Computed once, when first used (after firmware/firmware.mk has set FW_CFLAGS).
# build/gen/build_id changes only when the identity does, and scara_version.o is rebuilt then.
BUILD_ID_DIRS := lib/* tools/cli tools/cosim firmware/core firmware/host firmware/protocol \
                 firmware/protocol/generated firmware/port/linux
BUILD_ID_FILES := $(sort $(foreach d,$(BUILD_ID_DIRS),$(wildcard $(d)/*.c $(d)/*.h $(d)/*.inc)))
BUILD_ID = $(eval BUILD_ID := $(shell { $(CC) --version | head -n1; echo '$(CFLAGS_host)'; echo '$(FW_CFLAGS)'; \
    $(PKG_CONFIG) --modversion nlopt libcjson 2>/dev/null; \
    printf '\#include <sundials/sundials_config.h>\n' | $(CC) -E -dM -x c - 2>/dev/null | grep '^\#define SUNDIALS_VERSION '; \
    } | bash tools/setup/build_id.sh $(BUILD_ID_FILES)))$(BUILD_ID)
BUILD_ID_FILE := $(BUILD)/gen/build_id
$(BUILD_ID_FILE): FORCE
	@mkdir -p $(@D)
	@echo '$(BUILD_ID)' | cmp -s - $@ || echo '$(BUILD_ID)' > $@
.PHONY: FORCE print-build-id
FORCE:
print-build-id:
	@echo $(SCARA_VERSION)+$(BUILD_ID)
VERSION_OBJS := $(foreach v,host float asan,$(BUILD)/obj/$(v)/lib/core/scara_version.o) $(BUILD)/cortexm/lib/core/scara_version.o
$(VERSION_OBJS): $(BUILD_ID_FILE)
$(VERSION_OBJS): EXTRA_DEFS = -DSCARA_BUILD_ID='"$(BUILD_ID)"'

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
	@echo "make fuzz          libFuzzer on drive frames and the table reader: FUZZ_SECONDS=N each,"
	@echo "                   or FUZZ_RUNS=N executions each over FUZZ_JOBS=J parallel jobs"
	@echo "make asan-tools    the programs built with ASan + UBSan in build/asan/bin (make test runs them)"
	@echo "make install       libraries, headers, programs, pkg-config files, the Python reference"
	@echo "                   (PREFIX=/usr/local, DESTDIR= for a staging folder)"
	@echo "make format        rewrite the C sources in the house style (.clang-format; make test checks it)"
	@echo "make clean         remove build/"

deps:
	@bash tools/setup/deps.sh

# The generated sources (firmware/protocol/generated, tests/unit/golden_*) keep their generators'
# layout; tests/checks/c_format.sh checks the rest.
.PHONY: format
format:
	@git ls-files -co --exclude-standard '*.c' '*.h' '*.inc' | grep -v -e '/generated/' \
	    -e '^tests/unit/golden_' -e '^build/' | xargs clang-format -i

all: lib tools fw-bins

# ---- objects ---------------------------------------------------------------------------

$(BUILD)/obj/%/unity.o: $(UNITY_DIR)/src/unity.c
	@mkdir -p $(@D)
	$(CC) $(CSTD) -O1 -g $(UNITY_DEFS) $(if $(filter asan,$*),$(LDFLAGS_asan)) -c $< -o $@

define variant_rules
$(BUILD)/obj/$(1)/%.o: %.c $(wildcard lib/*/*.h tests/unit/*.h tools/cli/*.h)
	@mkdir -p $$(@D)
	@echo "  CC [$(1)] $$<"
	$(Q)$(CC) $(CFLAGS_$(1)) $$(call warn_for,$$<) $(UNITY_DEFS) $$(EXTRA_DEFS) $$(call inc_for,$$<) $$(EXTRA_INC) -c $$< -o $$@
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

# Every tools/cli/scara_<name>.c is a program build/bin/scara-<name> (installed by `make
# install`), every tools/bench/scara_<name>.c a benchmark program build/bench/scara-<name>
# (not installed); the other .c files in tools/cli are helpers linked into every program.
# Each program also has an ASan + UBSan build, build/asan/bin/scara-<name>, on which the tests
# run the programs' error paths (a leak there would turn a documented exit code into 1).
TOOL_SRCS := $(sort $(wildcard tools/cli/scara_*.c))
BENCH_SRCS := $(sort $(wildcard tools/bench/scara_*.c))
CLI_SUPPORT := $(filter-out tools/cli/scara_%.c,$(wildcard tools/cli/*.c))
LIB_A_asan := $(BUILD)/lib/asan/libscara.a
prog_name = $(subst _,-,$(notdir $(basename $(1))))
tool_bin = $(BUILD)/bin/$(call prog_name,$(1))
# $(1) source, $(2) program, $(3) variant, $(4) library archive
define tool_rule
$(2): $(call obj,$(3),$(1) $(CLI_SUPPORT)) $(4)
	@mkdir -p $$(@D)
	@echo "  LD $$@"
	$(Q)$(CC) $(LDFLAGS_$(3)) -o $$@ $$(filter-out %.a,$$^) $$(filter %.a,$$^) $(HOST_LIBS)
endef
$(foreach s,$(TOOL_SRCS),$(eval $(call tool_rule,$(s),$(call tool_bin,$(s)),host,$(LIB_A))))
$(foreach s,$(TOOL_SRCS),$(eval $(call tool_rule,$(s),$(BUILD)/asan/bin/$(call prog_name,$(s)),asan,$(LIB_A_asan))))
$(foreach s,$(BENCH_SRCS),$(eval $(call tool_rule,$(s),$(BUILD)/bench/$(call prog_name,$(s)),host,$(LIB_A))))
TOOLS := $(foreach s,$(TOOL_SRCS),$(call tool_bin,$(s)))
ASAN_TOOLS := $(foreach s,$(TOOL_SRCS),$(BUILD)/asan/bin/$(call prog_name,$(s)))
BENCH_BINS := $(foreach s,$(BENCH_SRCS),$(BUILD)/bench/$(call prog_name,$(s)))

$(LIB_A_asan): $(call obj,asan,$(CORE_SRC) $(TASK_SRC))
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

.PHONY: asan-tools bench-bins
asan-tools: $(ASAN_TOOLS)
bench-bins: $(BENCH_BINS)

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

# test_cli tests the command-line layer of the programs (tools/cli/cli.c).
$(BUILD)/tests/host/test_cli: $(BUILD)/obj/host/tools/cli/cli.o
$(BUILD)/tests/asan/test_cli: $(BUILD)/obj/asan/tools/cli/cli.o

UNIT_BINS := $(addprefix $(BUILD)/tests/host/,$(UNIT_TESTS)) \
             $(addprefix $(BUILD)/tests/float/,$(CORE_TESTS)) \
             $(addprefix $(BUILD)/tests/asan/,$(UNIT_TESTS))

# The drive firmware (firmware/firmware.mk) adds its programs to FW_BINS and its suites to
# FW_TEST_BINS (build/tests/firmware/test_*).
FW_BINS :=
FW_TEST_BINS :=
-include firmware/firmware.mk
# the ASan build of scara-stream links the sanitized builds of the same extra objects
# (firmware/firmware.mk): the host engine and the socket are checked too
$(BUILD)/asan/bin/scara-stream: $(STREAM_EXTRA_OBJS_asan)

unit-tests: $(UNIT_BINS) $(FW_TEST_BINS)

# ---- shared libraries and the Python binding (tools/scara_mtp) ------------------------------
# libscara.so: the core and the host modules as one shared library; libscara_cosim.so: the
# closed-loop co-simulation (tools/cosim with the drive cores it runs: firmware/core and the
# generated CAN pack/unpack; the same objects as scara-sim's), on libscara.so. The cffi
# extension links both (run path), an installed prefix provides them elsewhere (`make
# install`). Each is libNAME.so.$(SCARA_VERSION) with the soname libNAME.so.$(SCARA_SOVERSION)
# and the links libNAME.so.$(SCARA_SOVERSION) and libNAME.so; written to a temporary name and
# renamed, so that processes that have the old one mapped keep it.
LIBSCARA_SO := $(BUILD)/lib/libscara.so
LIBCOSIM_SO := $(BUILD)/lib/libscara_cosim.so
LIBCOSIM_A  := $(BUILD)/lib/libscara_cosim.a
COSIM_OBJS  := $(call sim_extra_objs,host)
# $(1) the library (libNAME.so), $(2) link arguments after the objects
define shared_lib
@mkdir -p $(@D)
@echo "  LD $(1)"
$(Q)$(CC) -shared -Wl,-soname,$(notdir $(1)).$(SCARA_SOVERSION) -o $(1).$(SCARA_VERSION).tmp $(filter %.o,$^) $(2)
$(Q)mv -f $(1).$(SCARA_VERSION).tmp $(1).$(SCARA_VERSION)
$(Q)ln -sfn $(notdir $(1)).$(SCARA_VERSION) $(1).$(SCARA_SOVERSION) && ln -sfn $(notdir $(1)).$(SCARA_SOVERSION) $(1)
endef
$(LIBSCARA_SO): $(call obj,host,$(CORE_SRC) $(TASK_SRC))
	$(call shared_lib,$@,$(HOST_LIBS))
# $ORIGIN: it finds libscara.so beside it, here and where both are installed
$(LIBCOSIM_SO): $(COSIM_OBJS) $(LIBSCARA_SO)
	$(call shared_lib,$@,-Wl$(comma)-rpath$(comma)'$$ORIGIN' -L$(BUILD)/lib -lscara -lm)
$(LIBCOSIM_A): $(COSIM_OBJS)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# The extension module, built in place in tools/scara_mtp/scara_mtp/ (the venv has the package
# installed editable, `make deps`); rebuilt when a header it compiles against changes.
PY_EXT_STAMP := $(BUILD)/py/scara_mtp.stamp
PY_EXT_DEPS  := $(LIBSCARA_SO) $(LIBCOSIM_SO) $(wildcard lib/*/*.h tools/cosim/*.h) $(wildcard tools/scara_mtp/src/*) \
                tools/scara_mtp/scara_mtp/_build.py
$(PY_EXT_STAMP): $(PY_EXT_DEPS)
	@mkdir -p $(@D)
	@echo "  CFFI tools/scara_mtp"
	$(Q)$(PY) tools/scara_mtp/scara_mtp/_build.py --inplace
	@touch $@

.PHONY: py
py: $(PY_EXT_STAMP)


# ---- fuzzing: the table reader (the drive's frame handling is in firmware/firmware.mk) --------

VTAB_FUZZ_SRC := tests/fuzz/fuzz_vtab.c $(wildcard lib/vtab/*.c) lib/core/scara_status.c
$(BUILD)/fuzz/fuzz_vtab: $(VTAB_FUZZ_SRC) $(wildcard lib/vtab/*.h)
	@mkdir -p $(@D)
	clang -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    -Ilib/core -Ilib/vtab -o $@ $(VTAB_FUZZ_SRC) -lm

.PHONY: fuzz-vtab
fuzz-vtab: $(BUILD)/fuzz/fuzz_vtab
	@bash tests/fuzz/run_budget.sh $(BUILD)/fuzz/fuzz_vtab "$(FUZZ_SECONDS)" "$(FUZZ_RUNS)" \
	    "$(FUZZ_JOBS)" $(BUILD)/fuzz/corpus-vtab tests/fuzz/seeds

fuzz: fuzz-vtab

# ---- embedded proof ---------------------------------------------------------------------

ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 $(CSTD) $(WARN) \
             -Os -ffunction-sections -fdata-sections -DSCARA_USE_FLOAT -Ilib/core -Ilib/vtab
ARM_OBJS  := $(patsubst %.c,$(BUILD)/cortexm/%.o,$(CORE_SRC))

$(BUILD)/cortexm/%.o: %.c $(wildcard lib/*/*.h)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_FLAGS) $(EXTRA_DEFS) -c $< -o $@

lib-cortexm: $(ARM_OBJS)
	@rm -f $(BUILD)/cortexm/libscara_core.a && arm-none-eabi-ar rcs $(BUILD)/cortexm/libscara_core.a $(ARM_OBJS)
	@$(ARM_SIZE) -t $(ARM_OBJS)

# The core and the firmware must not allocate, print or exit: neither in the source nor in
# what the cross-compiled objects link against.
check-embedded: $(ARM_OBJS)
	@bash tests/check_embedded.sh $(ARM_OBJS)

# ---- install ------------------------------------------------------------------------------
# make install [PREFIX=/usr/local] [DESTDIR=/staging]:
#   $(LIBDIR)/libscara_core.a  lib/core + lib/vtab: libm only, no heap         pkg-config scara-core
#   $(LIBDIR)/libscara.a       the host library (task, plan, sim) with the core  pkg-config scara
#   $(LIBDIR)/libscara.so      the same, shared: libscara.so.$(SCARA_VERSION), soname libscara.so.MAJOR.MINOR
#   $(LIBDIR)/libscara_cosim.{so,a}  the closed-loop co-simulation (tools/cosim, with the drive
#                              cores), on libscara; what the Python binding links (scara_mtp's
#                              SCARA_PREFIX), its header scara_cosim.h beside lib/'s
#   $(INCLUDEDIR)/scara/*.h    the public headers of lib/ and scara_cosim.h (Cflags: -I.../include/scara)
#   $(BINDIR)/scara-*          the programs (tools/cli) and the Linux sim-drive; not the benchmarks
#   $(PYTHON_SITE)/scara_ref   the NumPy reference, with the console scripts scara-ref-plancheck
#                              and scara-ref-task in $(BINDIR), run by INSTALL_PYTHON (numpy needed)
# scara.pc lists what libscara needs on the link line (nlopt and cJSON by Requires, SUNDIALS by
# name: Debian 12 has no .pc for it), so that it serves the archive too; with both installed
# the linker takes libscara.so (run it with $(LIBDIR) on the loader's path).
PREFIX ?= /usr/local
DESTDIR ?=
BINDIR ?= $(PREFIX)/bin
LIBDIR ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
PKGCONFIGDIR ?= $(LIBDIR)/pkgconfig
INSTALL_PYTHON ?= /usr/bin/python3
PYTHON_SITE ?= $(LIBDIR)/python$(shell $(INSTALL_PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)/dist-packages
LIB_CORE_A := $(BUILD)/lib/libscara_core.a
PUBLIC_HEADERS := $(sort $(wildcard lib/core/*.h lib/vtab/*.h lib/task/*.h lib/plan/*.h lib/sim/*.h) tools/cosim/scara_cosim.h)
PC_REQUIRES := $(shell for p in nlopt libcjson; do $(PKG_CONFIG) --exists $$p 2>/dev/null && printf '%s ' $$p; done)
PC_LIBS := $(if $(findstring nlopt,$(PC_REQUIRES)),,-lnlopt) $(if $(findstring libcjson,$(PC_REQUIRES)),,-lcjson) \
           $(SUNDIALS_LIBS) -lm

$(LIB_CORE_A): $(call obj,host,$(CORE_SRC))
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

# the wheel is built from a copy, so that setuptools' build/ stays out of the source tree
$(BUILD)/wheel/scara_ref-$(SCARA_VERSION)-py3-none-any.whl: $(wildcard reference_py/pyproject.toml reference_py/scara_ref/*.py)
	@rm -rf $(BUILD)/wheel $(BUILD)/pysrc && mkdir -p $(BUILD)/wheel $(BUILD)/pysrc
	cp -r reference_py/pyproject.toml reference_py/scara_ref $(BUILD)/pysrc/
	rm -rf $(BUILD)/pysrc/scara_ref/__pycache__
	$(PY) -m pip wheel -q --no-deps --no-build-isolation -w $(BUILD)/wheel $(BUILD)/pysrc

define pc_file
prefix=$(PREFIX)
libdir=$(LIBDIR)
includedir=$(INCLUDEDIR)

Name: $(1)
Description: $(2)
Version: $(SCARA_VERSION)
$(if $(3),Requires: $(3))
Cflags: -I$${includedir}/scara
Libs: -L$${libdir} $(4)
endef
export PC_CORE := $(call pc_file,scara-core,scara-mtp model core and voltage-table format (libm only),,-lscara_core -lm)
export PC_HOST := $(call pc_file,scara,scara-mtp host library: task reader (cJSON) planner (NLopt) simulation (SUNDIALS CVODE),$(PC_REQUIRES),-lscara $(PC_LIBS))

.PHONY: install
install: lib $(LIB_CORE_A) $(LIBSCARA_SO) $(LIBCOSIM_SO) $(LIBCOSIM_A) tools fw-bins \
         $(BUILD)/wheel/scara_ref-$(SCARA_VERSION)-py3-none-any.whl
	install -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(LIBDIR) $(DESTDIR)$(INCLUDEDIR)/scara $(DESTDIR)$(PKGCONFIGDIR) \
	    $(DESTDIR)$(PYTHON_SITE)
	install -m 644 $(LIB_A) $(LIB_CORE_A) $(LIBCOSIM_A) $(DESTDIR)$(LIBDIR)/
	for so in $(LIBSCARA_SO) $(LIBCOSIM_SO); do \
	    n=$$(basename $$so); \
	    install -m 755 $$so.$(SCARA_VERSION) $(DESTDIR)$(LIBDIR)/ && \
	    ln -sfn $$n.$(SCARA_VERSION) $(DESTDIR)$(LIBDIR)/$$n.$(SCARA_SOVERSION) && \
	    ln -sfn $$n.$(SCARA_SOVERSION) $(DESTDIR)$(LIBDIR)/$$n || exit 1; \
	done
	install -m 644 $(PUBLIC_HEADERS) $(DESTDIR)$(INCLUDEDIR)/scara/
	install -m 755 $(TOOLS) $(FW_BINS) $(DESTDIR)$(BINDIR)/
	printf '%s\n' "$$PC_CORE" > $(DESTDIR)$(PKGCONFIGDIR)/scara-core.pc
	printf '%s\n' "$$PC_HOST" > $(DESTDIR)$(PKGCONFIGDIR)/scara.pc
	$(PY) -m pip --python $(INSTALL_PYTHON) install -q --no-deps --no-index --upgrade \
	    --target $(DESTDIR)$(PYTHON_SITE) $(BUILD)/wheel/scara_ref-$(SCARA_VERSION)-py3-none-any.whl
	install -m 755 $(DESTDIR)$(PYTHON_SITE)/bin/scara-ref-* $(DESTDIR)$(BINDIR)/
	rm -rf $(DESTDIR)$(PYTHON_SITE)/bin
	@echo "installed into $(DESTDIR)$(PREFIX): $(notdir $(TOOLS) $(FW_BINS)) scara-ref-plancheck scara-ref-task,"
	@echo "  libscara.a libscara.so libscara_cosim.a libscara_cosim.so libscara_core.a, $(words $(PUBLIC_HEADERS)) headers,"
	@echo "  scara.pc scara-core.pc"

# ---- the two README commands ------------------------------------------------------------

test: deps
	@$(MAKE) --no-print-directory all unit-tests asan-tools $(LIB_SO) py
	@bash tests/run_tests.sh

# The Unity suites run_tests.sh runs: exactly what the rules above build from the sources.
.PHONY: print-test-bins
print-test-bins:
	@echo $(UNIT_BINS) $(FW_TEST_BINS)

demo: deps
	@$(MAKE) --no-print-directory all py
	@bash tools/demo.sh tools/tasks/thesis_spiral.json

# Benchmarks print ratios measured side by side in one run; they are not tests.
bench: deps
	@$(MAKE) --no-print-directory all bench-bins py
	@echo "== model kernel: C vs NumPy"
	@$(PY) tools/bench/bench_eval.py
	@echo "== planner (toppra from PyPI as the peer: installed into .venv for benchmarks only)"
	@$(PY) -c "import toppra" 2>/dev/null || $(PY) -m pip install -q toppra
	@$(PY) tools/bench/bench_plan.py
	@echo "== CAN upload, firmware tick, Cortex-M4 footprint"
	@$(PY) tools/bench/bench_can.py
	@echo "== closed loop: open vs closed loop under model errors (thesis_spiral, thesis_rrp)"
	@$(PY) tools/bench/bench_loop.py
	@echo "== identification on simulated true arms (thesis_spiral 3 draws, thesis_rrp 1; closed-loop comparison)"
	@$(PY) tools/bench/bench_identify.py
	@echo "== batches on Dask: CLI vs Python vs Dask per task, 1 vs 2 workers (tools/scara_mtp)"
	@$(PY) tools/bench/bench_batch.py

clean:
	rm -rf $(BUILD)
