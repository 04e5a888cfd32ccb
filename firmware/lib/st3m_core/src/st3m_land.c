#include "st3m_land.h"

#include <math.h>
#include <string.h>

#include "st3m_ahrs.h" /* ST3M_GRAVITY */

static void st3m_land_push_(st3m_land_t *ld, const st3m_land_bucket_t *b);
static bool st3m_land_stats_(const st3m_land_t *ld, float *mean, float *std, float *gyro_rms);
static bool st3m_land_finite3_(const float v[3]);

void st3m_land_default_config(st3m_land_config_t *cfg)
{
    cfg->impact_m_s2 = 4.0f;       /* the gear meeting the ground at 0.1 m/s already gives > 10 m/s^2 */
    cfg->accel_tol_m_s2 = 1.0f;    /* a probe at half the hover thrust reads |f| = g/2 in the air */
    cfg->accel_std_m_s2 = 1.0f;    /* airframe vibration at idle-ish thrust stays below it */
    cfg->gyro_max_rad_s = 0.5f;
    cfg->lpf_tau_s = 0.02f;
    cfg->bucket_us = 12500u;       /* window 8 x 12.5 ms = 100 ms: an impact leaves it within 0.1 s */
    cfg->still_us = 250000u;
    cfg->still_noimpact_us = 1500000u;
    cfg->probe_us = 300000u;
    cfg->probe_on_impact = 1u;     /* the controlled landing: lower the thrust at the touchdown */
    cfg->probe_max_us = 1500000u;
}

bool st3m_land_config_valid(const st3m_land_config_t *c)
{
    return isfinite(c->impact_m_s2) && c->impact_m_s2 >= 0.0f && isfinite(c->accel_tol_m_s2) &&
           c->accel_tol_m_s2 > 0.0f && isfinite(c->accel_std_m_s2) && c->accel_std_m_s2 > 0.0f &&
           isfinite(c->gyro_max_rad_s) && c->gyro_max_rad_s > 0.0f && isfinite(c->lpf_tau_s) &&
           c->lpf_tau_s >= 0.0f && c->lpf_tau_s <= 10.0f && c->bucket_us > 0u && c->probe_on_impact <= 1u &&
           /* a probe must last long enough for a fall to show through the low-pass */
           c->probe_us >= ST3M_LAND_PROBE_MIN_US && (float)c->probe_us * 1e-6f >= 5.0f * c->lpf_tau_s;
}

bool st3m_land_init(st3m_land_t *ld, const st3m_land_config_t *cfg)
{
    bool ok = cfg != NULL && st3m_land_config_valid(cfg);
    memset(ld, 0, sizeof *ld);
    if (ok) {
        ld->cfg = *cfg;
    } else {
        st3m_land_default_config(&ld->cfg);
    }
    ld->f_fast = ST3M_GRAVITY;
    st3m_land_rearm(ld);
    return ok;
}

void st3m_land_rearm(st3m_land_t *ld)
{
    ld->impact_seen = false;
    ld->still = false;
    ld->still_since_us = 0u;
    ld->probing = false;
    ld->settling = false;
    ld->probe_since_us = 0u;
}

static bool st3m_land_finite3_(const float v[3]) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

static void st3m_land_push_(st3m_land_t *ld, const st3m_land_bucket_t *b)
{
    ld->ring[ld->ring_head] = *b;
    ld->ring_head = (ld->ring_head + 1u) % ST3M_LAND_BUCKETS;
    if (ld->ring_count < ST3M_LAND_BUCKETS) {
        ld->ring_count++;
    }
}

/* Mean and std of |f| - g and RMS |gyro| over the full ring and the bucket being filled;
 * false until the ring is full with at least one sample per bucket on average. */
static bool st3m_land_stats_(const st3m_land_t *ld, float *mean, float *std, float *gyro_rms)
{
    float s = ld->cur.sum, s2 = ld->cur.sum2, w2 = ld->cur.wsum2, n;
    uint32_t cnt = ld->cur.n;
    uint32_t k;
    if (ld->ring_count < ST3M_LAND_BUCKETS) {
        return false;
    }
    for (k = 0; k < ST3M_LAND_BUCKETS; ++k) {
        s += ld->ring[k].sum;
        s2 += ld->ring[k].sum2;
        w2 += ld->ring[k].wsum2;
        cnt += ld->ring[k].n;
    }
    if (cnt < ST3M_LAND_BUCKETS) {
        return false;
    }
    n = (float)cnt;
    *mean = s / n;
    *std = sqrtf(fmaxf(s2 / n - *mean * *mean, 0.0f));
    *gyro_rms = sqrtf(w2 / n);
    return true;
}

bool st3m_land_feed(st3m_land_t *ld, const float accel[3], const float gyro[3], uint32_t now_us)
{
    float fn, x, w2, mean, std, grms;
    bool still;
    uint32_t gap_us;
    if (!st3m_land_finite3_(accel) || !st3m_land_finite3_(gyro)) {
        return false;
    }
    fn = sqrtf(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]);
    w2 = gyro[0] * gyro[0] + gyro[1] * gyro[1] + gyro[2] * gyro[2];
    if (!(fn <= ST3M_LAND_ACCEL_MAX_M_S2) || !(w2 <= ST3M_LAND_GYRO_MAX_RAD_S * ST3M_LAND_GYRO_MAX_RAD_S)) {
        return false; /* beyond any IMU's range: a corrupt sample, which would poison the low-pass */
    }
    gap_us = ld->have_sample ? (uint32_t)(now_us - ld->last_us) : UINT32_MAX;
    if (!ld->have_sample) {
        ld->f_fast = fn;
        ld->cur_start_us = now_us;
        ld->have_sample = true;
    } else {
        float dt = (float)(uint32_t)(now_us - ld->last_us) * 1e-6f;
        const uint32_t elapsed = (uint32_t)(now_us - ld->cur_start_us);
        float alpha;
        if (dt > 0.1f) {
            dt = 0.1f;
        }
        alpha = ld->cfg.lpf_tau_s > 0.0f ? dt / (ld->cfg.lpf_tau_s + dt) : 1.0f;
        ld->f_fast += alpha * (fn - ld->f_fast);
        if (elapsed >= ld->cfg.bucket_us) {
            const uint32_t k = elapsed / ld->cfg.bucket_us; /* buckets that ended (the rest empty) */
            const st3m_land_bucket_t empty = {0.0f, 0.0f, 0.0f, 0u};
            uint32_t j;
            st3m_land_push_(ld, &ld->cur);
            for (j = 1u; j < k && j <= ST3M_LAND_BUCKETS; ++j) {
                st3m_land_push_(ld, &empty); /* a gap in the samples: the window thins out */
            }
            ld->cur = empty;
            ld->cur_start_us = k > ST3M_LAND_BUCKETS ? now_us : ld->cur_start_us + k * ld->cfg.bucket_us;
        }
    }
    ld->last_us = now_us;
    x = fn - ST3M_GRAVITY;
    ld->cur.sum += x;
    ld->cur.sum2 += x * x;
    ld->cur.wsum2 += w2;
    ld->cur.n++;
    /* an impact is now: the sample too exceeds the threshold, so one that is still decaying in
     * the low-pass from before the last re-arm does not count */
    if (ld->cfg.impact_m_s2 > 0.0f && ld->f_fast - ST3M_GRAVITY > ld->cfg.impact_m_s2 &&
        x > ld->cfg.impact_m_s2) {
        if (!ld->impact_seen) {
            ld->impacts++;
        }
        ld->impact_seen = true;
    }
    if (st3m_land_stats_(ld, &mean, &std, &grms)) {
        still = fabsf(mean) < ld->cfg.accel_tol_m_s2 && std < ld->cfg.accel_std_m_s2 &&
                grms < ld->cfg.gyro_max_rad_s;
    } else {
        /* a window thinned by lost samples (a lossy link drops about half of the ground's
         * TELEMETRY) keeps the last verdict while samples keep coming; after a gap as long as the
         * window, or before the window first fills, nothing is still */
        still = ld->still && ld->ring_count == ST3M_LAND_BUCKETS &&
                gap_us < ST3M_LAND_BUCKETS * ld->cfg.bucket_us;
    }
    if (still && !ld->still) {
        ld->still_since_us = now_us;
    }
    ld->still = still;
    return true;
}

uint8_t st3m_land_step(st3m_land_t *ld, uint32_t now_us, bool hint)
{
    const bool impact_ok = ld->cfg.impact_m_s2 <= 0.0f || ld->impact_seen;
    uint32_t still_for;
    if (!ld->have_sample || (uint32_t)(now_us - ld->last_us) > 2u * ld->cfg.bucket_us) {
        /* no recent IMU sample: nothing is known to be still, and a probe cannot be judged */
        if (ld->probing) {
            ld->probing = false;
            ld->settling = false;
        }
        ld->still = false;
        return ST3M_LAND_AIRBORNE;
    }
    if (ld->probing) {
        if (ld->f_fast < ST3M_GRAVITY - ld->cfg.accel_tol_m_s2) {
            /* the lowered thrust made the specific force fall: only the rotors hold it up, it flies */
            ld->probes_airborne++;
            st3m_land_rearm(ld);
            return ST3M_LAND_AIRBORNE;
        }
        if (ld->settling) {
            /* begun at the impact: on the gear under the low thrust, wait for stillness */
            const uint32_t in_probe = (uint32_t)(now_us - ld->probe_since_us);
            if (ld->still && (uint32_t)(now_us - ld->still_since_us) >= ld->cfg.still_us &&
                in_probe >= ld->cfg.probe_us) {
                return ST3M_LAND_LANDED;
            }
            if (in_probe >= ld->cfg.probe_max_us) {
                ld->probing = false; /* never still: give up, forget the impact (stillness may probe later) */
                ld->settling = false;
                ld->impact_seen = false;
                return ST3M_LAND_AIRBORNE;
            }
            return ST3M_LAND_PROBING;
        }
        if (!ld->still) {
            /* a bounce or a tip-over: wait for stillness again, then probe anew */
            ld->probing = false;
            return ST3M_LAND_AIRBORNE;
        }
        if ((uint32_t)(now_us - ld->probe_since_us) >= ld->cfg.probe_us) {
            return ST3M_LAND_LANDED;
        }
        return ST3M_LAND_PROBING;
    }
    if (hint && ld->cfg.probe_on_impact != 0u && ld->impact_seen) {
        ld->probing = true;
        ld->settling = true;
        ld->probe_since_us = now_us;
        ld->probes++;
        return ST3M_LAND_PROBING;
    }
    if (!ld->still || !hint) {
        return ST3M_LAND_AIRBORNE;
    }
    still_for = (uint32_t)(now_us - ld->still_since_us);
    if ((impact_ok && still_for >= ld->cfg.still_us) ||
        (ld->cfg.still_noimpact_us > 0u && still_for >= ld->cfg.still_noimpact_us)) {
        ld->probing = true;
        ld->settling = ld->cfg.probe_on_impact != 0u; /* in that mode every probe judges stillness under it */
        ld->probe_since_us = now_us;
        ld->probes++;
        return ld->cfg.probe_us == 0u ? ST3M_LAND_LANDED : ST3M_LAND_PROBING;
    }
    return ST3M_LAND_AIRBORNE;
}

void st3m_land_window(const st3m_land_t *ld, float *mean_m_s2, float *std_m_s2, float *gyro_rms_rad_s)
{
    if (!st3m_land_stats_(ld, mean_m_s2, std_m_s2, gyro_rms_rad_s)) {
        *mean_m_s2 = *std_m_s2 = *gyro_rms_rad_s = NAN;
    }
}

void st3m_land_info(const st3m_land_t *ld, uint32_t out[4])
{
    out[0] = ld->impacts;
    out[1] = ld->probes;
    out[2] = ld->probes_airborne;
    out[3] = (ld->impact_seen ? 1u : 0u) | (ld->still ? 2u : 0u) | (ld->probing ? 4u : 0u);
}

uint32_t st3m_land_sizeof(void) { return (uint32_t)sizeof(st3m_land_t); }
