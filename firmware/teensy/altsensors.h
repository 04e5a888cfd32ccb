// altsensors.h: the optional height sensors on Wire, both found (or not) at boot:
//   - a Bosch BMP388 / BMP390 or BMP280 barometer at 0x76 or 0x77 (register
//     driver written from the datasheets BST-BMP388-DS001 section 9 and
//     BST-BMP280-DS001 section 8.1: calibration words, floating-point
//     compensation), as an altimeter above the pressure of its first reading;
//   - an ST VL53L1X time-of-flight range finder at 0x29, looking down, through
//     Pololu's VL53L1X library (long distance mode, 33 ms budget, 30 Hz).
// An absent sensor is reported absent to the core (st3m_fw_alt_present) and never
// read again; the core fuses what is read and sends ALT_SENSORS (st3m_altsens.h).
#pragma once

#include <stdint.h>

#include "st3m_fw.h"

// Probe both sensors and configure those found; tells fw which are present.
void altsensors_begin(st3m_fw_t *fw);

// At most one sensor transaction per call: the baro every 40 ms, the range finder
// when it has a new result (polled every 33 ms); readings go to fw with now_us.
void altsensors_tick(st3m_fw_t *fw, uint32_t now_us);
