# Host and cross builds of the portable firmware core (lib/st3m_core), for CI
# and for machines without the PlatformIO registry. `pio run` (platformio.ini)
# remains the way to build and flash the Teensy.
#
#   make check        host library + host tests (+ASan/UBSan) + Cortex-M7 cross-compile + glue
#   make host-lib     build/host/libst3m_core.so (loaded by Python: st3m.firmware.hostlib)
#   make host-lib-policy  build/host/libst3m_core_policy.so: the same with ST3M_WITH_POLICY,
#                     ST3M_WITH_TRACK_POLICY and the shipped policies (../python/st3m/data/
#                     st3m_policy.h, track_policy.h), for the sim-device's on-board mode
#   make tests        build and run every test/host/test_*.c
#   make cross        arm-none-eabi-gcc objects for the Teensy 4.0 (Cortex-M7), with size, and
#                     the same with both shipped policies linked in (build/arm-policy)
#   make glue         compile teensy/*.cpp against test/teensy_api (declarations of the
#                     Teensy core and Wire) with the Teensy 4.0 flags, in each build
#                     variant, for the M7 and the host; compile only, no link
#   make fuzz-smoke   every fuzz/fuzz_*.c under libFuzzer+ASan+UBSan for FUZZ_SECONDS each
#   make fuzz FUZZ_SECONDS=3600   the same, longer (FUZZ_TARGETS=fuzz_core: only that one)
#   make fuzz-breaks  the core with each deliberately wrong rule (fuzz/README.md): how
#                     long fuzz_core takes to catch it (BREAK_SECONDS each, BREAK_FROM=seeds|empty)
#   make fuzz-core-stats  loop ticks per vehicle state over a fuzz_core corpus (CORPUS=dir)
#
# Conventions: every .c in lib/st3m_core/src is part of the core; every
# test/host/test_*.c is a standalone program (exit 0 = pass) linked with the
# core; every fuzz/fuzz_*.c defines LLVMFuzzerTestOneInput.

CC        ?= cc
CLANG     ?= clang
ARM_CC    ?= arm-none-eabi-gcc
ARM_SIZE  ?= arm-none-eabi-size
ARM_CXX   ?= arm-none-eabi-g++
CXX       ?= c++
FUZZ_SECONDS ?= 30
BREAK_SECONDS ?= 60
BREAK_FROM ?= seeds

CORE_DIR  := lib/st3m_core/src
CORE_SRC  := $(sort $(wildcard $(CORE_DIR)/*.c))
CORE_HDR  := $(wildcard $(CORE_DIR)/*.h)
TEST_SRC  := $(sort $(wildcard test/host/test_*.c))
FUZZ_SRC  := $(sort $(wildcard fuzz/fuzz_*.c))
FUZZ_TARGETS ?= $(basename $(notdir $(FUZZ_SRC)))

include flags.mk
WARN      := $(ST3M_CFLAGS)
INC       := -I$(CORE_DIR) -Itest/host
HOST_CFLAGS := $(WARN) -O2 -fPIC $(INC)
SAN_CFLAGS  := $(WARN) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer $(INC)
ARM_CFLAGS  := $(WARN) -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -O2 -ffunction-sections -fdata-sections $(INC)

B := build

.PHONY: check host-lib host-lib-policy tests cross glue fuzz-smoke fuzz fuzz-breaks fuzz-core-stats clean

check: host-lib tests cross glue

host-lib: $(B)/host/libst3m_core.so

# Written to a temporary name and renamed: a process loading the library never sees a half-written file.
$(B)/host/libst3m_core.so: $(CORE_SRC) $(CORE_HDR) flags.mk
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) -shared -o $@.tmp.$$$$ $(CORE_SRC) -lm && mv -f $@.tmp.$$$$ $@

POLICY_HDR := ../python/st3m/data/st3m_policy.h
TRACK_POLICY_HDR := ../python/st3m/data/track_policy.h
POLICY_DEFS := -DST3M_WITH_POLICY -DST3M_WITH_TRACK_POLICY -I$(dir $(POLICY_HDR))
host-lib-policy: $(B)/host/libst3m_core_policy.so

$(B)/host/libst3m_core_policy.so: $(CORE_SRC) $(CORE_HDR) flags.mk $(POLICY_HDR) $(TRACK_POLICY_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(HOST_CFLAGS) $(POLICY_DEFS) -shared -o $@.tmp.$$$$ $(CORE_SRC) -lm && \
	  mv -f $@.tmp.$$$$ $@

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
	@mkdir -p $(B)/arm-policy
	@set -e; for s in $(CORE_SRC); do \
	  $(ARM_CC) $(ARM_CFLAGS) $(POLICY_DEFS) -c -o $(B)/arm-policy/$$(basename $$s .c).o $$s; \
	done
	@echo "The same with both shipped policies ($(POLICY_DEFS)), the objects that change:"
	@$(ARM_SIZE) -t $(B)/arm-policy/st3m_fw.o $(B)/arm-policy/st3m_onboard_track.o
	@echo "sizeof(st3m_fw_t) on the Cortex-M7 (RAM of one device):"
	@printf '#include "st3m_fw.h"\nchar st3m_fw_sizeof_probe[sizeof(st3m_fw_t)];\n' | \
	  $(ARM_CC) $(ARM_CFLAGS) -x c -c -o $(B)/arm-policy/sizeof_probe.o - && \
	  $(ARM_SIZE) -A $(B)/arm-policy/sizeof_probe.o | awk '/bss|COMMON/ && $$2 > 0 {print "  " $$2 " bytes"}'

# The glue with PlatformIO's teensy40 flags (platform-teensy builder/frameworks/arduino.py
# and boards/teensy40.json: -O2, gnu++14, hard-float M7, F_CPU, USB_SERIAL, ...) plus
# -Wextra -Werror. Variants: the default build and each build_flags option in
# platformio.ini / README (USB link, battery pin, on-board policy from ../python/st3m/data).
GLUE_DIR  := teensy
GLUE_SRC  := $(sort $(wildcard $(GLUE_DIR)/*.cpp))
GLUE_HDR  := $(wildcard $(GLUE_DIR)/*.h) $(wildcard test/teensy_api/*.h)
GLUE_DEFS := -DF_CPU=600000000L -DARDUINO=10805 -DTEENSYDUINO=159 -DCORE_TEENSY \
             -DARDUINO_TEENSY40 -D__IMXRT1062__ -DUSB_SERIAL -DLAYOUT_US_ENGLISH
GLUE_WARN := $(ST3M_GLUE_WARN)
GLUE_CXXFLAGS := -std=gnu++14 -fno-exceptions -felide-constructors -fno-rtti \
             -fno-threadsafe-statics -Wno-error=narrowing -fpermissive \
             -ffunction-sections -fdata-sections -fsingle-precision-constant -nostdlib -O2 \
             $(GLUE_WARN) $(GLUE_DEFS) -Itest/teensy_api -I$(CORE_DIR) -I$(GLUE_DIR)
GLUE_ARM  := -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb
GLUE_VARIANTS := default usb battery policy
GLUE_FLAGS_default :=
GLUE_FLAGS_usb     := -DST3M_LINK_USB
GLUE_FLAGS_battery := -DST3M_BATTERY_PIN=PIN_A9
GLUE_FLAGS_policy  := -DST3M_WITH_POLICY -DST3M_WITH_TRACK_POLICY -I../python/st3m/data

glue: $(GLUE_SRC) $(GLUE_HDR) $(CORE_HDR)
	@set -e; hostcxx=$$(command -v $(CXX) || true); \
	if [ -z "$$hostcxx" ]; then echo "glue: no host C++ compiler ($(CXX)): M7 compile only"; fi; \
	for v in $(GLUE_VARIANTS); do \
	  mkdir -p $(B)/glue/$$v $(B)/glue-host/$$v; \
	  for s in $(GLUE_SRC); do \
	    n=$$(basename $$s .cpp); \
	    case $$v in \
	      default) f="$(GLUE_FLAGS_default)";; usb) f="$(GLUE_FLAGS_usb)";; \
	      battery) f="$(GLUE_FLAGS_battery)";; policy) f="$(GLUE_FLAGS_policy)";; \
	    esac; \
	    $(ARM_CXX) $(GLUE_CXXFLAGS) $(GLUE_ARM) $$f -c -o $(B)/glue/$$v/$$n.o $$s; \
	    if [ -n "$$hostcxx" ]; then $(CXX) $(GLUE_CXXFLAGS) $$f -c -o $(B)/glue-host/$$v/$$n.o $$s; fi; \
	  done; \
	done
	@echo "Cortex-M7 (arm-none-eabi-g++ -O2) object sizes of the glue, per variant (not linked):"
	@$(ARM_SIZE) $(B)/glue/*/*.o

fuzz-smoke fuzz: $(CORE_SRC) $(CORE_HDR) $(FUZZ_SRC)
	@mkdir -p $(B)/fuzz
	@set -e; for n in $(FUZZ_TARGETS); do \
	  $(CLANG) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all $(INC) \
	    -o $(B)/fuzz/$$n fuzz/$$n.c $(CORE_SRC) -lm; \
	  mkdir -p $(B)/fuzz/corpus_$$n; \
	  if [ -d fuzz/seeds_$$n ]; then cp -n fuzz/seeds_$$n/* $(B)/fuzz/corpus_$$n/ 2>/dev/null || true; fi; \
	  echo "== fuzzing $$n for $(FUZZ_SECONDS) s"; \
	  ./$(B)/fuzz/$$n -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 $(B)/fuzz/corpus_$$n; \
	done

CORPUS ?= $(B)/fuzz/corpus_fuzz_core
fuzz-core-stats: $(CORE_SRC) $(CORE_HDR) fuzz/fuzz_core.c fuzz/corpus_stats.c
	@mkdir -p $(B)/fuzz
	$(CLANG) -g -O1 -DFUZZ_CORE_STATS $(INC) -o $(B)/fuzz/corpus_stats fuzz/corpus_stats.c fuzz/fuzz_core.c $(CORE_SRC) -lm
	./$(B)/fuzz/corpus_stats $(CORPUS)

fuzz-breaks: $(CORE_SRC) $(CORE_HDR) fuzz/fuzz_core.c fuzz/breaks.sh
	CLANG=$(CLANG) B=$(B) sh fuzz/breaks.sh $(BREAK_SECONDS) $(BREAK_FROM) $(BREAKS)

clean:
	rm -rf $(B)
