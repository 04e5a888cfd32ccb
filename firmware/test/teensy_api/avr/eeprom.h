// avr/eeprom.h (teensy_api): as teensy4/avr/eeprom.h, the AVR-style EEPROM names.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "../avr_functions.h"

#define E2END 0x437
