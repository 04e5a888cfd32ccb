// imxrt.h (teensy_api): the i.MX RT1062 registers and fields the glue touches,
// named as in teensy4/imxrt.h, at the reference manual's addresses.
#pragma once

#include <stdint.h>

// CCM clock gating (CCM base 0x400FC000, CCGR3 at +0x74).
#define CCM_CCGR3 (*(volatile uint32_t *)0x400FC074)
#define CCM_CCGR_ON 3
#define CCM_CCGR3_WDOG1(n) ((uint32_t)(((n) & 0x03) << 16))

// WDOG1, 16-bit registers at 0x400B8000.
#define WDOG1_WCR (*(volatile uint16_t *)0x400B8000)
#define WDOG1_WSR (*(volatile uint16_t *)0x400B8002)
#define WDOG1_WMCR (*(volatile uint16_t *)0x400B8008)
#define WDOG_WCR_WDE ((uint16_t)(1 << 2))
#define WDOG_WCR_WDT ((uint16_t)(1 << 3))
#define WDOG_WCR_SRS ((uint16_t)(1 << 4))
#define WDOG_WCR_WDA ((uint16_t)(1 << 5))
#define WDOG_WCR_SRE ((uint16_t)(1 << 6))
#define WDOG_WCR_WT(n) ((uint16_t)(((n) & 0xFF) << 8))

// CCM clock gating, CCGR6 at +0x80: TRNG clock is CG15 (bits 30..31).
#define CCM_CCGR6 (*(volatile uint32_t *)0x400FC080)
#define CCM_CCGR6_TRNG(n) ((uint32_t)(((n) & 0x03) << 30))

// TRNG, 32-bit registers at 0x400CC000: MCTL at +0x00, ENT0..ENT15 at +0x40..+0x7C.
#define TRNG_MCTL (*(volatile uint32_t *)0x400CC000)
#define TRNG_MCTL_RST_DEF ((uint32_t)(1 << 6))
#define TRNG_MCTL_ENT_VAL ((uint32_t)(1 << 10))
#define TRNG_MCTL_ERR ((uint32_t)(1 << 12))
#define TRNG_MCTL_PRGM ((uint32_t)(1 << 16))
#define TRNG_ENT0 (*(volatile uint32_t *)0x400CC040)
#define TRNG_ENT1 (*(volatile uint32_t *)0x400CC044)
#define TRNG_ENT2 (*(volatile uint32_t *)0x400CC048)
#define TRNG_ENT3 (*(volatile uint32_t *)0x400CC04C)
#define TRNG_ENT4 (*(volatile uint32_t *)0x400CC050)
#define TRNG_ENT5 (*(volatile uint32_t *)0x400CC054)
#define TRNG_ENT6 (*(volatile uint32_t *)0x400CC058)
#define TRNG_ENT7 (*(volatile uint32_t *)0x400CC05C)
#define TRNG_ENT8 (*(volatile uint32_t *)0x400CC060)
#define TRNG_ENT9 (*(volatile uint32_t *)0x400CC064)
#define TRNG_ENT10 (*(volatile uint32_t *)0x400CC068)
#define TRNG_ENT11 (*(volatile uint32_t *)0x400CC06C)
#define TRNG_ENT12 (*(volatile uint32_t *)0x400CC070)
#define TRNG_ENT13 (*(volatile uint32_t *)0x400CC074)
#define TRNG_ENT14 (*(volatile uint32_t *)0x400CC078)
#define TRNG_ENT15 (*(volatile uint32_t *)0x400CC07C)
