#include "st3m_altsens.h"

#include <math.h>
#include <string.h>

void st3m_altsens_init(st3m_altsens_t *a)
{
    memset(a, 0, sizeof *a);
    a->last.baro_alt_m = NAN;
    a->last.range_m = NAN;
}

void st3m_altsens_present(st3m_altsens_t *a, bool baro, bool range)
{
    a->last.flags = (uint8_t)((baro ? ST3M_ALT_FLAG_BARO_PRESENT : 0u) |
                              (range ? ST3M_ALT_FLAG_RANGE_PRESENT : 0u));
}

void st3m_altsens_baro(st3m_altsens_t *a, st3m_nav_t *nav, float alt_m, bool valid, uint32_t now_us)
{
    bool ok = (a->last.flags & ST3M_ALT_FLAG_BARO_PRESENT) != 0u && valid && isfinite(alt_m) &&
              fabsf(alt_m) <= ST3M_ALTSENS_ALT_MAX_M;
    a->last.baro_t_us = now_us;
    a->last.baro_alt_m = ok ? alt_m : NAN;
    a->last.flags = (uint8_t)(ok ? a->last.flags | ST3M_ALT_FLAG_BARO_VALID
                                 : a->last.flags & ~ST3M_ALT_FLAG_BARO_VALID);
    a->fresh = true;
    if (!ok) {
        a->n_invalid++;
        return;
    }
    a->n_baro++;
    if (nav != NULL) {
        (void)st3m_nav_fuse_baro(nav, alt_m, ST3M_ALTSENS_BARO_SIGMA_M, now_us, now_us);
    }
}

void st3m_altsens_range(st3m_altsens_t *a, st3m_nav_t *nav, float range_m, bool valid, uint32_t now_us)
{
    bool ok = (a->last.flags & ST3M_ALT_FLAG_RANGE_PRESENT) != 0u && valid && isfinite(range_m) &&
              range_m > 0.0f && range_m <= ST3M_ALTSENS_RANGE_MAX_M;
    a->last.range_t_us = now_us;
    a->last.range_m = ok ? range_m : NAN;
    a->last.flags = (uint8_t)(ok ? a->last.flags | ST3M_ALT_FLAG_RANGE_VALID
                                 : a->last.flags & ~ST3M_ALT_FLAG_RANGE_VALID);
    a->fresh = true;
    if (!ok) {
        a->n_invalid++;
        return;
    }
    a->n_range++;
    if (nav != NULL) {
        float s = ST3M_ALTSENS_RANGE_SIGMA_M + ST3M_ALTSENS_RANGE_SIGMA_FRAC * range_m;
        (void)st3m_nav_fuse_range(nav, range_m, s, now_us, now_us);
    }
}

bool st3m_altsens_due(st3m_altsens_t *a, uint32_t now_us, st3m_alt_sensors_t *out)
{
    if ((a->last.flags & (ST3M_ALT_FLAG_BARO_PRESENT | ST3M_ALT_FLAG_RANGE_PRESENT)) == 0u || !a->fresh) {
        return false;
    }
    if (a->sent_once && (uint32_t)(now_us - a->last_tx_us) < ST3M_ALTSENS_PERIOD_US) {
        return false;
    }
    a->sent_once = true;
    a->last_tx_us = now_us;
    a->fresh = false;
    *out = a->last;
    return true;
}
