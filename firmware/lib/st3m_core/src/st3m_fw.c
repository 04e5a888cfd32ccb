#include "st3m_fw.h"

#include <math.h>
#include <string.h>

#include "st3m_keystore.h"
#include "st3m_onboard_pid.h"
#include "st3m_setup.h"
#include "st3m_obs.h"
#include "st3m_vehicle_config.h"

#if defined(ST3M_WITH_POLICY)
#ifndef ST3M_POLICY_HEADER
#define ST3M_POLICY_HEADER "st3m_policy.h"
#endif
#include ST3M_POLICY_HEADER
static void st3m_fw_policy_adapter_(const float *obs, float *act);
static void st3m_fw_policy_adapter_(const float *obs, float *act) { (void)st3m_policy_forward(obs, act); }
#endif


static bool st3m_fw_finite_(float x);
static bool st3m_fw_imu_ok_(const st3m_fw_t *fw, uint32_t now_us);
static bool st3m_fw_due_(uint32_t now_us, uint32_t *last_us, uint32_t period_us);
static void st3m_fw_queue_(st3m_fw_t *fw, const st3m_msg_t *msg);
static void st3m_fw_handle_(st3m_fw_t *fw, const st3m_msg_t *msg, uint32_t now_us);
static void st3m_fw_receive_(st3m_fw_t *fw, int port, const st3m_msg_t *msg, uint32_t now_us);
static void st3m_fw_key_msg_(st3m_fw_t *fw, int port, const st3m_msg_t *msg);
static void st3m_fw_count_verdict_(st3m_fw_t *fw, st3m_auth_verdict_t v);
static void st3m_fw_set_refusal_(st3m_fw_t *fw, uint8_t why);
static bool st3m_fw_policy_(st3m_fw_t *fw, uint32_t now_us, const float quat[4], void *obs_ctx, float throttle[3],
                            float tilt[2]);
static bool st3m_fw_run_policy_(st3m_fw_t *fw, uint32_t now_us, const float quat[4], st3m_obs_fn obs_fn,
                                st3m_policy_fn policy_fn, void *obs_ctx, size_t dim, float throttle[3], float tilt[2]);
static size_t st3m_fw_track_obs_(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx);
static bool st3m_fw_onboard_st3m_(st3m_fw_t *fw, uint32_t now_us, float throttle[3], float tilt[2]);
static bool st3m_fw_onboard_(st3m_fw_t *fw, uint32_t now_us, bool imu_ok, float throttle[3], float tilt[2]);
static bool st3m_fw_onboard_pid_(st3m_fw_t *fw, uint32_t now_us, float throttle[3], float tilt[2]);
static void st3m_fw_link_limits_(st3m_fw_t *fw);
static void st3m_fw_send_telemetry_(st3m_fw_t *fw, uint32_t now_us);
static void st3m_fw_send_status_(st3m_fw_t *fw, uint32_t now_us);
static float st3m_fw_vz_throttle_(st3m_fw_t *fw, bool imu_ok, float v_set, float open_loop, uint32_t now_us);

static bool st3m_fw_finite_(float x) { return isfinite(x) != 0; }

size_t st3m_fw_sizeof(int which)
{
    switch (which) {
    case ST3M_FW_SIZEOF_DEVICE:
        return sizeof(st3m_fw_t);
    case ST3M_FW_SIZEOF_CONFIG:
        return sizeof(st3m_fw_config_t);
    case ST3M_FW_SIZEOF_OUTPUTS:
        return sizeof(st3m_fw_outputs_t);
    case ST3M_FW_SIZEOF_COUNTERS:
        return sizeof(st3m_fw_counters_t);
    default:
        return 0;
    }
}

void st3m_fw_default_config(st3m_fw_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->esc_min_us = ST3M_VC_ESC_MIN_US;
    c->esc_max_us = ST3M_VC_ESC_MAX_US;
    c->esc_protocol = (uint32_t)ST3M_ESC_PWM400;
    c->servo_center_us[0] = ST3M_VC_SERVO_CENTER_US_1;
    c->servo_center_us[1] = ST3M_VC_SERVO_CENTER_US_2;
    c->servo_us_per_rad[0] = ST3M_VC_SERVO_US_PER_RAD_1;
    c->servo_us_per_rad[1] = ST3M_VC_SERVO_US_PER_RAD_2;
    c->servo_min_us[0] = c->servo_min_us[1] = ST3M_VC_SERVO_MIN_US;
    c->servo_max_us[0] = c->servo_max_us[1] = ST3M_VC_SERVO_MAX_US;
    c->tilt_min_rad = ST3M_VC_TILT_MIN_RAD;
    c->tilt_max_rad = ST3M_VC_TILT_MAX_RAD;
    c->hover_tilt_rad = ST3M_VC_HOVER_TILT_RAD;
    c->hover_throttle = ST3M_VC_HOVER_THROTTLE;
    c->descent_throttle = ST3M_VC_DESCENT_THROTTLE;
    c->arm_max_throttle = ST3M_FW_DEFAULT_ARM_MAX_THROTTLE;
    c->arm_requires_imu = 1u;
    c->link_timeout_us = ST3M_FW_DEFAULT_LINK_TIMEOUT_US;
    c->hold_us = ST3M_FW_DEFAULT_HOLD_US;
    c->descend_max_us = ST3M_VC_DESCEND_MAX_US;
    c->recovery_us = ST3M_FW_DEFAULT_RECOVERY_US;
    c->recovery_max_gap_us = ST3M_FW_DEFAULT_RECOVERY_MAX_GAP_US;
    c->imu_timeout_us = ST3M_FW_DEFAULT_IMU_TIMEOUT_US;
    c->telemetry_period_us = ST3M_FW_DEFAULT_TELEMETRY_PERIOD_US;
    c->status_period_us = ST3M_FW_DEFAULT_STATUS_PERIOD_US;
    c->td_impact_m_s2 = ST3M_FW_DEFAULT_TD_IMPACT_M_S2;
    c->td_accel_tol_m_s2 = ST3M_FW_DEFAULT_TD_ACCEL_TOL_M_S2;
    c->td_gyro_max_rad_s = ST3M_FW_DEFAULT_TD_GYRO_MAX_RAD_S;
    c->td_still_us = ST3M_FW_DEFAULT_TD_STILL_US;
    c->td_lpf_tau_s = ST3M_FW_DEFAULT_TD_LPF_TAU_S;
    c->level_kp_roll = ST3M_VC_LEVEL_KP_ROLL;
    c->level_kd_roll = ST3M_VC_LEVEL_KD_ROLL;
    c->level_kp_pitch = ST3M_VC_LEVEL_KP_PITCH;
    c->level_kd_pitch = ST3M_VC_LEVEL_KD_PITCH;
    c->level_max_correction = ST3M_VC_LEVEL_MAX_CORRECTION;
    c->ahrs_kp = ST3M_FW_DEFAULT_AHRS_KP;
    c->ahrs_ki = ST3M_FW_DEFAULT_AHRS_KI;
    c->policy_fallback = 0u;
    c->descent_rate_m_s = ST3M_VC_DESCENT_RATE_M_S;
    c->vz_kp = ST3M_VC_VZ_KP;
    c->vz_ki = ST3M_VC_VZ_KI;
    c->onboard_damp_h_s = 1.5f; /* st3m.control.target_damping.DEFAULT_DAMPING */
    c->onboard_damp_v_s = 1.5f;
    c->onboard_damp_max_m = 2.0f;
    c->onboard_link_timeout_us = ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US;
    c->onboard_recovery_max_gap_us = ST3M_FW_DEFAULT_ONBOARD_RECOVERY_MAX_GAP_US;
    c->onboard_controller = ST3M_FW_DEFAULT_ONBOARD_CONTROLLER;
}

/* The config's fields in declaration order: names from the field identifiers, offsets and sizes
 * from the compiler; the host mirror (st3m.firmware.core.FwConfig) is checked against it. */
#define ST3M_FW_FIELD_(f) {#f, offsetof(st3m_fw_config_t, f), sizeof(((st3m_fw_config_t *)0)->f)}
static const struct {
    const char *name;
    size_t offset;
    size_t size;
} st3m_fw_config_fields_[] = {
    ST3M_FW_FIELD_(esc_min_us),
    ST3M_FW_FIELD_(esc_max_us),
    ST3M_FW_FIELD_(esc_protocol),
    ST3M_FW_FIELD_(servo_center_us),
    ST3M_FW_FIELD_(servo_us_per_rad),
    ST3M_FW_FIELD_(servo_min_us),
    ST3M_FW_FIELD_(servo_max_us),
    ST3M_FW_FIELD_(tilt_min_rad),
    ST3M_FW_FIELD_(tilt_max_rad),
    ST3M_FW_FIELD_(hover_tilt_rad),
    ST3M_FW_FIELD_(hover_throttle),
    ST3M_FW_FIELD_(descent_throttle),
    ST3M_FW_FIELD_(arm_max_throttle),
    ST3M_FW_FIELD_(arm_requires_imu),
    ST3M_FW_FIELD_(link_timeout_us),
    ST3M_FW_FIELD_(hold_us),
    ST3M_FW_FIELD_(descend_max_us),
    ST3M_FW_FIELD_(recovery_us),
    ST3M_FW_FIELD_(recovery_max_gap_us),
    ST3M_FW_FIELD_(imu_timeout_us),
    ST3M_FW_FIELD_(telemetry_period_us),
    ST3M_FW_FIELD_(status_period_us),
    ST3M_FW_FIELD_(td_impact_m_s2),
    ST3M_FW_FIELD_(td_accel_tol_m_s2),
    ST3M_FW_FIELD_(td_gyro_max_rad_s),
    ST3M_FW_FIELD_(td_still_us),
    ST3M_FW_FIELD_(td_lpf_tau_s),
    ST3M_FW_FIELD_(level_kp_roll),
    ST3M_FW_FIELD_(level_kd_roll),
    ST3M_FW_FIELD_(level_kp_pitch),
    ST3M_FW_FIELD_(level_kd_pitch),
    ST3M_FW_FIELD_(level_max_correction),
    ST3M_FW_FIELD_(ahrs_kp),
    ST3M_FW_FIELD_(ahrs_ki),
    ST3M_FW_FIELD_(policy_fallback),
    ST3M_FW_FIELD_(descent_rate_m_s),
    ST3M_FW_FIELD_(vz_kp),
    ST3M_FW_FIELD_(vz_ki),
    ST3M_FW_FIELD_(onboard_damp_h_s),
    ST3M_FW_FIELD_(onboard_damp_v_s),
    ST3M_FW_FIELD_(onboard_damp_max_m),
    ST3M_FW_FIELD_(onboard_link_timeout_us),
    ST3M_FW_FIELD_(onboard_recovery_max_gap_us),
    ST3M_FW_FIELD_(onboard_controller),
};
#undef ST3M_FW_FIELD_

bool st3m_fw_config_field(size_t i, const char **name, size_t *offset, size_t *size)
{
    if (i >= sizeof st3m_fw_config_fields_ / sizeof st3m_fw_config_fields_[0]) return false;
    *name = st3m_fw_config_fields_[i].name;
    *offset = st3m_fw_config_fields_[i].offset;
    *size = st3m_fw_config_fields_[i].size;
    return true;
}

int st3m_fw_config_check(const st3m_fw_config_t *c)
{
    int k;
    if (!(st3m_fw_finite_(c->esc_min_us) && c->esc_min_us >= 500.0f && c->esc_min_us < c->esc_max_us)) return ST3M_FW_CONFIG_BAD(esc_min_us);
    if (!(st3m_fw_finite_(c->esc_max_us) && c->esc_max_us <= ST3M_FW_ESC_MAX_PULSE_US)) return ST3M_FW_CONFIG_BAD(esc_max_us);
    if (c->esc_protocol > (uint32_t)ST3M_ESC_ONESHOT125) return ST3M_FW_CONFIG_BAD(esc_protocol);
    for (k = 0; k < 2; ++k) {
        if (!(st3m_fw_finite_(c->servo_min_us[k]) && c->servo_min_us[k] >= 500.0f &&
              c->servo_min_us[k] < c->servo_max_us[k])) return ST3M_FW_CONFIG_BAD(servo_min_us);
        if (!(st3m_fw_finite_(c->servo_max_us[k]) && c->servo_max_us[k] <= 2500.0f)) return ST3M_FW_CONFIG_BAD(servo_max_us);
        if (!(st3m_fw_finite_(c->servo_center_us[k]) && c->servo_center_us[k] >= c->servo_min_us[k] &&
              c->servo_center_us[k] <= c->servo_max_us[k])) return ST3M_FW_CONFIG_BAD(servo_center_us);
        if (!(st3m_fw_finite_(c->servo_us_per_rad[k]) && c->servo_us_per_rad[k] != 0.0f)) return ST3M_FW_CONFIG_BAD(servo_us_per_rad);
    }
    if (!(st3m_fw_finite_(c->tilt_min_rad) && c->tilt_min_rad < c->tilt_max_rad && c->tilt_min_rad >= -3.5f)) return ST3M_FW_CONFIG_BAD(tilt_min_rad);
    if (!(st3m_fw_finite_(c->tilt_max_rad) && c->tilt_max_rad <= 3.5f)) return ST3M_FW_CONFIG_BAD(tilt_max_rad);
    if (!(st3m_fw_finite_(c->hover_tilt_rad) && c->hover_tilt_rad >= c->tilt_min_rad &&
          c->hover_tilt_rad <= c->tilt_max_rad)) return ST3M_FW_CONFIG_BAD(hover_tilt_rad);
    if (!(st3m_fw_finite_(c->hover_throttle) && c->hover_throttle > 0.0f && c->hover_throttle < 1.0f)) return ST3M_FW_CONFIG_BAD(hover_throttle);
    if (!(st3m_fw_finite_(c->descent_throttle) && c->descent_throttle >= 0.0f && c->descent_throttle < 1.0f)) return ST3M_FW_CONFIG_BAD(descent_throttle);
    if (!(st3m_fw_finite_(c->arm_max_throttle) && c->arm_max_throttle >= 0.0f && c->arm_max_throttle < 1.0f)) return ST3M_FW_CONFIG_BAD(arm_max_throttle);
    if (c->arm_requires_imu > 1u) return ST3M_FW_CONFIG_BAD(arm_requires_imu);
    if (c->link_timeout_us == 0u) return ST3M_FW_CONFIG_BAD(link_timeout_us);
    if (c->hold_us == 0u) return ST3M_FW_CONFIG_BAD(hold_us);
    if (c->descend_max_us == 0u) return ST3M_FW_CONFIG_BAD(descend_max_us);
    if (c->recovery_us == 0u) return ST3M_FW_CONFIG_BAD(recovery_us);
    if (c->recovery_max_gap_us == 0u || c->recovery_max_gap_us > c->link_timeout_us) return ST3M_FW_CONFIG_BAD(recovery_max_gap_us);
    if (c->imu_timeout_us == 0u) return ST3M_FW_CONFIG_BAD(imu_timeout_us);
    if (c->telemetry_period_us == 0u) return ST3M_FW_CONFIG_BAD(telemetry_period_us);
    if (c->status_period_us == 0u) return ST3M_FW_CONFIG_BAD(status_period_us);
    if (!(st3m_fw_finite_(c->td_impact_m_s2) && c->td_impact_m_s2 >= 0.0f)) return ST3M_FW_CONFIG_BAD(td_impact_m_s2);
    if (!(st3m_fw_finite_(c->td_accel_tol_m_s2) && c->td_accel_tol_m_s2 > 0.0f)) return ST3M_FW_CONFIG_BAD(td_accel_tol_m_s2);
    if (!(st3m_fw_finite_(c->td_gyro_max_rad_s) && c->td_gyro_max_rad_s > 0.0f)) return ST3M_FW_CONFIG_BAD(td_gyro_max_rad_s);
    /* td_still_us: any value */
    if (!(st3m_fw_finite_(c->td_lpf_tau_s) && c->td_lpf_tau_s >= 0.0f && c->td_lpf_tau_s <= 10.0f)) return ST3M_FW_CONFIG_BAD(td_lpf_tau_s);
    if (!(st3m_fw_finite_(c->level_kp_roll) && c->level_kp_roll >= 0.0f)) return ST3M_FW_CONFIG_BAD(level_kp_roll);
    if (!(st3m_fw_finite_(c->level_kd_roll) && c->level_kd_roll >= 0.0f)) return ST3M_FW_CONFIG_BAD(level_kd_roll);
    if (!(st3m_fw_finite_(c->level_kp_pitch) && c->level_kp_pitch >= 0.0f)) return ST3M_FW_CONFIG_BAD(level_kp_pitch);
    if (!(st3m_fw_finite_(c->level_kd_pitch) && c->level_kd_pitch >= 0.0f)) return ST3M_FW_CONFIG_BAD(level_kd_pitch);
    if (!(st3m_fw_finite_(c->level_max_correction) && c->level_max_correction >= 0.0f &&
          c->level_max_correction <= 0.5f)) return ST3M_FW_CONFIG_BAD(level_max_correction);
    if (!(st3m_fw_finite_(c->ahrs_kp) && c->ahrs_kp >= 0.0f)) return ST3M_FW_CONFIG_BAD(ahrs_kp);
    if (!(st3m_fw_finite_(c->ahrs_ki) && c->ahrs_ki >= 0.0f)) return ST3M_FW_CONFIG_BAD(ahrs_ki);
    if (c->policy_fallback > 1u) return ST3M_FW_CONFIG_BAD(policy_fallback);
    if (!(st3m_fw_finite_(c->descent_rate_m_s) && c->descent_rate_m_s > 0.0f && c->descent_rate_m_s <= 5.0f)) return ST3M_FW_CONFIG_BAD(descent_rate_m_s);
    if (!(st3m_fw_finite_(c->vz_kp) && c->vz_kp >= 0.0f && c->vz_kp <= 1.0f)) return ST3M_FW_CONFIG_BAD(vz_kp);
    if (!(st3m_fw_finite_(c->vz_ki) && c->vz_ki >= 0.0f && c->vz_ki <= 1.0f)) return ST3M_FW_CONFIG_BAD(vz_ki);
    if (!(st3m_fw_finite_(c->onboard_damp_h_s) && c->onboard_damp_h_s >= 0.0f && c->onboard_damp_h_s <= 10.0f)) return ST3M_FW_CONFIG_BAD(onboard_damp_h_s);
    if (!(st3m_fw_finite_(c->onboard_damp_v_s) && c->onboard_damp_v_s >= 0.0f && c->onboard_damp_v_s <= 10.0f)) return ST3M_FW_CONFIG_BAD(onboard_damp_v_s);
    if (!(st3m_fw_finite_(c->onboard_damp_max_m) && c->onboard_damp_max_m >= 0.0f && c->onboard_damp_max_m <= 20.0f)) return ST3M_FW_CONFIG_BAD(onboard_damp_max_m);
    if (c->onboard_link_timeout_us == 0u || c->onboard_link_timeout_us > 5000000u) return ST3M_FW_CONFIG_BAD(onboard_link_timeout_us);
    if (c->onboard_recovery_max_gap_us == 0u || c->onboard_recovery_max_gap_us > c->onboard_link_timeout_us) return ST3M_FW_CONFIG_BAD(onboard_recovery_max_gap_us);
    switch (c->onboard_controller) { /* only the controllers this build carries */
    case ST3M_FW_ONBOARD_ST3M:
    case ST3M_FW_ONBOARD_PID:
        break;
    case ST3M_FW_ONBOARD_TRACK: /* the track policy: ST3M_WITH_TRACK_POLICY */
        if (!st3m_onboard_track_builtin()) return ST3M_FW_CONFIG_BAD(onboard_controller);
        break;
    default:
        return ST3M_FW_CONFIG_BAD(onboard_controller);
    }
    return 0;
}

bool st3m_fw_init(st3m_fw_t *fw, const st3m_fw_config_t *cfg, uint32_t now_us)
{
    st3m_failsafe_config_t fsc;
    st3m_land_config_t tdc;
    bool ok = true;
    int k;

    memset(fw, 0, sizeof *fw);
    if (cfg != NULL && st3m_fw_config_check(cfg) == 0) {
        fw->cfg = *cfg;
    } else {
        st3m_fw_default_config(&fw->cfg);
        ok = (cfg == NULL);
    }
    st3m_parser_init(&fw->parser);

    fsc.link_timeout_us = fw->cfg.link_timeout_us;
    fsc.hold_us = fw->cfg.hold_us;
    fsc.descend_max_us = fw->cfg.descend_max_us;
    fsc.recovery_us = fw->cfg.recovery_us;
    fsc.recovery_max_gap_us = fw->cfg.recovery_max_gap_us;
    st3m_failsafe_init(&fw->fs, &fsc, now_us);

    st3m_land_default_config(&tdc); /* the one land detector; the window's defaults, the rest configured */
    tdc.impact_m_s2 = fw->cfg.td_impact_m_s2;
    tdc.accel_tol_m_s2 = fw->cfg.td_accel_tol_m_s2;
    tdc.gyro_max_rad_s = fw->cfg.td_gyro_max_rad_s;
    tdc.still_us = fw->cfg.td_still_us;
    tdc.lpf_tau_s = fw->cfg.td_lpf_tau_s;
    tdc.probe_us = ST3M_FW_TD_PROBE_US;
    tdc.still_noimpact_us = 0u; /* the failsafe descends at 1 m/s: its touchdown always registers */
    tdc.probe_on_impact = 0u;   /* and probes after the stillness (it commands level thrust itself) */
    (void)st3m_land_init(&fw->td, &tdc);

    st3m_ahrs_init(&fw->ahrs, fw->cfg.ahrs_kp, fw->cfg.ahrs_ki);
    {
        st3m_vz_config_t vzc;
        vzc.cal_tau_s = ST3M_FW_VZ_CAL_TAU_S;
        vzc.cal_min_s = ST3M_FW_VZ_CAL_MIN_S;
        vzc.v_max_m_s = ST3M_FW_VZ_V_MAX_M_S;
        vzc.gap_max_s = ST3M_FW_VZ_GAP_MAX_S;
        vzc.leak_tau_s = 0.0f;
        st3m_vz_init(&fw->vz, &vzc);
        st3m_vzc_init(&fw->vzc, fw->cfg.vz_kp, fw->cfg.vz_ki, fw->cfg.hover_throttle,
                      ST3M_FW_VZ_U_MIN_FRAC * fw->cfg.hover_throttle,
                      st3m_clampf(ST3M_FW_VZ_U_MAX_FRAC * fw->cfg.hover_throttle, 0.0f, 1.0f));
    }

    fw->esc.min_us = fw->cfg.esc_min_us;
    fw->esc.max_us = fw->cfg.esc_max_us;
    fw->esc.protocol = (uint8_t)fw->cfg.esc_protocol;
    for (k = 0; k < 2; ++k) {
        fw->servo[k].center_us = fw->cfg.servo_center_us[k];
        fw->servo[k].us_per_rad = fw->cfg.servo_us_per_rad[k];
        fw->servo[k].min_us = fw->cfg.servo_min_us[k];
        fw->servo[k].max_us = fw->cfg.servo_max_us[k];
        fw->servo[k].tilt_min = fw->cfg.tilt_min_rad;
        fw->servo[k].tilt_max = fw->cfg.tilt_max_rad;
        fw->cmd.tilt[k] = fw->cfg.hover_tilt_rad;
    }
    fw->gains.kp_roll = fw->cfg.level_kp_roll;
    fw->gains.kd_roll = fw->cfg.level_kd_roll;
    fw->gains.kp_pitch = fw->cfg.level_kp_pitch;
    fw->gains.kd_pitch = fw->cfg.level_kd_pitch;
    fw->gains.max_correction = fw->cfg.level_max_correction;

    fw->flags = ST3M_TLM_FLAG_IMU_FAULT;
    fw->prev_state = ST3M_STATE_DISARMED;
    fw->last_telem_us = now_us - fw->cfg.telemetry_period_us;
    fw->last_status_us = now_us - fw->cfg.status_period_us;
    for (k = 0; k < 3; ++k) {
        fw->last_applied[k] = 0.0f;
    }
    fw->last_applied[3] = fw->last_applied[4] = fw->cfg.hover_tilt_rad;
    st3m_auth_init(&fw->auth, 1u);
    st3m_parser_init(&fw->usb_parser);
    st3m_onboard_init(&fw->onboard);
    st3m_onboard_track_init(&fw->track);
    st3m_altsens_init(&fw->altsens);
    st3m_pid_default_config(&fw->pid_cfg);
    st3m_pid_reset(&fw->pid);
#if defined(ST3M_WITH_POLICY)
    fw->policy_fn = st3m_fw_policy_adapter_;
#if defined(ST3M_POLICY_OBS_DIM) && ST3M_POLICY_OBS_DIM == ST3M_OBS_DIM
    fw->obs_fn = st3m_obs_fw_fn;
#endif
#endif
    return ok;
}

bool st3m_fw_command_valid(const st3m_fw_config_t *cfg, const st3m_command_t *c)
{
    int k;
    for (k = 0; k < 3; ++k) {
        float t = c->throttle[k];
        if (!st3m_fw_finite_(t) || t < 0.0f || t > 1.0f) {
            return false;
        }
    }
    for (k = 0; k < 2; ++k) {
        float mu = c->tilt[k];
        if (!st3m_fw_finite_(mu) || mu < cfg->tilt_min_rad || mu > cfg->tilt_max_rad) {
            return false;
        }
    }
    return true;
}

static bool st3m_fw_imu_ok_(const st3m_fw_t *fw, uint32_t now_us)
{
    return fw->have_imu && fw->ahrs.initialised &&
           (uint32_t)(now_us - fw->imu_us) <= fw->cfg.imu_timeout_us;
}

/* TELEMETRY flags bits 2..4: the reason of the last refused ARM (0: none since one was accepted). */
static void st3m_fw_set_refusal_(st3m_fw_t *fw, uint8_t why)
{
    fw->flags = (uint8_t)((fw->flags & ~ST3M_TLM_ARM_REFUSAL_MASK) |
                          ((uint32_t)why << ST3M_TLM_ARM_REFUSAL_SHIFT & ST3M_TLM_ARM_REFUSAL_MASK));
}

/* The failsafe's link limits of the mode flown: ground (COMMANDs) or on board (NAV_UPLINKs). */
static void st3m_fw_link_limits_(st3m_fw_t *fw)
{
    const bool ob = fw->onboard.active;
    fw->fs.cfg.link_timeout_us = ob ? fw->cfg.onboard_link_timeout_us : fw->cfg.link_timeout_us;
    fw->fs.cfg.recovery_max_gap_us = ob ? fw->cfg.onboard_recovery_max_gap_us : fw->cfg.recovery_max_gap_us;
}

static void st3m_fw_handle_(st3m_fw_t *fw, const st3m_msg_t *msg, uint32_t now_us)
{
    int k;
    st3m_fw_link_limits_(fw);
    if (msg->type == ST3M_MSG_COMMAND) {
        if (st3m_fw_command_valid(&fw->cfg, &msg->u.command)) {
            fw->cmd = msg->u.command;
            fw->last_cmd_seq = msg->seq;
            fw->flags = (uint8_t)(fw->flags & ~ST3M_TLM_FLAG_CMD_REJECTED);
            fw->counters.commands_ok++;
            fw->onboard.active = false; /* COMMANDs fly: ground mode */
            st3m_fw_link_limits_(fw);
            st3m_failsafe_on_valid_command(&fw->fs, now_us);
        } else {
            fw->flags = (uint8_t)(fw->flags | ST3M_TLM_FLAG_CMD_REJECTED);
            fw->counters.rejected_commands++;
            st3m_failsafe_on_rejected_command(&fw->fs);
#if defined(ST3M_FUZZ_BREAK_HOLD) /* test-only (fuzz/README.md): a rejected COMMAND keeps the link up */
            if (fw->fs.state == ST3M_STATE_ARMED) fw->fs.last_cmd_us = now_us;
#endif
#if defined(ST3M_FUZZ_BREAK_DESCEND) /* test-only: a rejected COMMAND restarts the hold */
            if (fw->fs.state == ST3M_STATE_FAILSAFE_HOLD) fw->fs.state_since_us = now_us;
#endif
        }
    } else if (msg->type == ST3M_MSG_NAV_UPLINK) {
        /* on-board mode: refused like a bad COMMAND when this build cannot fly it */
        if (st3m_fw_onboard_available(fw) && st3m_onboard_uplink(&fw->onboard, &msg->u.nav_uplink)) {
            if (!fw->onboard.active) {
                fw->onboard.active = true;
                fw->onboard.policy_ran = false;
                st3m_fw_link_limits_(fw);
            }
            fw->last_cmd_seq = msg->seq; /* TELEMETRY acknowledges the uplink as it does a COMMAND */
            fw->flags = (uint8_t)(fw->flags & ~ST3M_TLM_FLAG_CMD_REJECTED);
            if (fw->onboard.up_new) {
                /* only a new position sample keeps the link alive: a repeat of the last one
                 * (the ground has no fresh sample) must not hide a stale estimate (SPEC section 10) */
                st3m_failsafe_on_valid_command(&fw->fs, now_us);
            }
        } else {
            if (!st3m_fw_onboard_available(fw)) {
                fw->onboard.uplinks_rejected++;
            }
            fw->flags = (uint8_t)(fw->flags | ST3M_TLM_FLAG_CMD_REJECTED);
            fw->counters.rejected_commands++;
            st3m_failsafe_on_rejected_command(&fw->fs);
        }
    } else if (msg->type == ST3M_MSG_ARM) {
        bool may_arm = true;
        uint8_t why = ST3M_ARM_REFUSED_NONE;
        if (msg->u.arm.arm > 1u) {
            fw->flags = (uint8_t)(fw->flags | ST3M_TLM_FLAG_CMD_REJECTED);
#if !defined(ST3M_FUZZ_BREAK_COUNTERS) /* test-only: a bad ARM payload goes uncounted */
            fw->counters.rejected_commands++;
#endif
            st3m_fw_set_refusal_(fw, ST3M_ARM_REFUSED_BAD_VALUE);
            return;
        }
        for (k = 0; k < 3; ++k) {
            if (!(fw->cmd.throttle[k] <= fw->cfg.arm_max_throttle)) {
                may_arm = false;
                why = ST3M_ARM_REFUSED_THROTTLE_NOT_IDLE;
            }
        }
#if defined(ST3M_FUZZ_BREAK_ARMING) /* test-only: arms whatever the throttle */
        may_arm = true;
#endif
        if (fw->cfg.arm_requires_imu && !st3m_fw_imu_ok_(fw, now_us)) {
            may_arm = false;
            why = ST3M_ARM_REFUSED_IMU_FAULT;
        }
        if (!st3m_failsafe_link_fresh(&fw->fs, now_us)) {
            why = ST3M_ARM_REFUSED_LINK_STALE;
        }
        if (fw->fs.state == ST3M_STATE_FAILSAFE_HOLD || fw->fs.state == ST3M_STATE_FAILSAFE_DESCEND) {
            why = ST3M_ARM_REFUSED_IN_FAILSAFE;
        }
        if (!st3m_failsafe_on_arm(&fw->fs, msg->u.arm.arm != 0u, may_arm, now_us)) {
            fw->counters.arms_refused++;
            st3m_fw_set_refusal_(fw, why == ST3M_ARM_REFUSED_NONE ? ST3M_ARM_REFUSED_LINK_STALE : why);
        } else {
            st3m_fw_set_refusal_(fw, ST3M_ARM_REFUSED_NONE);
        }
    }
    /* TELEMETRY / STATUS travel the other way: a vehicle ignores them. */
}

void st3m_fw_auth_begin(st3m_fw_t *fw, uint32_t session, const uint8_t *key)
{
    st3m_auth_init(&fw->auth, session);
    if (key != NULL) {
        st3m_auth_set_key(&fw->auth, key);
    }
}

static void st3m_fw_count_verdict_(st3m_fw_t *fw, st3m_auth_verdict_t v)
{
    switch (v) {
    case ST3M_AUTH_REJECT_UNAUTHENTICATED:
        fw->counters.auth_unauthenticated++;
        break;
    case ST3M_AUTH_REJECT_NO_KEY:
        fw->counters.auth_no_key++;
        break;
    case ST3M_AUTH_REJECT_BAD_TAG:
        fw->counters.auth_bad_tag++;
        break;
    case ST3M_AUTH_REJECT_SESSION:
        fw->counters.auth_session++;
        break;
    case ST3M_AUTH_REJECT_REPLAY:
        fw->counters.auth_replay++;
        break;
    default:
        break;
    }
}

/* KEY_SET / KEY_CLEAR: USB only, unauthenticated, while DISARMED; answered with KEY_INFO on USB. */
static void st3m_fw_key_msg_(st3m_fw_t *fw, int port, const st3m_msg_t *msg)
{
    st3m_msg_t info;
    if (port != ST3M_FW_PORT_USB || msg->flags != 0u || fw->fs.state != ST3M_STATE_DISARMED) {
        fw->counters.key_refused++;
        return;
    }
    if (msg->type == ST3M_MSG_KEY_SET) {
        st3m_auth_set_key(&fw->auth, msg->u.key_set.key);
        memcpy(fw->key_pending, msg->u.key_set.key, sizeof fw->key_pending);
    } else {
        st3m_auth_clear_key(&fw->auth);
        memset(fw->key_pending, 0, sizeof fw->key_pending);
    }
    fw->key_dirty = 1u;
    fw->counters.keys_changed++;
    memset(&info, 0, sizeof info);
    info.type = ST3M_MSG_KEY_INFO;
    memcpy(info.u.key_info.key_id, fw->auth.key_id, 4u);
    info.u.key_info.key_set = fw->auth.key_set;
    (void)st3m_fw_queue_usb(fw, &info);
}

bool st3m_fw_queue_usb(st3m_fw_t *fw, const st3m_msg_t *msg)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    st3m_msg_t m = *msg;
    size_t n;
    m.seq = fw->tx_seq++;
    n = st3m_encode(&m, frame, sizeof frame);
    if (n == 0u || n > sizeof fw->usb_tx - fw->usb_tx_len) {
        fw->counters.tx_dropped++;
        return false;
    }
    memcpy(fw->usb_tx + fw->usb_tx_len, frame, n);
    fw->usb_tx_len += n;
    return true;
}

/* One parsed frame from a port: the authentication rule, then the handler. */
static void st3m_fw_receive_(st3m_fw_t *fw, int port, const st3m_msg_t *msg, uint32_t now_us)
{
    const st3m_parser_t *p = port == ST3M_FW_PORT_USB ? &fw->usb_parser : &fw->parser;
    if (msg->type == ST3M_MSG_KEY_SET || msg->type == ST3M_MSG_KEY_CLEAR) {
        st3m_fw_key_msg_(fw, port, msg);
    } else if (msg->type == ST3M_MSG_COMMAND || msg->type == ST3M_MSG_ARM || msg->type == ST3M_MSG_NAV_UPLINK) {
        size_t len;
        const uint8_t *body = st3m_parser_body(p, &len);
        const st3m_auth_verdict_t v =
            st3m_auth_check(&fw->auth, body, len, (msg->flags & ST3M_FLAG_AUTH_TAG) != 0u);
        if (v != ST3M_AUTH_ACCEPT) {
            st3m_fw_count_verdict_(fw, v);
            return; /* never applied: no output, flag or link-loss timer changes */
        }
        st3m_fw_handle_(fw, msg, now_us);
    } else if (msg->type >= 0x10u && msg->type <= 0x1Fu && fw->setup != NULL) {
        st3m_setup_on_msg(fw->setup, fw, port, msg, now_us); /* setup: USB only, DISARMED only */
    }
    /* TELEMETRY / STATUS / KEY_INFO travel the other way: a vehicle ignores them. */
}

void st3m_fw_rx_port(st3m_fw_t *fw, int port, const uint8_t *data, size_t len, uint32_t now_us)
{
    st3m_parser_t *p = port == ST3M_FW_PORT_USB ? &fw->usb_parser : &fw->parser;
    const int which = port == ST3M_FW_PORT_USB ? ST3M_FW_PORT_USB : ST3M_FW_PORT_RADIO;
    size_t i;
    for (i = 0; i < len; ++i) {
        st3m_msg_t msg;
        if (st3m_parser_feed(p, data[i], &msg) == ST3M_PARSE_MESSAGE) {
            st3m_fw_receive_(fw, which, &msg, now_us);
        }
    }
}

void st3m_fw_rx_byte(st3m_fw_t *fw, uint8_t byte, uint32_t now_us)
{
    st3m_fw_rx_port(fw, ST3M_FW_PORT_RADIO, &byte, 1u, now_us);
}

void st3m_fw_rx(st3m_fw_t *fw, const uint8_t *data, size_t len, uint32_t now_us)
{
    st3m_fw_rx_port(fw, ST3M_FW_PORT_RADIO, data, len, now_us);
}

size_t st3m_fw_tx_port(st3m_fw_t *fw, int port, uint8_t *buf, size_t cap)
{
    size_t n;
    if (port != ST3M_FW_PORT_USB) {
        return st3m_fw_tx(fw, buf, cap);
    }
    n = fw->usb_tx_len < cap ? fw->usb_tx_len : cap;
    memcpy(buf, fw->usb_tx, n);
    memmove(fw->usb_tx, fw->usb_tx + n, fw->usb_tx_len - n);
    fw->usb_tx_len -= n;
    return n;
}

bool st3m_fw_take_key_image(st3m_fw_t *fw, uint8_t *image)
{
    if (!fw->key_dirty) {
        return false;
    }
    st3m_keystore_pack(fw->auth.key_set ? fw->key_pending : NULL, image);
    memset(fw->key_pending, 0, sizeof fw->key_pending);
    fw->key_dirty = 0u;
    return true;
}

bool st3m_fw_key_info(const st3m_fw_t *fw, uint8_t key_id[4], uint32_t *session)
{
    memcpy(key_id, fw->auth.key_id, 4u);
    *session = fw->auth.session;
    return fw->auth.key_set != 0u;
}

void st3m_fw_imu_sample(st3m_fw_t *fw, const float accel[3], const float gyro[3], uint32_t now_us)
{
    float dt;
    int k;
    for (k = 0; k < 3; ++k) {
        if (!st3m_fw_finite_(accel[k]) || !st3m_fw_finite_(gyro[k]) ||
            fabsf(accel[k]) > ST3M_FW_IMU_ACCEL_MAX_M_S2 || fabsf(gyro[k]) > ST3M_FW_IMU_GYRO_MAX_RAD_S) {
            fw->counters.imu_rejected++;
            return;
        }
    }
    dt = fw->have_imu ? (float)(uint32_t)(now_us - fw->imu_us) * 1e-6f : 0.0f;
    (void)st3m_ahrs_update(&fw->ahrs, accel, gyro, dt);
    (void)st3m_land_feed(&fw->td, accel, gyro, now_us);
    if (!fw->have_imu) {
        st3m_vz_invalidate(&fw->vz); /* first sample, or after an IMU fault: the integral is lost */
    }
    st3m_vz_update(&fw->vz, fw->ahrs.q, accel, dt,
                   fw->fs.state == ST3M_STATE_DISARMED && fw->ahrs.still_s >= ST3M_AHRS_STILL_S);
    for (k = 0; k < 3; ++k) {
        fw->accel[k] = accel[k];
        fw->gyro[k] = gyro[k];
    }
    fw->imu_us = now_us;
    fw->have_imu = true;
    st3m_onboard_imu(&fw->onboard, accel, gyro, now_us);
    if (fw->fs.state == ST3M_STATE_DISARMED && fw->ahrs.still_s >= ST3M_AHRS_STILL_S) {
        (void)st3m_onboard_rest(&fw->onboard, -ST3M_VC_GEAR_HEIGHT_M, now_us); /* on its gear */
    }
}

void st3m_fw_alt_present(st3m_fw_t *fw, bool baro, bool range)
{
    st3m_altsens_present(&fw->altsens, baro, range);
}

void st3m_fw_baro_sample(st3m_fw_t *fw, float alt_m, bool valid, uint32_t now_us)
{
    st3m_altsens_baro(&fw->altsens, &fw->onboard.nav, alt_m, valid, now_us);
}

void st3m_fw_range_sample(st3m_fw_t *fw, float range_m, bool valid, uint32_t now_us)
{
    st3m_altsens_range(&fw->altsens, &fw->onboard.nav, range_m, valid, now_us);
}

void st3m_fw_set_health(st3m_fw_t *fw, uint32_t loop_overruns, uint16_t battery_mv)
{
    fw->counters.loop_overruns = loop_overruns;
    fw->battery_mv = battery_mv;
}

static bool st3m_fw_due_(uint32_t now_us, uint32_t *last_us, uint32_t period_us)
{
    uint32_t elapsed = (uint32_t)(now_us - *last_us);
    if (elapsed < period_us) {
        return false;
    }
    /* keep the phase while on time; resynchronise after a stall or clock step */
    *last_us = (elapsed < 2u * period_us) ? *last_us + period_us : now_us;
    return true;
}

/* Queue msg on the link; signed with the key (session S, the next counter) when one is set. */
static void st3m_fw_queue_(st3m_fw_t *fw, const st3m_msg_t *msg)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n;
    if (fw->auth.key_set) {
        st3m_msg_t m = *msg;
        m.auth.session = fw->auth.session;
        m.auth.counter = st3m_auth_next_tx(&fw->auth);
        n = st3m_encode_signed(&m, &fw->auth.key, frame, sizeof frame);
    } else {
        n = st3m_encode(msg, frame, sizeof frame);
    }
    size_t i;
#if defined(ST3M_FUZZ_BREAK_TELEMETRY) /* test-only: a frame that does not fit is cut, not dropped */
    if (n > ST3M_FW_TX_BUFFER - fw->tx_len) n = ST3M_FW_TX_BUFFER - fw->tx_len;
#endif
    if (n == 0u || n > ST3M_FW_TX_BUFFER - fw->tx_len) {
        fw->counters.tx_dropped++;
        return;
    }
    for (i = 0; i < n; ++i) {
        fw->tx[(fw->tx_head + fw->tx_len + i) % ST3M_FW_TX_BUFFER] = frame[i];
    }
    fw->tx_len += n;
}

static void st3m_fw_send_telemetry_(st3m_fw_t *fw, uint32_t now_us)
{
    st3m_msg_t m;
    int k;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_TELEMETRY;
    m.seq = fw->tx_seq++;
    m.u.telemetry.time_us = now_us;
    for (k = 0; k < 3; ++k) {
        m.u.telemetry.accel[k] = fw->accel[k];
        m.u.telemetry.gyro[k] = fw->gyro[k];
    }
    for (k = 0; k < 4; ++k) {
        m.u.telemetry.quat[k] = fw->ahrs.q[k];
    }
    m.u.telemetry.last_cmd_seq = fw->last_cmd_seq;
    m.u.telemetry.state = (uint8_t)fw->fs.state;
    m.u.telemetry.flags = fw->flags;
    st3m_fw_queue_(fw, &m);
    fw->counters.telemetry_sent++;
}

static void st3m_fw_send_status_(st3m_fw_t *fw, uint32_t now_us)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_STATUS;
    m.seq = fw->tx_seq++;
    m.u.status.time_us = now_us;
    m.u.status.frames_ok = fw->parser.counters.frames_ok;
    m.u.status.crc_errors = fw->parser.counters.crc_errors;
    m.u.status.framing_errors = st3m_parser_framing_errors(&fw->parser);
    /* refused ARMs are refused frames too (SPEC: COMMAND/ARM frames the firmware refused) */
    m.u.status.rejected_commands = fw->counters.rejected_commands + fw->counters.arms_refused;
    m.u.status.loop_overruns =
        (uint16_t)(fw->counters.loop_overruns > 0xFFFFu ? 0xFFFFu : fw->counters.loop_overruns);
    m.u.status.battery_mv = fw->battery_mv;
    m.u.status.auth_rejected = fw->counters.auth_unauthenticated + fw->counters.auth_no_key +
                               fw->counters.auth_bad_tag + fw->counters.auth_session +
                               fw->counters.auth_replay + fw->counters.key_refused +
                               (fw->setup != NULL ? fw->setup->counters.refused_port : 0u);
    st3m_fw_queue_(fw, &m);
    fw->counters.status_sent++;
}

/* The failsafe's base throttle: the vertical-speed loop towards v_set (m/s,
 * NED) when the estimate is valid and the IMU fresh, else `open_loop`. */
static float st3m_fw_vz_throttle_(st3m_fw_t *fw, bool imu_ok, float v_set, float open_loop, uint32_t now_us)
{
    float dt = (float)(uint32_t)(now_us - fw->vz_last_us) * 1e-6f;
    if (!imu_ok || !fw->vz.valid || fw->cfg.vz_kp <= 0.0f) {
        return open_loop;
    }
    return st3m_vzc_step(&fw->vzc, v_set, fw->vz.v_m_s, dt > 0.05f ? 0.05f : dt);
}

/* The ST3M policy once (the policy hooks): the observation of quat (the attitude it sees) and obs_ctx. */
static bool st3m_fw_policy_(st3m_fw_t *fw, uint32_t now_us, const float quat[4], void *obs_ctx, float throttle[3],
                            float tilt[2])
{
#if defined(ST3M_POLICY_OBS_DIM)
    const size_t dim = (size_t)(ST3M_POLICY_OBS_DIM);
#else
    const size_t dim = 0u;
#endif
    return st3m_fw_run_policy_(fw, now_us, quat, fw->obs_fn, fw->policy_fn, obs_ctx, dim, throttle, tilt);
}

/* A policy once: obs_fn's observation (of dim floats; 0: any) -> policy_fn, its output validated. */
static bool st3m_fw_run_policy_(st3m_fw_t *fw, uint32_t now_us, const float quat[4], st3m_obs_fn obs_fn,
                                st3m_policy_fn policy_fn, void *obs_ctx, size_t dim, float throttle[3], float tilt[2])
{
    st3m_fw_obs_input_t in;
    float obs[ST3M_FW_MAX_OBS];
    float act[5];
    st3m_command_t c;
    size_t n;
    int k;

    if (obs_fn == NULL || policy_fn == NULL) {
        return false;
    }
    in.now_us = now_us;
    in.since_link_loss_us = (uint32_t)(now_us - fw->link_lost_us);
    for (k = 0; k < 4; ++k) {
        in.quat[k] = quat[k];
    }
    for (k = 0; k < 3; ++k) {
        in.gyro[k] = fw->gyro[k];
        in.accel[k] = fw->accel[k];
    }
    for (k = 0; k < 5; ++k) {
        in.last_command[k] = fw->last_applied[k];
    }
    in.hover_throttle = fw->cfg.hover_throttle;
    in.hover_tilt_rad = fw->cfg.hover_tilt_rad;
    in.tilt_min_rad = fw->cfg.tilt_min_rad;
    in.tilt_max_rad = fw->cfg.tilt_max_rad;
    n = obs_fn(&in, obs, ST3M_FW_MAX_OBS, obs_ctx);
    if (dim != 0u && n != dim) {
        n = 0u;
    }
    if (n == 0u || n > ST3M_FW_MAX_OBS) {
        fw->counters.policy_rejected++;
        return false;
    }
    for (k = 0; k < 5; ++k) {
        act[k] = NAN;
    }
    policy_fn(obs, act);
    for (k = 0; k < 3; ++k) {
        c.throttle[k] = act[k];
    }
    c.tilt[0] = act[3];
    c.tilt[1] = act[4];
    if (!st3m_fw_command_valid(&fw->cfg, &c)) {
        fw->counters.policy_rejected++;
        return false;
    }
    for (k = 0; k < 3; ++k) {
        throttle[k] = c.throttle[k];
    }
    tilt[0] = c.tilt[0];
    tilt[1] = c.tilt[1];
    return true;
}

bool st3m_fw_onboard_available(const st3m_fw_t *fw)
{
    switch (fw->cfg.onboard_controller) {
    case ST3M_FW_ONBOARD_PID:
        return true;
    case ST3M_FW_ONBOARD_TRACK:
        return fw->track.policy != NULL;
    default:
        return fw->policy_fn != NULL && fw->obs_fn == st3m_obs_fw_fn;
    }
}

bool st3m_fw_set_pid_config(st3m_fw_t *fw, const st3m_pid_config_t *cfg)
{
    if (!st3m_pid_config_valid(cfg)) {
        return false;
    }
    fw->pid_cfg = *cfg;
    return true;
}

/* The track controller's st3m_obs_fn: observation v2 of the state st3m_onboard_track_prepare set. */
static size_t st3m_fw_track_obs_(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx)
{
    if (cap < (size_t)ST3M_OBS_TRACK_DIM) {
        return 0u;
    }
    st3m_onboard_track_observe((const st3m_onboard_track_t *)ctx, in->quat, in->gyro, in->last_command,
                               in->tilt_min_rad, in->tilt_max_rad, obs);
    return (size_t)ST3M_OBS_TRACK_DIM;
}

/* The ST3M policy on board: the damped target in the heading frame (st3m_onboard_observe). */
static bool st3m_fw_onboard_st3m_(st3m_fw_t *fw, uint32_t now_us, float throttle[3], float tilt[2])
{
    st3m_obs_onboard_t oc;
    st3m_onboard_damping_t d;
    float q[4];
    d.gain_h_s = fw->cfg.onboard_damp_h_s;
    d.gain_v_s = fw->cfg.onboard_damp_v_s;
    d.shift_max_m = fw->cfg.onboard_damp_max_m;
    st3m_onboard_observe(&fw->onboard, now_us, &d, q, oc.v_body, oc.delta_p_ned);
    return st3m_fw_policy_(fw, now_us, q, &oc, throttle, tilt);
}

/* The dual-loop PID on the filter's state (st3m_onboard_pid.h), fresh when the mode is entered;
 * its output checked as a COMMAND is (counted in policy_rejected when refused). */
static bool st3m_fw_onboard_pid_(st3m_fw_t *fw, uint32_t now_us, float throttle[3], float tilt[2])
{
    st3m_command_t c;
    float out[5];
    bool landed;
    int k;
    if (!fw->onboard.policy_ran || fw->onboard_restart) {
        st3m_pid_reset(&fw->pid);
    }
    if (!st3m_onboard_pid_step(&fw->pid, &fw->pid_cfg, &fw->onboard, fw->gyro, now_us, out, &landed)) {
        fw->counters.policy_rejected++;
        return false;
    }
    for (k = 0; k < 3; ++k) {
        c.throttle[k] = out[k];
    }
    c.tilt[0] = out[3];
    c.tilt[1] = out[4];
    if (!st3m_fw_command_valid(&fw->cfg, &c)) {
        fw->counters.policy_rejected++;
        return false;
    }
    for (k = 0; k < 3; ++k) {
        throttle[k] = c.throttle[k];
    }
    tilt[0] = c.tilt[0];
    tilt[1] = c.tilt[1];
    return true;
}

bool st3m_fw_onboard_active(const st3m_fw_t *fw) { return fw->onboard.active; }

/* ARMED in on-board mode: the policy at 100 Hz on the filter's state, its output held
 * in between. Before the filter has a position and the policy has run, the idle output
 * (zero throttle: still on the ground); false (the caller levels and holds height, as
 * in FAILSAFE_HOLD) when the policy flew and then cannot (IMU or filter lost). */
static bool st3m_fw_onboard_(st3m_fw_t *fw, uint32_t now_us, bool imu_ok, float throttle[3], float tilt[2])
{
    st3m_onboard_t *ob = &fw->onboard;
    int k;
    if (!imu_ok || !st3m_onboard_ready(ob)) {
        /* the level hold (false) once it flew, or when the vehicle was under thrust in ground mode
         * (uplinks began in the air): the idle output only on the ground before the first run */
        if (ob->policy_ran || fw->last_applied[0] > 0.0f || fw->last_applied[1] > 0.0f ||
            fw->last_applied[2] > 0.0f) {
            fw->onboard_restart = ob->policy_ran;
            return false;
        }
        throttle[0] = throttle[1] = throttle[2] = 0.0f;
        tilt[0] = tilt[1] = fw->cfg.hover_tilt_rad;
        return true;
    }
    if (st3m_onboard_policy_due(ob, now_us)) {
        float q[4];
        float out[5];
        bool ran;
        switch (fw->cfg.onboard_controller) { /* which controller flies (cfg.onboard_controller) */
        case ST3M_FW_ONBOARD_PID:
            ran = st3m_fw_onboard_pid_(fw, now_us, throttle, tilt);
            break;
        case ST3M_FW_ONBOARD_TRACK:
            st3m_onboard_track_prepare(&fw->track, ob, now_us, !ob->policy_ran || fw->onboard_restart, q);
            ran = st3m_fw_run_policy_(fw, now_us, q, st3m_fw_track_obs_, fw->track.policy, &fw->track,
                                      (size_t)ST3M_OBS_TRACK_DIM, throttle, tilt);
            break;
        default:
            ran = st3m_fw_onboard_st3m_(fw, now_us, throttle, tilt);
            break;
        }
        fw->onboard_restart = false;
        if (ran) {
            for (k = 0; k < 3; ++k) {
                out[k] = throttle[k];
            }
            out[3] = tilt[0];
            out[4] = tilt[1];
            st3m_onboard_mark_ran(ob, now_us, out);
            return true;
        }
        if (!ob->policy_ran) {
            throttle[0] = throttle[1] = throttle[2] = 0.0f;
            tilt[0] = tilt[1] = fw->cfg.hover_tilt_rad;
            return true;
        }
        /* a rejected output: hold the last good one (counted in policy_rejected) */
    }
    for (k = 0; k < 3; ++k) {
        throttle[k] = ob->held[k];
    }
    tilt[0] = ob->held[3];
    tilt[1] = ob->held[4];
    return true;
}

uint8_t st3m_fw_update(st3m_fw_t *fw, uint32_t now_us, st3m_fw_outputs_t *out)
{
    float throttle[3];
    float tilt[2];
    float roll, pitch, yaw;
    bool imu_ok = st3m_fw_imu_ok_(fw, now_us);
    uint8_t td = ST3M_LAND_AIRBORNE;
    st3m_state_t s;
    int k;

    if (fw->have_imu && (uint32_t)(now_us - fw->imu_us) > fw->cfg.imu_timeout_us) {
        fw->have_imu = false; /* forgotten, so the u32 clock's wrap never makes a stale sample fresh */
    }
    fw->flags = (uint8_t)(imu_ok ? (fw->flags & ~ST3M_TLM_FLAG_IMU_FAULT) : (fw->flags | ST3M_TLM_FLAG_IMU_FAULT));
    if (fw->fs.state == ST3M_STATE_FAILSAFE_DESCEND) {
        if (imu_ok) {
            td = st3m_land_step(&fw->td, now_us, true); /* no altitude evidence on board: hint true, the probe decides */
        } else {
            st3m_land_rearm(&fw->td); /* no evidence without the IMU: start over when it is back */
        }
    }
#if defined(ST3M_FUZZ_BREAK_TOUCHDOWN) /* test-only: landed as soon as the probe begins */
    td = td == ST3M_LAND_PROBING ? ST3M_LAND_LANDED : td;
#endif
    st3m_fw_link_limits_(fw);
    s = st3m_failsafe_update(&fw->fs, now_us, td == ST3M_LAND_LANDED);
    if (s == ST3M_STATE_FAILSAFE_HOLD && fw->prev_state != ST3M_STATE_FAILSAFE_HOLD) {
        fw->link_lost_us = now_us;
        st3m_vzc_reset(&fw->vzc);
    }
    if (s == ST3M_STATE_FAILSAFE_DESCEND && fw->prev_state != ST3M_STATE_FAILSAFE_DESCEND) {
        st3m_land_rearm(&fw->td); /* only what happens during the descent counts */
        td = ST3M_LAND_AIRBORNE;
    }
    fw->prev_state = s;
    if (s == ST3M_STATE_FAILSAFE_HOLD || s == ST3M_STATE_FAILSAFE_DESCEND) {
        fw->ahrs.kp = fw->cfg.ahrs_kp < ST3M_FW_FAILSAFE_AHRS_KP ? fw->cfg.ahrs_kp : ST3M_FW_FAILSAFE_AHRS_KP;
        fw->ahrs.ki = 0.0f;
    } else {
        fw->ahrs.kp = fw->cfg.ahrs_kp;
        fw->ahrs.ki = fw->cfg.ahrs_ki;
    }

    tilt[0] = tilt[1] = fw->cfg.hover_tilt_rad;
    st3m_ahrs_euler(&fw->ahrs, &roll, &pitch, &yaw);
    switch (s) {
    case ST3M_STATE_ARMED:
        if (fw->onboard.active) {
            if (!st3m_fw_onboard_(fw, now_us, imu_ok, throttle, tilt)) {
                st3m_level_mix(&fw->gains, st3m_fw_vz_throttle_(fw, imu_ok, 0.0f, fw->cfg.hover_throttle, now_us),
                               roll, pitch, fw->gyro, imu_ok, throttle);
            }
            break;
        }
        for (k = 0; k < 3; ++k) {
            throttle[k] = fw->cmd.throttle[k];
        }
        tilt[0] = fw->cmd.tilt[0];
        tilt[1] = fw->cmd.tilt[1];
        break;
    case ST3M_STATE_FAILSAFE_HOLD:
        /* the policy steers on the attitude estimate: without a fresh IMU it would fly a frozen one */
#if defined(ST3M_FUZZ_BREAK_POLICY) /* test-only: the policy flies on a stale IMU too */
        imu_ok = true;
#endif
        if (!imu_ok || !fw->cfg.policy_fallback ||
            !st3m_fw_policy_(fw, now_us, fw->ahrs.q, fw->obs_ctx, throttle, tilt)) {
            tilt[0] = tilt[1] = fw->cfg.hover_tilt_rad;
            st3m_level_mix(&fw->gains, st3m_fw_vz_throttle_(fw, imu_ok, 0.0f, fw->cfg.hover_throttle, now_us),
                           roll, pitch, fw->gyro, imu_ok, throttle);
        }
        break;
    case ST3M_STATE_FAILSAFE_DESCEND:
        st3m_level_mix(&fw->gains,
                       td == ST3M_LAND_PROBING
                           ? fw->cfg.descent_throttle * ST3M_FW_TD_PROBE_THROTTLE_FRAC
                           : st3m_fw_vz_throttle_(fw, imu_ok, fw->cfg.descent_rate_m_s, fw->cfg.descent_throttle,
                                                  now_us),
                       roll, pitch, fw->gyro, imu_ok, throttle);
        break;
    case ST3M_STATE_DISARMED:
    default:
        throttle[0] = throttle[1] = throttle[2] = 0.0f;
#if defined(ST3M_FUZZ_BREAK_IDLE) /* test-only: a disarmed rotor spins at the last command */
        throttle[0] = fw->cmd.throttle[0];
#endif
        break;
    }

    fw->vz_last_us = now_us;
    if (s != ST3M_STATE_ARMED) {
        fw->onboard.policy_ran = false; /* the on-board policy starts afresh when ARMED again */
    }

    for (k = 0; k < 3; ++k) {
        out->throttle[k] = st3m_clampf(throttle[k], 0.0f, 1.0f);
        out->esc_us[k] = st3m_esc_pulse_us(&fw->esc, out->throttle[k]);
    }
    for (k = 0; k < 2; ++k) {
        out->tilt[k] = st3m_clampf(tilt[k], fw->cfg.tilt_min_rad, fw->cfg.tilt_max_rad);
        out->servo_us[k] = st3m_servo_pulse_us(&fw->servo[k], out->tilt[k], fw->cfg.hover_tilt_rad);
    }
    for (k = 0; k < 3; ++k) {
        fw->last_applied[k] = out->throttle[k];
    }
    fw->last_applied[3] = out->tilt[0];
    fw->last_applied[4] = out->tilt[1];
    out->state = (uint8_t)s;
    out->flags = fw->flags;
    out->reserved = 0u;

    if (fw->setup != NULL) {
        st3m_setup_on_update(fw->setup, fw, (uint8_t)s, now_us, out); /* a bench output test, DISARMED only */
    }
    if (st3m_fw_due_(now_us, &fw->last_telem_us, fw->cfg.telemetry_period_us)) {
        st3m_fw_send_telemetry_(fw, now_us);
    }
    if (st3m_fw_due_(now_us, &fw->last_status_us, fw->cfg.status_period_us)) {
        st3m_fw_send_status_(fw, now_us);
    }
    {
        st3m_msg_t m;
        memset(&m, 0, sizeof m);
        if (st3m_altsens_due(&fw->altsens, now_us, &m.u.alt_sensors)) {
            m.type = ST3M_MSG_ALT_SENSORS;
            m.seq = fw->tx_seq++;
            st3m_fw_queue_(fw, &m);
        }
    }
    return (uint8_t)s;
}

size_t st3m_fw_tx(st3m_fw_t *fw, uint8_t *buf, size_t cap)
{
    size_t n = fw->tx_len < cap ? fw->tx_len : cap;
    size_t i;
    for (i = 0; i < n; ++i) {
        buf[i] = fw->tx[fw->tx_head];
        fw->tx_head = (fw->tx_head + 1u) % ST3M_FW_TX_BUFFER;
    }
    fw->tx_len -= n;
    return n;
}

size_t st3m_fw_tx_pending(const st3m_fw_t *fw) { return fw->tx_len; }

void st3m_fw_get_counters(const st3m_fw_t *fw, st3m_fw_counters_t *out)
{
    *out = fw->counters;
    out->parser = fw->parser.counters;
    out->usb_frames_ok = fw->usb_parser.counters.frames_ok;
    out->uplinks_ok = fw->onboard.uplinks_ok;
    out->uplinks_rejected = fw->onboard.uplinks_rejected;
    out->framing_errors = st3m_parser_framing_errors(&fw->parser);
}

void st3m_fw_get_quat(const st3m_fw_t *fw, float q[4])
{
    int k;
    for (k = 0; k < 4; ++k) {
        q[k] = fw->ahrs.q[k];
    }
}

bool st3m_fw_get_vz(const st3m_fw_t *fw, float *v_m_s)
{
    *v_m_s = fw->vz.v_m_s;
    return fw->vz.valid;
}

void st3m_fw_set_policy(st3m_fw_t *fw, st3m_obs_fn obs, st3m_policy_fn policy, void *obs_ctx)
{
    fw->obs_fn = obs;
    fw->policy_fn = policy;
    fw->obs_ctx = obs_ctx;
}
