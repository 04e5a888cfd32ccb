/* st3m_fw: the whole flight-controller device of the portable core.
 *
 * Bytes in (COMMAND / ARM frames of protocol v1), IMU samples in, actuator
 * pulses out, TELEMETRY (100 Hz) and STATUS (1 Hz) frames out. Time is an
 * argument everywhere (u32 microseconds of any free-running clock: the
 * Teensy's micros(), or simulation time in the host build); there are no
 * globals, no heap and no hidden clock, so one process may run many devices.
 *
 * Typical loop (the Teensy glue and the sim-device both do this):
 *     st3m_fw_auth_begin(&fw, session, key_or_NULL);  -> once after init (TRNG, EEPROM)
 *     while (byte available) st3m_fw_rx_byte(&fw, byte, now);   (the radio link)
 *     while (USB byte)       st3m_fw_rx_port(&fw, ST3M_FW_PORT_USB, &b, 1, now);
 *     if (IMU sample ready)  st3m_fw_imu_sample(&fw, accel, gyro, now);
 *     st3m_fw_update(&fw, now, &out);        -> write out.esc_us / servo_us
 *     n = st3m_fw_tx(&fw, buf, sizeof buf);  -> send n bytes
 *
 * On-board mode: NAV_UPLINK frames instead of COMMANDs select it; the policy
 * flies ARMED at 100 Hz on the navigation filter's state (st3m_onboard.h,
 * SPEC.md section 10); cfg.onboard_controller chooses what flies: the ST3M
 * policy (needs ST3M_WITH_POLICY), the track policy (needs ST3M_WITH_TRACK_POLICY,
 * st3m_onboard_track.h) or the dual-loop PID (st3m_onboard_pid.h, always built). An uplink refreshes the link timer as a COMMAND does,
 * so a stale estimate is link loss: the same failsafe.
 *
 * Compile-time options (define before building the core):
 *     ST3M_WITH_POLICY     link the exported policy header: init sets the policy
 *                          hook to st3m_policy_forward() and, when the header's
 *                          ST3M_POLICY_OBS_DIM is ST3M_OBS_DIM, the observation
 *                          builder to st3m_obs_fw_fn (st3m_obs.h; V = 0, dP = 0
 *                          unless st3m_fw_set_policy() passes an estimate).
 *     ST3M_POLICY_HEADER   that header's name (default "st3m_policy.h", written by
 *                          `st3m export --c`); it must
 *                          define ST3M_POLICY_OBS_DIM.
 *     ST3M_WITH_TRACK_POLICY  also link the exported track policy (track_policy.h,
 *                          observation v2; st3m_onboard_track.h): cfg.onboard_controller
 *                          may then be ST3M_FW_ONBOARD_TRACK. The link-loss fallback
 *                          (policy_fallback) stays the ST3M policy's.
 *     ST3M_FW_TX_BUFFER    bytes of the transmit queue (default 1024).
 *     ST3M_FW_DEFAULT_ONBOARD_CONTROLLER  cfg.onboard_controller's default
 *                          (ST3M_FW_ONBOARD_ST3M; 2u: the PID flies on board,
 *                          e.g. build_flags = -DST3M_FW_DEFAULT_ONBOARD_CONTROLLER=2u).
 */
#ifndef ST3M_FW_H
#define ST3M_FW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "st3m_ahrs.h"
#include "st3m_auth.h"
#include "st3m_failsafe.h"
#include "st3m_land.h"
#include "st3m_level.h"
#include "st3m_altsens.h"
#include "st3m_onboard.h"
#include "st3m_onboard_track.h"
#include "st3m_outputs.h"
#include "st3m_pid.h"
#include "st3m_protocol.h"
#include "st3m_vz.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef ST3M_FW_TX_BUFFER
#define ST3M_FW_TX_BUFFER 1024
#endif
#define ST3M_FW_MAX_OBS 128
#define ST3M_FW_USB_TX_BUFFER 128  /* answers on the USB port (KEY_INFO, PARAM_VALUE, SETUP_ACK) */

/* Where received bytes came from: KEY_SET / KEY_CLEAR are taken only from USB. */
enum { ST3M_FW_PORT_RADIO = 0, ST3M_FW_PORT_USB = 1, ST3M_FW_N_PORTS = 2 };

/* Defaults that are protocol/safety constants, not vehicle constants. */
#define ST3M_FW_DEFAULT_LINK_TIMEOUT_US 100000u     /* 10 missed COMMANDs at 100 Hz */
#define ST3M_FW_DEFAULT_HOLD_US 1000000u
#define ST3M_FW_DEFAULT_RECOVERY_US 200000u
#define ST3M_FW_DEFAULT_RECOVERY_MAX_GAP_US 50000u
/* On board the vehicle flies on its own IMU-propagated estimate: an uplink gap only delays the
 * position fixes, so the estimate is stale (link loss) after 500 ms without one, and a recovery
 * run tolerates the gaps of a lossy radio (SPEC.md section 10, "Staleness is link loss"). */
#define ST3M_FW_DEFAULT_ONBOARD_LINK_TIMEOUT_US 500000u
#define ST3M_FW_DEFAULT_ONBOARD_RECOVERY_MAX_GAP_US 200000u
/* cfg.onboard_controller: which controller flies the mission in on-board mode. A value whose
 * controller this build does not carry is refused by st3m_fw_config_check. */
#define ST3M_FW_ONBOARD_ST3M 0u  /* the ST3M policy (st3m_policy.h) with its damping */
#define ST3M_FW_ONBOARD_TRACK 1u /* the track policy (observation v2) */
#define ST3M_FW_ONBOARD_PID 2u   /* the dual-loop PID (st3m_pid.h, always built) */
#ifndef ST3M_FW_DEFAULT_ONBOARD_CONTROLLER
#define ST3M_FW_DEFAULT_ONBOARD_CONTROLLER ST3M_FW_ONBOARD_ST3M
#endif
/* A default the build cannot fly would fail the config check at start, which drops the stored
 * calibration (st3m_params_check) and refuses every PARAM_SET: refuse such a build instead. */
#if (ST3M_FW_DEFAULT_ONBOARD_CONTROLLER) > 2
#error "ST3M_FW_DEFAULT_ONBOARD_CONTROLLER is 0u (ST3M), 1u (track) or 2u (PID)"
#endif
#if (ST3M_FW_DEFAULT_ONBOARD_CONTROLLER) == 1 && !defined(ST3M_WITH_TRACK_POLICY)
#error "ST3M_FW_DEFAULT_ONBOARD_CONTROLLER 1u (track) needs -DST3M_WITH_TRACK_POLICY and the track policy header"
#endif
#define ST3M_FW_DEFAULT_IMU_TIMEOUT_US 20000u
#define ST3M_FW_DEFAULT_TELEMETRY_PERIOD_US 10000u  /* 100 Hz */
#define ST3M_FW_DEFAULT_STATUS_PERIOD_US 1000000u   /* 1 Hz */
#define ST3M_FW_DEFAULT_ARM_MAX_THROTTLE 0.05f
#define ST3M_FW_DEFAULT_AHRS_KP 0.3f   /* 1/s; 5 at rest before take-off (st3m_ahrs.h) */
#define ST3M_FW_DEFAULT_AHRS_KI 0.02f
#define ST3M_FW_DEFAULT_TD_IMPACT_M_S2 4.0f
#define ST3M_FW_DEFAULT_TD_ACCEL_TOL_M_S2 1.0f
#define ST3M_FW_DEFAULT_TD_GYRO_MAX_RAD_S 0.5f
#define ST3M_FW_DEFAULT_TD_STILL_US 250000u
#define ST3M_FW_DEFAULT_TD_LPF_TAU_S 0.02f
/* The touchdown probe (st3m_failsafe.h): after impact and stillness, the
 * descent throttle is cut to this fraction for this long; a vehicle still at
 * 1 g throughout rests on its gear. */
#define ST3M_FW_TD_PROBE_US 300000u
#define ST3M_FW_TD_PROBE_THROTTLE_FRAC 0.5f
/* Longest ESC pulse a config may ask for, standard-PWM us: the 400 Hz frame
 * is 2500 us and the ESC needs a low time between pulses to find the next
 * rising edge, so 250 us (10 %) of it stay low (OneShot125: 281 of 500 us). */
#define ST3M_FW_ESC_MAX_PULSE_US 2250.0f
/* The failsafe's vertical-speed loop (st3m_vz.h): FAILSAFE_HOLD holds 0 m/s,
 * FAILSAFE_DESCEND sinks at descent_rate_m_s, both on the IMU-only estimate,
 * which is valid after ST3M_FW_VZ_CAL_MIN_S at rest on the ground (DISARMED,
 * the AHRS's rest test). The rate and the gains come from st3m_vehicle_config.h. Without a valid estimate the failsafe flies the
 * open-loop throttles (hover_throttle, descent_throttle). */
#define ST3M_FW_VZ_CAL_TAU_S 5.0f
#define ST3M_FW_VZ_CAL_MIN_S 1.0f
#define ST3M_FW_VZ_V_MAX_M_S 10.0f
#define ST3M_FW_VZ_GAP_MAX_S 0.05f
#define ST3M_FW_VZ_U_MIN_FRAC 0.5f   /* throttle range of the loop, fractions of hover_throttle */
#define ST3M_FW_VZ_U_MAX_FRAC 1.6f
/* AHRS gains in FAILSAFE_HOLD / DESCEND: the accelerometer sees thrust and
 * drag there, not gravity (a levelled vehicle drifting at 8 m/s reads its drag
 * as a tilt, and levelling on that tilt speeds it up), so the attitude runs on
 * the gyro with the bias learnt before (ki 0) and a weak accelerometer pull
 * (kp at most this, 1/s) that only bounds the gyro drift. */
#define ST3M_FW_FAILSAFE_AHRS_KP 0.02f
/* IMU samples beyond these (twice the largest MEMS ranges, +-16 g and
 * +-2000 deg/s) are rejected as corrupt, like non-finite ones. */
#define ST3M_FW_IMU_ACCEL_MAX_M_S2 313.8f
#define ST3M_FW_IMU_GYRO_MAX_RAD_S 70.0f

struct st3m_setup; /* st3m_setup.h: parameters and bench outputs over USB */

/* Configuration: plain data (the host binding mirrors it with ctypes). */
typedef struct {
    /* ESCs: throttle 0..1 -> pulse */
    float esc_min_us;
    float esc_max_us;
    uint32_t esc_protocol;          /* st3m_esc_protocol_t */
    /* tilt servos: index 0 = right (tilt_1), 1 = left (tilt_2) */
    float servo_center_us[2];
    float servo_us_per_rad[2];
    float servo_min_us[2];
    float servo_max_us[2];
    float tilt_min_rad;             /* command range and servo travel */
    float tilt_max_rad;
    /* failsafe set points */
    float hover_tilt_rad;
    float hover_throttle;
    float descent_throttle;
    float arm_max_throttle;         /* ARM only if every commanded throttle <= this */
    uint32_t arm_requires_imu;      /* 1: ARM refused while the IMU is faulty */
    /* timing, us */
    uint32_t link_timeout_us;
    uint32_t hold_us;
    uint32_t descend_max_us;
    uint32_t recovery_us;
    uint32_t recovery_max_gap_us;
    uint32_t imu_timeout_us;
    uint32_t telemetry_period_us;
    uint32_t status_period_us;
    /* touchdown detection */
    float td_impact_m_s2;
    float td_accel_tol_m_s2;
    float td_gyro_max_rad_s;
    uint32_t td_still_us;
    float td_lpf_tau_s;
    /* failsafe attitude loop and estimator */
    float level_kp_roll;
    float level_kd_roll;
    float level_kp_pitch;
    float level_kd_pitch;
    float level_max_correction;
    float ahrs_kp;
    float ahrs_ki;
    /* on-board policy as the link-loss fallback of FAILSAFE_HOLD (0 = off) */
    uint32_t policy_fallback;
    /* failsafe vertical-speed loop (st3m_vz.h) */
    float descent_rate_m_s;         /* FAILSAFE_DESCEND sink rate, m/s (> 0) */
    float vz_kp;                    /* throttle per m/s of vertical speed error (0 = open loop) */
    float vz_ki;                    /* throttle per m of integrated error */
    /* on-board mode (st3m_onboard.h): target damping with the on-board velocity */
    float onboard_damp_h_s;         /* s, target shift per m/s of N/E velocity error (0 = off) */
    float onboard_damp_v_s;         /* s, the same for down */
    float onboard_damp_max_m;       /* m, the largest shift per axis */
    /* on-board mode: link_timeout_us and recovery_max_gap_us while the uplinks fly (us) */
    uint32_t onboard_link_timeout_us;      /* no valid NAV_UPLINK this long: the estimate is stale */
    uint32_t onboard_recovery_max_gap_us;  /* the largest gap inside an on-board recovery run */
    uint32_t onboard_controller;           /* which controller flies on board: ST3M_FW_ONBOARD_* */
} st3m_fw_config_t;

/* What the policy's observation builder is given (the C mirror of the env's
 * observation function plugs in here). */
typedef struct {
    uint32_t now_us;
    uint32_t since_link_loss_us;
    float quat[4];              /* body -> NED, w x y z */
    float gyro[3];              /* rad/s, FRD */
    float accel[3];             /* m/s^2 specific force, FRD */
    float last_command[5];      /* throttle_1..3, tilt_1..2 applied on the previous
                                 * update: the ground's last command when the link
                                 * was lost, then the policy's own output */
    float hover_throttle;
    float hover_tilt_rad;
    float tilt_min_rad;         /* the vehicle's action map (servo travel) */
    float tilt_max_rad;
} st3m_fw_obs_input_t;

/* Builds the observation into obs[0..cap); returns its length (0 = cannot). */
typedef size_t (*st3m_obs_fn)(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx);
/* The exported network: obs -> 5 actuator commands (throttle 0..1 x3, tilt rad x2). */
typedef void (*st3m_policy_fn)(const float *obs, float *act);

typedef struct {
    float esc_us[3];      /* pulse on each ESC pin, us (OneShot125: 125..250) */
    float servo_us[2];    /* pulse on each servo pin, us */
    float throttle[3];    /* what was applied, fraction */
    float tilt[2];        /* what was applied, rad */
    uint8_t state;        /* st3m_state_t */
    uint8_t flags;        /* ST3M_TLM_FLAG_* */
    uint16_t reserved;
} st3m_fw_outputs_t;

typedef struct {
    st3m_parser_counters_t parser;
    uint32_t framing_errors;     /* as reported in STATUS */
    uint32_t rejected_commands;
    uint32_t commands_ok;
    uint32_t arms_refused;
    uint32_t telemetry_sent;
    uint32_t status_sent;
    uint32_t tx_dropped;         /* frames that did not fit the transmit queue */
    uint32_t imu_rejected;       /* non-finite or out-of-range IMU samples */
    uint32_t policy_rejected;    /* policy outputs that failed validation */
    uint32_t loop_overruns;
    /* authentication and provisioning (SPEC.md "Authenticated frames"); the
     * sum of these is STATUS.auth_rejected */
    uint32_t auth_unauthenticated; /* COMMAND/ARM without a tag while a key is set */
    uint32_t auth_no_key;          /* COMMAND/ARM with a tag and no key set */
    uint32_t auth_bad_tag;
    uint32_t auth_session;         /* verifying tag, another session */
    uint32_t auth_replay;          /* verifying tag, counter not above the last accepted */
    uint32_t key_refused;          /* KEY_SET / KEY_CLEAR off USB, while armed, or flagged */
    uint32_t keys_changed;         /* KEY_SET / KEY_CLEAR accepted */
    uint32_t usb_frames_ok;        /* frames the USB port's parser accepted */
    uint32_t uplinks_ok;           /* NAV_UPLINK frames applied (on-board mode) */
    uint32_t uplinks_rejected;     /* NAV_UPLINK frames refused: bad values or no on-board policy */
} st3m_fw_counters_t;

typedef struct {
    st3m_fw_config_t cfg;
    st3m_parser_t parser;
    st3m_failsafe_t fs;
    st3m_land_t td; /* the land detector of the failsafe descent (st3m_land.h) */
    st3m_ahrs_t ahrs;
    st3m_esc_cal_t esc;
    st3m_servo_cal_t servo[2];
    st3m_level_gains_t gains;
    st3m_vz_t vz;                /* vertical speed estimate */
    st3m_vzc_t vzc;              /* its controller (failsafe hold and descent) */
    uint32_t vz_last_us;         /* the previous update, for the controller's dt */
    st3m_command_t cmd;          /* last valid command */
    uint16_t last_cmd_seq;
    uint8_t flags;
    bool have_imu;
    uint32_t imu_us;
    float accel[3];
    float gyro[3];
    uint32_t link_lost_us;
    st3m_state_t prev_state;
    uint16_t tx_seq;
    uint32_t last_telem_us;
    uint32_t last_status_us;
    uint16_t battery_mv;
    st3m_fw_counters_t counters;
    st3m_obs_fn obs_fn;
    st3m_policy_fn policy_fn;
    void *obs_ctx;
    float last_applied[5];       /* throttle x3, tilt x2 output by the last update */
    uint8_t tx[ST3M_FW_TX_BUFFER];
    size_t tx_head;              /* next byte to send */
    size_t tx_len;               /* bytes queued */
    /* authentication: key, session S, counters (st3m_auth.h) */
    st3m_auth_t auth;
    st3m_parser_t usb_parser;    /* the USB port's own parser (parser is the radio's) */
    uint8_t usb_tx[ST3M_FW_USB_TX_BUFFER];
    size_t usb_tx_len;
    uint8_t key_dirty;           /* 1: the key changed since st3m_fw_take_key_image */
    uint8_t key_pending[ST3M_AUTH_KEY_SIZE]; /* the key to store (zeros when cleared) */
    st3m_onboard_t onboard;      /* on-board mode: navigation filter, reference, policy hold */
    struct st3m_setup *setup;    /* NULL: setup frames are ignored (st3m_setup_attach) */
    st3m_altsens_t altsens;      /* optional baro and range finder (st3m_altsens.h) */
    st3m_pid_t pid;              /* on-board PID (onboard_controller PID): its integrators */
    st3m_pid_config_t pid_cfg;   /* its gains and vehicle constants (st3m_pid_config.h, or the host's) */
    st3m_onboard_track_t track;  /* the track controller on board (st3m_onboard_track.h) */
    bool onboard_restart;        /* the on-board controller's memory restarts at its next run: the
                                  * filter or the IMU was lost while it flew (stale integrators,
                                  * a reference difference over the whole gap) */
} st3m_fw_t;

/* Which sizeof st3m_fw_sizeof() reports (for the host binding's layout check). */
enum {
    ST3M_FW_SIZEOF_DEVICE = 0,
    ST3M_FW_SIZEOF_CONFIG = 1,
    ST3M_FW_SIZEOF_OUTPUTS = 2,
    ST3M_FW_SIZEOF_COUNTERS = 3
};
size_t st3m_fw_sizeof(int which);

/* The defaults: vehicle constants from st3m_vehicle_config.h, the rest from
 * the ST3M_FW_DEFAULT_* constants above. */
void st3m_fw_default_config(st3m_fw_config_t *cfg);

/* 0 if the config is usable, otherwise ST3M_FW_CONFIG_BAD(field) of the first
 * bad field: its byte offset in st3m_fw_config_t plus one, which
 * st3m_fw_config_field() turns back into the field's name. */
#define ST3M_FW_CONFIG_BAD(field) ((int)offsetof(st3m_fw_config_t, field) + 1)
int st3m_fw_config_check(const st3m_fw_config_t *cfg);

/* Row i (0-based, declaration order) of st3m_fw_config_t: the field's name,
 * byte offset and size. false past the last field. */
bool st3m_fw_config_field(size_t i, const char **name, size_t *offset, size_t *size);

/* Initialise (power-on / reset: DISARMED). Returns false and keeps the
 * defaults if cfg fails st3m_fw_config_check (NULL cfg = defaults). */
bool st3m_fw_init(st3m_fw_t *fw, const st3m_fw_config_t *cfg, uint32_t now_us);

/*
 * Authentication at boot: session is this boot's random non-zero u32 S (the
 * Teensy's TRNG, the host's random source, or a seed in tests; 0 becomes 1),
 * key the stored 32-byte key or NULL (unprovisioned: protocol v1). Call once
 * after st3m_fw_init; without it the session is 1 and no key is set.
 */
void st3m_fw_auth_begin(st3m_fw_t *fw, uint32_t session, const uint8_t *key);

/*
 * Bytes received on a port (ST3M_FW_PORT_RADIO or ST3M_FW_PORT_USB; each has
 * its own parser). With a key set, a COMMAND or ARM is applied only if its
 * tag verifies, its session is S and its counter is above the last accepted
 * (st3m_auth_check); anything else is counted (auth_* counters,
 * STATUS.auth_rejected) and changes nothing: no output, no flag, no link-loss
 * timer. Without a key, v1 frames are applied and authenticated ones refused.
 * KEY_SET / KEY_CLEAR are taken only on the USB port, unauthenticated, while
 * DISARMED; the answer is a KEY_INFO on the USB port (st3m_fw_tx_port).
 */
void st3m_fw_rx_port(st3m_fw_t *fw, int port, const uint8_t *data, size_t len, uint32_t now_us);

/* Link bytes from the ground station on the radio port (st3m_fw_rx_port with ST3M_FW_PORT_RADIO). */
void st3m_fw_rx_byte(st3m_fw_t *fw, uint8_t byte, uint32_t now_us);
void st3m_fw_rx(st3m_fw_t *fw, const uint8_t *data, size_t len, uint32_t now_us);

/* Move up to cap queued bytes for a port into buf: ST3M_FW_PORT_RADIO is the
 * link queue (st3m_fw_tx), ST3M_FW_PORT_USB the KEY_INFO answers. */
size_t st3m_fw_tx_port(st3m_fw_t *fw, int port, uint8_t *buf, size_t cap);

/* Queue an answer on the USB port; false (counted in tx_dropped) when it does not fit. */
bool st3m_fw_queue_usb(st3m_fw_t *fw, const st3m_msg_t *msg);

/* After a KEY_SET / KEY_CLEAR: true once, with the 44-byte image to store
 * (st3m_keystore.h) in image; false when nothing changed. */
bool st3m_fw_take_key_image(st3m_fw_t *fw, uint8_t *image);

/* Whether a key is set and its id (4 bytes, zeros without a key); the session. */
bool st3m_fw_key_info(const st3m_fw_t *fw, uint8_t key_id[4], uint32_t *session);

/* One IMU sample, body FRD: specific force m/s^2, angular rate rad/s.
 * Non-finite samples are dropped (counted; IMU fault after imu_timeout_us). */
void st3m_fw_imu_sample(st3m_fw_t *fw, const float accel[3], const float gyro[3], uint32_t now_us);

/* Height sensors (st3m_altsens.h): which the glue found at boot, then each reading
 * with the glue's verdict; fused on board and sent as ALT_SENSORS at 10 Hz. */
void st3m_fw_alt_present(st3m_fw_t *fw, bool baro, bool range);
void st3m_fw_baro_sample(st3m_fw_t *fw, float alt_m, bool valid, uint32_t now_us);
void st3m_fw_range_sample(st3m_fw_t *fw, float range_m, bool valid, uint32_t now_us);

/* Glue-side health for STATUS (loop overruns counted by the main loop). */
void st3m_fw_set_health(st3m_fw_t *fw, uint32_t loop_overruns, uint16_t battery_mv);

/* Advance the state machine to now_us, compute the outputs, queue due
 * TELEMETRY / STATUS frames. Call at the control rate (>= 500 Hz on the
 * Teensy). Returns the state. */
uint8_t st3m_fw_update(st3m_fw_t *fw, uint32_t now_us, st3m_fw_outputs_t *out);

/* Move up to cap queued transmit bytes into buf; returns how many. */
size_t st3m_fw_tx(st3m_fw_t *fw, uint8_t *buf, size_t cap);
size_t st3m_fw_tx_pending(const st3m_fw_t *fw);

void st3m_fw_get_counters(const st3m_fw_t *fw, st3m_fw_counters_t *out);
/* Current attitude estimate (w, x, y, z). */
void st3m_fw_get_quat(const st3m_fw_t *fw, float q[4]);
/* Vertical speed estimate, m/s NED (down +); returns whether it is valid (st3m_vz.h). */
bool st3m_fw_get_vz(const st3m_fw_t *fw, float *v_m_s);

/* Policy fallback hooks (NULL to clear). With ST3M_WITH_POLICY, init sets
 * policy = st3m_policy_forward and obs = st3m_obs_fw_fn (ctx NULL: no velocity
 * or position estimate); pass your own obs_ctx (a st3m_obs_onboard_t) to feed
 * one. Used only when cfg.policy_fallback is set and both are present. */
void st3m_fw_set_policy(st3m_fw_t *fw, st3m_obs_fn obs, st3m_policy_fn policy, void *obs_ctx);

/* On-board mode (SPEC.md section 10): whether this build can fly it with cfg.onboard_controller
 * (ST3M: a policy hook and the st3m-obs-v1 observation builder st3m_obs_fw_fn are set; TRACK:
 * the track policy, fw->track.policy, is set; PID: always), and whether it is selected (the
 * last valid COMMAND / NAV_UPLINK was an uplink). */
bool st3m_fw_onboard_available(const st3m_fw_t *fw);
bool st3m_fw_onboard_active(const st3m_fw_t *fw);

/* The on-board PID's config (default: st3m_pid_config.h, the shipped gains and vehicle):
 * the host sets the one it derives from a vehicle and gains file at run time. False (nothing
 * changed) when st3m_pid_config_valid refuses it. */
bool st3m_fw_set_pid_config(st3m_fw_t *fw, const st3m_pid_config_t *cfg);

/* Command validation used for COMMAND frames and policy outputs: every value
 * finite, throttles in 0..1, tilts in [tilt_min_rad, tilt_max_rad]. */
bool st3m_fw_command_valid(const st3m_fw_config_t *cfg, const st3m_command_t *c);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_FW_H */
