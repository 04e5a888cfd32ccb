// core_pins.h (teensy_api): timing, PWM and analog functions of teensy4/core_pins.h
// that the glue calls, with the core's signatures. Declarations only.
#pragma once

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

uint32_t micros(void);

void analogWrite(uint8_t pin, int val);
uint32_t analogWriteRes(uint32_t bits);
static inline uint32_t analogWriteResolution(uint32_t bits) { return analogWriteRes(bits); }
void analogWriteFrequency(uint8_t pin, float frequency);
int analogRead(uint8_t pin);

#ifdef __cplusplus
}
#endif
