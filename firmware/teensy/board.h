// board.h: pins and build options of the Teensy 4.0 glue (see firmware/README.md
// for the wiring table). Override any of these with build_flags in platformio.ini.
#pragma once

// ---- link to the ground station --------------------------------------------
// Serial1 (pins 0 RX1 / 1 TX1) to the Bluetooth module; -DST3M_LINK_USB uses
// the USB serial port instead.
#ifndef ST3M_LINK_BAUD
#define ST3M_LINK_BAUD 115200
#endif
#ifdef ST3M_LINK_USB
#define ST3M_LINK Serial
#else
#define ST3M_LINK Serial1
#endif
// Bytes added to Serial1's 64-byte receive ring (addMemoryForRead): the link must
// survive the longest loop stall, a failed I2C transaction (about 66 ms), without
// losing bytes: 1024 + 64 bytes are 94 ms at 115200 baud.
#ifndef ST3M_LINK_RX_EXTRA
#define ST3M_LINK_RX_EXTRA 1024
#endif
// USB link: a host that has not taken a transfer for this long is not reading;
// frames queued meanwhile are dropped, not delivered late (main.cpp link_tx).
#ifndef ST3M_USB_STALE_US
#define ST3M_USB_STALE_US 20000u
#endif

// ---- actuators ---------------------------------------------------------------
// ESCs on FlexPWM4 submodule 2 (pins 2, 3) and FlexPWM2 submodule 0 (pin 4): all
// three at the ESC frame rate. Servos on FlexPWM2 submodules 1 and 2 (pins 5, 6)
// at 50 Hz. Pins that share a submodule share its frequency: leave pins 9 and 33
// (FlexPWM2.2 / FlexPWM2.0) unused for PWM.
#define ST3M_PIN_ESC1 2   // front lift rotor (rotor 1)
#define ST3M_PIN_ESC2 3   // right rear rotor (rotor 2)
#define ST3M_PIN_ESC3 4   // left rear rotor (rotor 3)
#define ST3M_PIN_SERVO1 5 // right tilt servo (tilt_1)
#define ST3M_PIN_SERVO2 6 // left tilt servo (tilt_2)
#define ST3M_PWM_BITS 15  // analogWriteResolution: 0.076 us steps at 400 Hz

// ---- IMU: MPU-6050 / MPU-6500 / MPU-9250 on Wire (pins 18 SDA0 / 19 SCL0), 3.3 V --
#ifndef ST3M_MPU6050_ADDR
#define ST3M_MPU6050_ADDR 0x68 // AD0 low; 0x69 with AD0 high
#endif
#define ST3M_I2C_HZ 400000

// ---- battery (optional) -------------------------------------------------------
// An analog pin behind a divider (e.g. 10k / 1k for 4S: 16.8 V -> 1.53 V);
// -1 = not fitted (STATUS reports 0 mV). Give a number or a macro, e.g.
// -DST3M_BATTERY_PIN=PIN_A9 or =23: it is tested in #if, where the core's A9 (a
// static const) would read as 0.
#ifndef ST3M_BATTERY_PIN
#define ST3M_BATTERY_PIN -1
#endif
#ifndef ST3M_BATTERY_DIVIDER
#define ST3M_BATTERY_DIVIDER 11.0f
#endif

// ---- stored parameters (st3m_params.h) -------------------------------------------
// EEPROM byte address of the parameter image (ST3M_PARAMS_IMAGE_SIZE = 84 bytes;
// the Teensy 4.0 emulates 1080 bytes of EEPROM).
#ifndef ST3M_PARAMS_EEPROM_ADDR
#define ST3M_PARAMS_EEPROM_ADDR 0
#endif
// EEPROM byte address of the link key image (ST3M_KEYSTORE_IMAGE_SIZE = 44 bytes, with
// its CRC; written when KEY_SET / KEY_CLEAR arrive over USB while disarmed).
#ifndef ST3M_KEY_EEPROM_ADDR
#define ST3M_KEY_EEPROM_ADDR 128
#endif

// ---- timing ----------------------------------------------------------------------
#define ST3M_LOOP_US 1000 // 1 kHz control loop (IMU, AHRS, failsafe, outputs)
// WDOG1 timeout = (WT + 1) * 0.5 s; WT = 0 is the shortest it offers: 0.5 s.
#define ST3M_WDOG_WT 0
