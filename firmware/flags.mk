# The C standard and warnings of the firmware core, in one place. firmware/Makefile includes this
# file, st3m.firmware.cflags reads it for the exporter (the policy header is compiled inside the
# core), and platformio.ini's [env:native] repeats it (tests/test_c_flags.py checks that it does).
# make syntax, one line each: NAME := flags. ST3M_GLUE_WARN: the warnings the Teensy glue (C++) is
# compiled with in `make check` on top of the platform's flags.
ST3M_CFLAGS := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wstrict-prototypes -Wmissing-prototypes -Wconversion -Wno-sign-conversion -Wdouble-promotion
ST3M_GLUE_WARN := -Wall -Wextra -Werror -Wundef
