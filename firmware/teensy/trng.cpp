// trng.cpp: boot session from the i.MX RT1062 TRNG (reference manual, chapter
// "True Random Number Generator (TRNG)"). The TRNG runs with its reset-default
// sampling and statistical-test settings: RST_DEF in program mode loads them,
// clearing PRGM starts a generation, ENT_VAL says ENT0..ENT15 (512 bits) hold
// it, and reading ENT15 starts the next one. A failed statistical test sets
// ERR: the TRNG is reset and started again.
#include <Arduino.h>

#include "trng.h"

namespace {

void trng_restart()
{
    TRNG_MCTL = TRNG_MCTL_RST_DEF | TRNG_MCTL_PRGM; // program mode, default settings, ERR cleared
    TRNG_MCTL = TRNG_MCTL_RST_DEF;                   // run mode: a generation starts
}

} // namespace

uint32_t st3m_trng_session()
{
    CCM_CCGR6 |= CCM_CCGR6_TRNG(CCM_CCGR_ON);
    trng_restart();
    for (;;) {
        const uint32_t mctl = TRNG_MCTL;
        if (mctl & TRNG_MCTL_ERR) {
            trng_restart();
            continue;
        }
        if (!(mctl & TRNG_MCTL_ENT_VAL)) {
            continue;
        }
        // Fold the 512 bits into 32; reading ENT15 last starts the next generation.
        uint32_t s = TRNG_ENT0 ^ TRNG_ENT1 ^ TRNG_ENT2 ^ TRNG_ENT3 ^ TRNG_ENT4 ^ TRNG_ENT5 ^ TRNG_ENT6 ^
                     TRNG_ENT7;
        s ^= TRNG_ENT8 ^ TRNG_ENT9 ^ TRNG_ENT10 ^ TRNG_ENT11 ^ TRNG_ENT12 ^ TRNG_ENT13 ^ TRNG_ENT14;
        s ^= TRNG_ENT15;
        if (s != 0u) {
            return s;
        }
    }
}
