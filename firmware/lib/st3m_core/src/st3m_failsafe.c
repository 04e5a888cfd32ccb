#include "st3m_failsafe.h"

#include <math.h>

#include "st3m_ahrs.h"

static void st3m_fs_enter_(st3m_failsafe_t *fs, st3m_state_t s, uint32_t now_us);
static bool st3m_fs_recovered_(const st3m_failsafe_t *fs, uint32_t now_us);

static void st3m_fs_enter_(st3m_failsafe_t *fs, st3m_state_t s, uint32_t now_us)
{
    fs->state = s;
    fs->state_since_us = now_us;
}

void st3m_failsafe_init(st3m_failsafe_t *fs, const st3m_failsafe_config_t *cfg, uint32_t now_us)
{
    fs->cfg = *cfg;
    fs->state = ST3M_STATE_DISARMED;
    fs->state_since_us = now_us;
    fs->have_cmd = false;
    fs->last_cmd_us = now_us;
    fs->streak = false;
    fs->streak_start_us = now_us;
}

bool st3m_failsafe_link_fresh(const st3m_failsafe_t *fs, uint32_t now_us)
{
    return fs->have_cmd && (uint32_t)(now_us - fs->last_cmd_us) < fs->cfg.link_timeout_us;
}

void st3m_failsafe_on_valid_command(st3m_failsafe_t *fs, uint32_t now_us)
{
    if (!fs->streak || !fs->have_cmd ||
        (uint32_t)(now_us - fs->last_cmd_us) > fs->cfg.recovery_max_gap_us) {
        fs->streak = true;
        fs->streak_start_us = now_us;
    }
    fs->have_cmd = true;
    fs->last_cmd_us = now_us;
}

void st3m_failsafe_on_rejected_command(st3m_failsafe_t *fs)
{
    fs->streak = false;
}

bool st3m_failsafe_on_arm(st3m_failsafe_t *fs, bool arm, bool may_arm, uint32_t now_us)
{
    if (!arm) {
        st3m_fs_enter_(fs, ST3M_STATE_DISARMED, now_us);
        return true;
    }
    switch (fs->state) {
    case ST3M_STATE_ARMED:
        return true;
    case ST3M_STATE_DISARMED:
        if (may_arm && st3m_failsafe_link_fresh(fs, now_us)) {
            st3m_fs_enter_(fs, ST3M_STATE_ARMED, now_us);
            return true;
        }
        return false;
    case ST3M_STATE_FAILSAFE_HOLD:
    case ST3M_STATE_FAILSAFE_DESCEND:
    default:
        return false;
    }
}

static bool st3m_fs_recovered_(const st3m_failsafe_t *fs, uint32_t now_us)
{
    return st3m_failsafe_link_fresh(fs, now_us) && fs->streak &&
           (uint32_t)(now_us - fs->last_cmd_us) <= fs->cfg.recovery_max_gap_us &&
           (uint32_t)(fs->last_cmd_us - fs->streak_start_us) >= fs->cfg.recovery_us;
}

st3m_state_t st3m_failsafe_update(st3m_failsafe_t *fs, uint32_t now_us, bool touchdown)
{
    uint32_t in_state = (uint32_t)(now_us - fs->state_since_us);
    if (fs->have_cmd && (uint32_t)(now_us - fs->last_cmd_us) >= fs->cfg.link_timeout_us) {
        /* stale: forgotten, so the u32 clock's wrap (71.6 min) never makes it read fresh again */
        fs->have_cmd = false;
    }
    switch (fs->state) {
    case ST3M_STATE_DISARMED:
        break;
    case ST3M_STATE_ARMED:
        if (!st3m_failsafe_link_fresh(fs, now_us)) {
            st3m_fs_enter_(fs, ST3M_STATE_FAILSAFE_HOLD, now_us);
            fs->streak = false;
        }
        break;
    case ST3M_STATE_FAILSAFE_HOLD:
        if (st3m_fs_recovered_(fs, now_us)) {
            st3m_fs_enter_(fs, ST3M_STATE_ARMED, now_us);
        } else if (in_state >= fs->cfg.hold_us) {
            st3m_fs_enter_(fs, ST3M_STATE_FAILSAFE_DESCEND, now_us);
        }
        break;
    case ST3M_STATE_FAILSAFE_DESCEND:
        if (st3m_fs_recovered_(fs, now_us)) {
            st3m_fs_enter_(fs, ST3M_STATE_ARMED, now_us);
        } else if (touchdown || in_state >= fs->cfg.descend_max_us) {
            st3m_fs_enter_(fs, ST3M_STATE_DISARMED, now_us);
        }
        break;
    default:
        st3m_fs_enter_(fs, ST3M_STATE_DISARMED, now_us);
        break;
    }
    return fs->state;
}

void st3m_touchdown_init(st3m_touchdown_t *td, const st3m_touchdown_config_t *cfg)
{
    td->cfg = *cfg;
    td->f_lpf = ST3M_GRAVITY;
    td->have_sample = false;
    td->last_us = 0;
    st3m_touchdown_rearm(td);
}

void st3m_touchdown_rearm(st3m_touchdown_t *td)
{
    td->impact_seen = false;
    td->still = false;
    td->still_since_us = 0;
    td->probing = false;
    td->probe_since_us = 0;
}

void st3m_touchdown_feed(st3m_touchdown_t *td, const float accel[3], const float gyro[3], uint32_t now_us)
{
    float fn = sqrtf(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]);
    float wn = sqrtf(gyro[0] * gyro[0] + gyro[1] * gyro[1] + gyro[2] * gyro[2]);
    bool still;
    if (!td->have_sample) {
        td->f_lpf = fn;
        td->have_sample = true;
    } else {
        float dt = (float)(uint32_t)(now_us - td->last_us) * 1e-6f;
        float alpha;
        if (dt > 0.1f) {
            dt = 0.1f;
        }
        alpha = td->cfg.lpf_tau_s > 0.0f ? dt / (td->cfg.lpf_tau_s + dt) : 1.0f;
        td->f_lpf += alpha * (fn - td->f_lpf);
    }
    td->last_us = now_us;
    /* an impact is now: the sample too exceeds the threshold (the low-pass only rises above it on
     * such samples), so one before the last re-arm that is still decaying in f_lpf does not count */
    if (td->f_lpf - ST3M_GRAVITY > td->cfg.impact_m_s2 && fn - ST3M_GRAVITY > td->cfg.impact_m_s2 &&
        td->cfg.impact_m_s2 > 0.0f) {
        td->impact_seen = true;
    }
    still = fabsf(td->f_lpf - ST3M_GRAVITY) < td->cfg.accel_tol_m_s2 && wn < td->cfg.gyro_max_rad_s;
    if (still && !td->still) {
        td->still_since_us = now_us;
    }
    td->still = still;
}

uint8_t st3m_touchdown_step(st3m_touchdown_t *td, uint32_t now_us)
{
    bool impact_ok = td->cfg.impact_m_s2 <= 0.0f || td->impact_seen;
    if (td->probing) {
        if (td->f_lpf < ST3M_GRAVITY - td->cfg.accel_tol_m_s2) {
            /* the throttle cut made the specific force fall: nothing holds the
             * vehicle up but its rotors, it is in the air */
            st3m_touchdown_rearm(td);
            return ST3M_TD_AIRBORNE;
        }
        if (!td->still) {
            /* a bounce or a tip-over: wait for stillness again, then probe anew */
            td->probing = false;
            return ST3M_TD_AIRBORNE;
        }
        if ((uint32_t)(now_us - td->probe_since_us) >= td->cfg.probe_us) {
            return ST3M_TD_LANDED;
        }
        return ST3M_TD_PROBING;
    }
    if (impact_ok && td->still && (uint32_t)(now_us - td->still_since_us) >= td->cfg.still_us) {
        td->probing = true;
        td->probe_since_us = now_us;
        return td->cfg.probe_us == 0u ? ST3M_TD_LANDED : ST3M_TD_PROBING;
    }
    return ST3M_TD_AIRBORNE;
}
