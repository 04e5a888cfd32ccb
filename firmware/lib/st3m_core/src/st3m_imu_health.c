#include "st3m_imu_health.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

static bool st3m_imu_reached_(uint32_t now_us, uint32_t t_us);
static void st3m_imu_wait_(st3m_imu_health_t *h, uint32_t now_us, uint32_t wait_us);
static void st3m_imu_goto_(st3m_imu_health_t *h, st3m_imu_state_t s, uint32_t now_us, uint32_t wait_us);
static void st3m_imu_failed_(st3m_imu_health_t *h, uint32_t now_us);
static void st3m_imu_reinit_(st3m_imu_health_t *h, uint32_t now_us, uint32_t *why);
static void st3m_imu_cal_restart_(st3m_imu_health_t *h);
static void st3m_imu_cal_feed_(st3m_imu_health_t *h, const st3m_imu_io_t *io, uint32_t now_us);
static bool st3m_imu_read_(st3m_imu_health_t *h, const st3m_imu_io_t *io, uint32_t now_us, bool may_calibrate,
                           float gyro_out[3]);

/* t has been reached (u32 clock, waits shorter than 2^31 us). */
static bool st3m_imu_reached_(uint32_t now_us, uint32_t t_us) { return (int32_t)(now_us - t_us) >= 0; }

static void st3m_imu_wait_(st3m_imu_health_t *h, uint32_t now_us, uint32_t wait_us)
{
    h->wait_until_us = now_us + wait_us;
}

static void st3m_imu_goto_(st3m_imu_health_t *h, st3m_imu_state_t s, uint32_t now_us, uint32_t wait_us)
{
    h->state = s;
    st3m_imu_wait_(h, now_us, wait_us);
}

/* A failed operation: back off, doubling per consecutive failure. */
static void st3m_imu_failed_(st3m_imu_health_t *h, uint32_t now_us)
{
    uint32_t wait = h->cfg.backoff_min_us;
    uint32_t k;
    h->counters.failed_ops++;
    if (h->failures < 0xFFFFFFFFu) {
        h->failures++;
    }
    for (k = 1u; k < h->failures && wait < h->cfg.backoff_max_us; ++k) {
        wait = (wait > h->cfg.backoff_max_us / 2u) ? h->cfg.backoff_max_us : 2u * wait;
    }
    if (wait > h->cfg.backoff_max_us) {
        wait = h->cfg.backoff_max_us;
    }
    st3m_imu_wait_(h, now_us, wait);
}

/* Start the initialisation over (keeps the back-off already set and the bias). */
static void st3m_imu_reinit_(st3m_imu_health_t *h, uint32_t now_us, uint32_t *why)
{
    (void)now_us;
    if (h->state == ST3M_IMU_STATE_RUN) {
        h->counters.faults++;
        if (why != NULL) {
            (*why)++;
        }
    }
    h->state = ST3M_IMU_STATE_RESET;
    h->stale = 0u;
    h->frozen = 0u;
    h->have_last = false;
    st3m_imu_cal_restart_(h);
}

static void st3m_imu_cal_restart_(st3m_imu_health_t *h)
{
    if (h->cal_active) {
        h->counters.cal_restarts++;
    }
    h->cal_active = false;
    h->cal_n = 0u;
}

static void st3m_imu_cal_feed_(st3m_imu_health_t *h, const st3m_imu_io_t *io, uint32_t now_us)
{
    int k;
    bool still = true;
    if (h->cal_active) {
        for (k = 0; k < 3; ++k) {
            float gmin = io->gyro[k] < h->cal_gmin[k] ? io->gyro[k] : h->cal_gmin[k];
            float gmax = io->gyro[k] > h->cal_gmax[k] ? io->gyro[k] : h->cal_gmax[k];
            float amin = io->accel[k] < h->cal_amin[k] ? io->accel[k] : h->cal_amin[k];
            float amax = io->accel[k] > h->cal_amax[k] ? io->accel[k] : h->cal_amax[k];
            if (!(gmax - gmin <= h->cfg.cal_gyro_span_rad_s) || !(amax - amin <= h->cfg.cal_accel_span_m_s2)) {
                still = false;
            }
            h->cal_gmin[k] = gmin;
            h->cal_gmax[k] = gmax;
            h->cal_amin[k] = amin;
            h->cal_amax[k] = amax;
        }
        if (!still) {
            st3m_imu_cal_restart_(h); /* moved: this sample starts the next window */
        }
    }
    if (!h->cal_active) {
        h->cal_active = true;
        h->cal_start_us = now_us;
        h->cal_n = 0u;
        for (k = 0; k < 3; ++k) {
            h->cal_sum[k] = 0.0f;
            h->cal_gmin[k] = h->cal_gmax[k] = io->gyro[k];
            h->cal_amin[k] = h->cal_amax[k] = io->accel[k];
        }
    }
    for (k = 0; k < 3; ++k) {
        h->cal_sum[k] += io->gyro[k];
    }
    h->cal_n++;
    if ((uint32_t)(now_us - h->cal_start_us) >= h->cfg.cal_us) {
        for (k = 0; k < 3; ++k) {
            h->bias[k] = h->cal_sum[k] / (float)h->cal_n;
        }
        h->calibrated = true;
        h->cal_active = false;
    }
}

static bool st3m_imu_read_(st3m_imu_health_t *h, const st3m_imu_io_t *io, uint32_t now_us, bool may_calibrate,
                           float gyro_out[3])
{
    bool same = h->have_last;
    int k;
    for (k = 0; k < 3; ++k) {
        if (!isfinite(io->accel[k]) || !isfinite(io->gyro[k])) {
            st3m_imu_cal_restart_(h); /* never averaged into the bias; the core rejects it too */
            return false;
        }
    }
    if ((io->value & ST3M_MPU_INT_DATA_RDY) == 0u) {
        h->counters.stale_reads++;
        h->stale++; /* no data, no evidence: a calibration window goes on (the two clocks beat) */
        if (h->stale >= h->cfg.stale_after_reads) {
            st3m_imu_reinit_(h, now_us, &h->counters.stale_faults);
        }
        return false;
    }
    h->stale = 0u;
    for (k = 0; k < 3; ++k) {
        if (io->accel[k] != h->last_accel[k] || io->gyro[k] != h->last_gyro[k]) {
            same = false;
        }
        h->last_accel[k] = io->accel[k];
        h->last_gyro[k] = io->gyro[k];
    }
    h->have_last = true;
    if (same) {
        h->frozen++;
        if (h->frozen + 1u >= h->cfg.frozen_after_samples) {
            st3m_imu_reinit_(h, now_us, &h->counters.frozen_faults);
            return false;
        }
    } else {
        h->frozen = 0u;
    }
    if (!h->calibrated) {
        if (may_calibrate) {
            st3m_imu_cal_feed_(h, io, now_us);
        } else {
            st3m_imu_cal_restart_(h);
        }
        if (!h->calibrated) {
            return false;
        }
    }
    for (k = 0; k < 3; ++k) {
        gyro_out[k] = io->gyro[k] - h->bias[k];
    }
    return true;
}

void st3m_imu_health_default_config(st3m_imu_health_config_t *cfg)
{
    cfg->backoff_min_us = 2000u;
    cfg->backoff_max_us = 100000u;
    cfg->fault_after_failures = 3u;
    cfg->stale_after_reads = 10u;
    cfg->frozen_after_samples = 20u;
    cfg->check_period_us = 100000u;
    cfg->reset_us = 100000u;
    cfg->wake_us = 10000u;
    cfg->settle_us = 200000u;
    cfg->cal_us = 500000u;
    cfg->cal_gyro_span_rad_s = 0.05f;
    cfg->cal_accel_span_m_s2 = 0.5f;
}

void st3m_imu_health_init(st3m_imu_health_t *h, const st3m_imu_health_config_t *cfg, uint32_t now_us)
{
    memset(h, 0, sizeof *h);
    if (cfg != NULL) {
        h->cfg = *cfg;
    } else {
        st3m_imu_health_default_config(&h->cfg);
    }
    h->state = ST3M_IMU_STATE_RESET;
    h->wait_until_us = now_us;
    h->last_check_us = now_us;
}

st3m_imu_op_t st3m_imu_health_next(st3m_imu_health_t *h, uint32_t now_us)
{
    st3m_imu_op_t op;
    if (!st3m_imu_reached_(now_us, h->wait_until_us)) {
        op = ST3M_IMU_OP_NONE;
    } else if (h->state == ST3M_IMU_STATE_RESET) {
        op = ST3M_IMU_OP_RESET;
    } else if (h->state == ST3M_IMU_STATE_WAKE) {
        op = ST3M_IMU_OP_WAKE;
    } else if (h->state == ST3M_IMU_STATE_IDENTIFY) {
        op = ST3M_IMU_OP_IDENTIFY;
    } else if (h->state == ST3M_IMU_STATE_CONFIGURE) {
        op = ST3M_IMU_OP_CONFIGURE;
    } else if ((uint32_t)(now_us - h->last_check_us) >= h->cfg.check_period_us) {
        op = ST3M_IMU_OP_CHECK;
    } else {
        op = ST3M_IMU_OP_READ;
    }
    h->issued = op;
    return op;
}

bool st3m_imu_health_result(st3m_imu_health_t *h, st3m_imu_op_t op, const st3m_imu_io_t *io, uint32_t now_us,
                            bool may_calibrate, float gyro_out[3])
{
    if (op == ST3M_IMU_OP_NONE || op != h->issued) {
        return false; /* nothing was asked for, or not this: ignore */
    }
    h->issued = ST3M_IMU_OP_NONE;
    if (!io->ok) {
        st3m_imu_failed_(h, now_us);
        if (h->state == ST3M_IMU_STATE_RUN) {
            st3m_imu_cal_restart_(h);
            if (h->failures >= h->cfg.fault_after_failures) {
                st3m_imu_reinit_(h, now_us, NULL);
            }
        } else {
            h->state = ST3M_IMU_STATE_RESET; /* any step failed: start over after the back-off */
        }
        return false;
    }
    h->failures = 0u;
    switch (op) {
    case ST3M_IMU_OP_RESET:
        st3m_imu_goto_(h, ST3M_IMU_STATE_WAKE, now_us, h->cfg.reset_us);
        return false;
    case ST3M_IMU_OP_WAKE:
        st3m_imu_goto_(h, ST3M_IMU_STATE_IDENTIFY, now_us, h->cfg.wake_us);
        return false;
    case ST3M_IMU_OP_IDENTIFY:
        h->chip = st3m_imu_identify(io->value);
        if (h->chip == ST3M_IMU_CHIP_UNKNOWN) {
            h->counters.bad_who_am_i++;
            st3m_imu_failed_(h, now_us); /* not our part (or a corrupted answer): retry with back-off */
            h->state = ST3M_IMU_STATE_RESET;
            return false;
        }
        st3m_imu_goto_(h, ST3M_IMU_STATE_CONFIGURE, now_us, 0u);
        return false;
    case ST3M_IMU_OP_CONFIGURE:
        /* settling needs no operation: RUN, with the wait in front of it */
        st3m_imu_goto_(h, ST3M_IMU_STATE_RUN, now_us, h->cfg.settle_us);
        h->counters.inits++;
        h->last_check_us = now_us + h->cfg.settle_us;
        h->stale = 0u;
        h->frozen = 0u;
        h->have_last = false;
        return false;
    case ST3M_IMU_OP_CHECK:
        h->last_check_us = now_us;
        if (io->value != ST3M_MPU_PWR_RUN || io->value2 != ST3M_MPU_INT_DATA_RDY_EN) {
            st3m_imu_reinit_(h, now_us, &h->counters.sleep_faults); /* reset or asleep (brown-out) */
        }
        return false;
    case ST3M_IMU_OP_READ:
        return st3m_imu_read_(h, io, now_us, may_calibrate, gyro_out);
    case ST3M_IMU_OP_NONE:
    default:
        return false;
    }
}

st3m_imu_chip_t st3m_imu_identify(uint8_t who_am_i)
{
    if ((who_am_i & 0x7Eu) == 0x68u) {
        return ST3M_IMU_CHIP_MPU6050;
    }
    if (who_am_i == 0x70u || who_am_i == 0x71u || who_am_i == 0x73u) {
        return ST3M_IMU_CHIP_MPU6500;
    }
    return ST3M_IMU_CHIP_UNKNOWN;
}

st3m_imu_chip_t st3m_imu_health_chip(const st3m_imu_health_t *h) { return h->chip; }

bool st3m_imu_health_ok(const st3m_imu_health_t *h, uint32_t now_us)
{
    return h->state == ST3M_IMU_STATE_RUN && st3m_imu_reached_(now_us, h->wait_until_us) && h->calibrated &&
           h->failures == 0u && h->stale == 0u;
}
