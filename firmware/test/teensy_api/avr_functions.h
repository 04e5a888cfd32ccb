// avr_functions.h (teensy_api): the EEPROM functions of teensy4/avr_functions.h the
// glue calls (Teensy 4: 1080 bytes emulated in flash, E2END 0x437).
#pragma once

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

void eeprom_read_block(void *buf, const void *addr, uint32_t len);
void eeprom_write_block(const void *buf, void *addr, uint32_t len);

#ifdef __cplusplus
}
#endif
