// Arduino.h (teensy_api): the Teensy 4 core names the st3m glue uses.
// Declarations only; see README.md. Mirrors teensy4/Arduino.h -> WProgram.h,
// which pulls in the headers below.
#pragma once

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "core_pins.h"
#include "imxrt.h"
#include "pins_arduino.h"

#ifdef __cplusplus
#include "HardwareSerial.h"
#include "usb_serial.h"

// The sketch entry points the core calls.
void setup(void);
void loop(void);
#endif
