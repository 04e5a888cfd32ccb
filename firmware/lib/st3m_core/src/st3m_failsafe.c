#include "st3m_failsafe.h"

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
