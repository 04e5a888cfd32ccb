// trng.h: the i.MX RT1062's true random number generator (TRNG), for the
// device's boot session (SPEC.md, "Authenticated frames").
#pragma once

#include <stdint.h>

// A random, non-zero 32-bit value from the TRNG (blocks until one generation
// of 512 bits is ready: a few ms with the reset-default sampling settings).
uint32_t st3m_trng_session();
