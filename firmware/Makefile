# Host and cross builds of the portable firmware core (lib/st3m_core), for CI
# and for machines without the PlatformIO registry. `pio run` (platformio.ini)
# remains the way to build and flash the Teensy.
#
#   make check        host library + host tests (+ASan/UBSan) + Cortex-M7 cross-compile
#   make host-lib     build/host/libst3m_core.so (loaded by Python: st3m.firmware.hostlib)
#   make tests        build and run every test/host/test_*.c
#   make cross        arm-none-eabi-gcc objects for the Teensy 4.0 (Cortex-M7), with size
#   make fuzz-smoke   every fuzz/fuzz_*.c under libFuzzer+ASan+UBSan for FUZZ_SECONDS each
#   make fuzz FUZZ_SECONDS=3600   the same, longer
#
# Conventions: every .c in lib/st3m_core/src is part of the core; every
# test/host/test_*.c is a standalone program (exit 0 = pass) linked with the
# core; every fuzz/fuzz_*.c defines LLVMFuzzerTestOneInput.

CC        ?= cc
CLANG     ?= clang
ARM_CC    ?= arm-none-eabi-gcc
ARM_SIZE  ?= arm-none-eabi-size
FUZZ_SECONDS ?= 30

CORE_DIR  := lib/st3m_core/src
CORE_SRC  := $(sort $(wildcard $(CORE_DIR)/*.c))
CORE_HDR  := $(wildcard $(CORE_DIR)/*.h)
TEST_SRC  := $(sort $(wildcard test/host/test_*.c))
FUZZ_SRC  := $(sort $(wildcard fuzz/fuzz_*.c))

include flags.mk
WARN      := $(ST3M_CFLAGS)
INC       := -I$(CORE_DIR) -Itest/host
HOST_CFLAGS := $(WARN) -O2 -fPIC $(INC)
SAN_CFLAGS  := $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer $(INC)
ARM_CFLAGS  := $(WARN) -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -O2 -ffunction-sections -fdata-sections $(INC)

B := build

.PHONY: check host-lib tests cross fuzz-smoke fuzz clean

check: host-lib tests cross

host-lib: $(B)/host/libst3m_core.so

$(B)/host/libst3m_core.so: $(CORE_SRC) $(CORE_HDR) flags.mk
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -shared -o $@ $(CORE_SRC) -lm

tests: $(CORE_SRC) $(CORE_HDR) $(TEST_SRC)
	@mkdir -p $(B)/test
	@set -e; for t in $(TEST_SRC); do \
	  n=$$(basename $$t .c); \
	  $(CC) $(HOST_CFLAGS) -o $(B)/test/$$n $$t $(CORE_SRC) -lm; \
	  $(CLANG) $(SAN_CFLAGS) -o $(B)/test/$$n.san $$t $(CORE_SRC) -lm; \
	  echo "== $$n"; ./$(B)/test/$$n; \
	  echo "== $$n (ASan+UBSan)"; ./$(B)/test/$$n.san >/dev/null; \
	done

cross: $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(B)/arm
	@set -e; for s in $(CORE_SRC); do \
	  $(ARM_CC) $(ARM_CFLAGS) -c -o $(B)/arm/$$(basename $$s .c).o $$s; \
	done
	@echo "Cortex-M7 (arm-none-eabi-gcc -O2) object sizes of the core:"
	@$(ARM_SIZE) -t $(B)/arm/*.o

fuzz-smoke fuzz: $(CORE_SRC) $(CORE_HDR) $(FUZZ_SRC)
	@mkdir -p $(B)/fuzz
	@set -e; for f in $(FUZZ_SRC); do \
	  n=$$(basename $$f .c); \
	  $(CLANG) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all $(INC) \
	    -o $(B)/fuzz/$$n $$f $(CORE_SRC) -lm; \
	  mkdir -p $(B)/fuzz/corpus_$$n; \
	  if [ -d fuzz/seeds_$$n ]; then cp -n fuzz/seeds_$$n/* $(B)/fuzz/corpus_$$n/ 2>/dev/null || true; fi; \
	  echo "== fuzzing $$n for $(FUZZ_SECONDS) s"; \
	  ./$(B)/fuzz/$$n -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 $(B)/fuzz/corpus_$$n; \
	done

clean:
	rm -rf $(B)
