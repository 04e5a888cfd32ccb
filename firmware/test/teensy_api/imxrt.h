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
