// pins_arduino.h (teensy_api): the analog pin names of teensy4/pins_arduino.h.
// PIN_Ax are macros (usable in #if); Ax are static const (not usable in #if).
#pragma once

#include <stdint.h>

#define PIN_A0 (14)
#define PIN_A1 (15)
#define PIN_A2 (16)
#define PIN_A3 (17)
#define PIN_A4 (18)
#define PIN_A5 (19)
#define PIN_A6 (20)
#define PIN_A7 (21)
#define PIN_A8 (22)
#define PIN_A9 (23)
static const uint8_t A9 = PIN_A9;
