/* st3m_nav: inertial navigation filter, IMU + delayed position/velocity.
 *
 * An error-state Kalman filter (Sola 2017, "Quaternion kinematics for the
 * error-state Kalman filter", sections 5 and 6; local angle error). Nominal
 * state: position and velocity NED (m, m/s), attitude q = (w, x, y, z)
 * body FRD -> NED (as st3m_ahrs), accelerometer bias (m/s^2) and gyro bias
 * (rad/s), both body frame, the barometer's offset bb (m) and the position
 * source's correlated error bp (NED m). Error state (19): dp, dv, dtheta,
 * dba, dbg, dbb, dbp, with its covariance P (row-major 19 x 19) reported to
 * the caller.
 *
 * Correlated position error (st3m_nav_fuse_pos_corr): a GPS's error is
 * correlated over seconds (ionosphere, multipath); fused as white at 10 Hz
 * it would be taken as 2 tau f = 100 independent looks per 5 s, and the
 * filter would believe it averages the error away (its NIS falls far below
 * the chi-square mean). Such a source's error is a state, bp, a first-order
 * Gauss-Markov process per axis with the correlation time tau and the
 * stationary variance the source reports (sigma^2, less a white part of
 * ST3M_NAV_GM_WHITE sigma kept as the measurement noise): bp decays by
 * phi = exp(-T / tau) each slot and is driven by sigma^2 (1 - phi^2), and a
 * position sample measures p + bp. This is the "augmented state" answer to
 * coloured measurement noise (Gelb 1974, Applied Optimal Estimation,
 * section 4.5; Brown and Hwang, Introduction to Random Signals and Applied
 * Kalman Filtering, 4th ed., section 8.1); PX4 EKF2 instead inflates and
 * gates its GPS noise. The filter keeps one bias: tau and sigma come from
 * the newest fused sample; a sample with tau = 0 turns the bias state off
 * (bp = 0, its covariance cleared) and one with tau > 0 turns it on at its
 * stationary variance. The first position sample sets p = z - bp with
 * cov(p, bp) = -var(bp).
 *
 * Height sensors (both optional, fused when given, at their true time like
 * the position samples):
 *   - a barometer reads the altitude up above its own reference, h_baro =
 *     -p_d + bb: its offset bb is a state (a random walk of cfg.baro_bias_rw),
 *     so the baro carries the height between and through the position
 *     samples while they (or the range finder) pin its offset down. PX4 EKF2
 *     estimates a baro bias the same way when GNSS is its height reference;
 *     ArduPilot EKF3 uses the baro as the height and no offset state. The
 *     first baro sample sets bb (from the current height and its variance);
 *     ST3M_NAV_BARO_REINIT_N rejections in a row drop it (a baro step, e.g.
 *     a sensor reset) and the next sample sets it again.
 *   - a downward range finder reads the slant range to flat ground at NED
 *     down = 0 (the flight frame's ground level): r = (-p_d +
 *     cfg.rng_offset_m) / c, c = R33 the body z axis' down component of the
 *     delayed attitude; refused when c < ST3M_NAV_RNG_COS_MIN (the tilt
 *     Jacobian is left out: below 30 deg and 4 m a 1 deg attitude error is
 *     under 5 cm of range, the sensor's own noise). There is no terrain state
 *     (EKF2 keeps one): the ground is taken flat at 0, which is what landing
 *     where it took off needs. When the height has drifted from the ground
 *     (GPS height, baro drift) the range samples fail the gate;
 *     ST3M_NAV_RNG_RESET_N rejections in a row reset the height to the range
 *     (and shift bb with it, so the baro agrees), as EKF2 resets its height
 *     to a new height reference instead of fighting it.
 *   - a direct height sample (st3m_nav_fuse_height): the vehicle resting on
 *     the ground at the take-off point is at p_d = 0. Fused before take-off,
 *     it ties the baro's offset to the ground, so the height is the one
 *     above the take-off point, as ArduPilot's (it zeroes the baro at arming).
 *   All three are 1-D updates gated at ST3M_NAV_GATE_NIS1 (chi-square, 1 DOF),
 *   fused once a position sample has set the position (before, they are
 *   counted as rejected: an update from P_dd = 1e4 loses float32 precision).
 *   Once the baro's offset is set, the vertical sigma of position samples
 *   fused as white (st3m_nav_fuse_pos, or a correlation time of 0) is
 *   multiplied by cfg.pos_v_scale_baro (10): a GPS height error correlated
 *   over tau = 5 s and fused at f = 10 Hz as if white carries 2 tau f = 100
 *   times the information it has (variance), and the baro would follow it;
 *   PX4 EKF2 and ArduPilot EKF3 with the baro as height source do not fuse
 *   GPS height at all. Sources that report a vertical sigma below
 *   ST3M_NAV_POS_V_SCALE_MIN_M (RTK, motion capture) are not scaled: over a
 *   flight they hold the height better than a drifting baro does.
 *
 * Delayed fusion: a delayed-time horizon, as PX4 EKF2 does. The IMU is
 * integrated at its own rate (st3m_nav_predict, 1 kHz on the Teensy) into
 * delta-angle / delta-velocity slots of ST3M_NAV_SLOT_US (10 ms, coning and
 * sculling handled by rotating each sample into the slot's start frame), and
 * each slot is pushed into a ring of ST3M_NAV_BUF_SLOTS. The filter proper
 * (nominal state and P) lives ST3M_NAV_HORIZON_US (200 ms) behind the
 * newest IMU sample: it pops the oldest slot, predicts with it, and fuses
 * every queued measurement whose true time it has reached, so a 100 ms-old
 * GPS fix is fused against the state of 100 ms ago, not the current one.
 * The residual (at most one slot) is removed with the state's own velocity
 * (position samples) and with the last slot's acceleration (velocity samples:
 * at 3.75 m/s^2 one slot is 0.04 m/s, twice a motion-capture velocity sigma).
 * The current state (st3m_nav_output) is the delayed nominal state replayed
 * through the buffered slots, nominal only (no covariance), 20 slots of a
 * quaternion product: cheap, exact to the filter, and no second filter.
 * Why not a state buffer and replay of P: a 15 x 15 float P is 900 bytes, so
 * a buffer of P over 300 ms is tens of kB; a raw 1 kHz IMU ring of 300 ms is
 * 7.2 kB; 32 slots of 10 ms are 1 kB. A measurement older than the horizon
 * (plus one slot) is dropped and counted (n_late).
 *
 * Gating: the whole 3-D innovation y with S = H P H' + R is tested against
 * a chi-square bound (3 DOF, ST3M_NAV_GATE_NIS, 16.27 is p = 0.001); a
 * rejected sample is counted (n_rej_pos / n_rej_vel) and not fused. The
 * last NIS (accepted or not) is kept for the consistency test.
 *
 * Numerical safety: P is symmetrised after every step, its diagonal clamped
 * to [ST3M_NAV_VAR_MIN, the block's maximum]; the biases are clamped; any
 * non-finite input is refused (n_bad_input); a non-finite state or P after a
 * step resets the filter (n_resets) and it re-aligns.
 *
 * Alignment: the first slot's specific force gives roll and pitch (the
 * vehicle is taken to be still), yaw is cfg.yaw0_rad with cfg.sigma_yaw0;
 * the position is unknown (pos_valid false) until the first position
 * sample, which sets it (its sigma becomes the position's). The velocity
 * starts at 0 with cfg.sigma_vel0.
 *
 * Clock: the filter's own clock t_us advances by dt at each st3m_nav_predict
 * (u32, wraps like micros()). A measurement's age is now_us - t_meas_us in
 * the caller's clock, and the caller's now_us is taken to be the time of
 * its newest IMU sample. Gravity is +ST3M_GRAVITY along NED down.
 *
 * No heap, no globals; sizes and gates can be overridden with -D.
 */
#ifndef ST3M_NAV_H
#define ST3M_NAV_H

#include <stdbool.h>
#include <stdint.h>

#include "st3m_ahrs.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_NAV_N 19 /* error-state size: dp, dv, dtheta, dba, dbg, dbb, dbp */

#ifndef ST3M_NAV_SLOT_US
#define ST3M_NAV_SLOT_US 10000u     /* IMU slot (covariance prediction period), us */
#endif
#ifndef ST3M_NAV_HORIZON_US
#define ST3M_NAV_HORIZON_US 200000u /* delayed horizon behind the newest IMU sample, us */
#endif
#ifndef ST3M_NAV_BUF_SLOTS
#define ST3M_NAV_BUF_SLOTS 32       /* ring of slots, >= HORIZON / SLOT + 2 */
#endif
#ifndef ST3M_NAV_MEAS_QUEUE
#define ST3M_NAV_MEAS_QUEUE 24      /* queued samples: GPS pos + vel, 25 Hz baro, 30 Hz range over 200 ms */
#endif
#ifndef ST3M_NAV_GATE_NIS
#define ST3M_NAV_GATE_NIS 16.27f    /* chi-square, 3 DOF, p = 0.001 */
#endif
#ifndef ST3M_NAV_GATE_NIS1
#define ST3M_NAV_GATE_NIS1 10.83f   /* chi-square, 1 DOF, p = 0.001 (baro, range) */
#endif
#ifndef ST3M_NAV_RNG_COS_MIN
#define ST3M_NAV_RNG_COS_MIN 0.866f /* range refused beyond 30 deg of tilt */
#endif
#ifndef ST3M_NAV_RNG_RESET_N
#define ST3M_NAV_RNG_RESET_N 5      /* range rejections in a row that reset the height */
#endif
#ifndef ST3M_NAV_BARO_REINIT_N
#define ST3M_NAV_BARO_REINIT_N 10   /* baro rejections in a row that drop its offset */
#endif
#ifndef ST3M_NAV_POS_V_SCALE_MIN_M
#define ST3M_NAV_POS_V_SCALE_MIN_M 0.2f /* vertical sigmas below this are not scaled (RTK, mocap) */
#endif
#ifndef ST3M_NAV_GM_WHITE
#define ST3M_NAV_GM_WHITE 0.01f     /* correlated source: white part, fraction of its sigma */
#endif
#ifndef ST3M_NAV_GM_TAU_MAX_S
#define ST3M_NAV_GM_TAU_MAX_S 3600.0f /* a longer correlation time is refused */
#endif
#ifndef ST3M_NAV_VAR_MIN
#define ST3M_NAV_VAR_MIN 1e-12f     /* floor of every variance */
#endif
#ifndef ST3M_NAV_DT_MAX_S
#define ST3M_NAV_DT_MAX_S 0.05f     /* a longer IMU gap is clamped */
#endif

/* Noise and initial uncertainty (all 1-sigma). */
typedef struct {
    float acc_noise;      /* accelerometer white noise, m/s^2/sqrt(Hz) */
    float gyro_noise;     /* gyro white noise, rad/s/sqrt(Hz) */
    float acc_bias_rw;    /* accelerometer bias random walk, m/s^3/sqrt(Hz) */
    float gyro_bias_rw;   /* gyro bias random walk, rad/s^2/sqrt(Hz) */
    float sigma_vel0;     /* initial velocity, m/s */
    float sigma_tilt0;    /* initial roll and pitch, rad */
    float sigma_yaw0;     /* initial yaw, rad */
    float sigma_acc_bias0;  /* initial accelerometer bias, m/s^2 */
    float sigma_gyro_bias0; /* initial gyro bias, rad/s */
    float acc_bias_max;   /* clamp of the accelerometer bias estimate, m/s^2 */
    float gyro_bias_max;  /* clamp of the gyro bias estimate, rad/s */
    float yaw0_rad;       /* initial yaw */
    float gate_nis;       /* chi-square bound, 3 DOF (0: ST3M_NAV_GATE_NIS) */
    float baro_bias_rw;   /* random walk of the baro offset, m/sqrt(s) */
    float rng_offset_m;   /* the range finder's zero above the navigated point, m: r = (-p_d + this) / c */
    float pos_v_scale_baro; /* position samples' vertical sigma times this once the baro is set */
} st3m_nav_config_t;

typedef struct {
    float dang[3]; /* delta angle over the slot, rad (body, slot start frame) */
    float dvel[3]; /* delta velocity (specific force), m/s, slot start frame */
    float dt;      /* slot length, s */
} st3m_nav_slot_t;

typedef struct {
    uint8_t kind;      /* 0 position, 1 velocity, 2 baro, 3 range, 4 height */
    float z[3];        /* NED, m or m/s; baro altitude up / slant range in z[0], m */
    float var[3];      /* per-axis variance */
    float tau_s;       /* position: correlation time of its error, s (0: white) */
    uint32_t t_us;     /* true time of the sample, the filter's clock */
} st3m_nav_meas_t;

typedef struct {
    float p[3], v[3], q[4]; /* NED m, m/s; body -> NED */
} st3m_nav_output_t;

typedef struct {
    st3m_nav_config_t cfg;
    /* delayed-horizon filter */
    float p[3];
    float v[3];
    float q[4];
    float ba[3];
    float bg[3];
    float bb;            /* baro offset, m (valid once baro_valid) */
    float bp[3];         /* position source's correlated error, NED m (while gm_tau_s > 0) */
    float gm_tau_s;      /* its correlation time, s, from the newest fused sample (0: off) */
    float gm_var[3];     /* its stationary variance per axis, m^2 */
    float a_del[3];      /* NED acceleration over the last delayed slot, m/s^2 */
    float P[ST3M_NAV_N * ST3M_NAV_N];
    uint32_t t_us;       /* filter clock at the newest IMU sample */
    uint32_t t_del_us;   /* filter clock of the delayed state */
    bool aligned;        /* attitude initialised from the first slot */
    bool pos_valid;      /* a position sample has been fused */
    bool baro_valid;     /* the baro offset has been set from a baro sample */
    /* IMU slot being accumulated */
    st3m_nav_slot_t acc;
    float acc_q[4];      /* rotation of the slot so far (slot start -> now) */
    uint32_t acc_us;     /* its length, us */
    /* ring of complete slots, oldest at head */
    st3m_nav_slot_t ring[ST3M_NAV_BUF_SLOTS];
    uint32_t ring_end_us[ST3M_NAV_BUF_SLOTS];
    int ring_head;
    int ring_count;
    st3m_nav_meas_t queue[ST3M_NAV_MEAS_QUEUE];
    int queue_count;
    /* diagnostics */
    float nis_pos;       /* NIS of the last position sample (3 DOF) */
    float nis_vel;       /* ... and velocity sample */
    uint32_t n_fused_pos, n_fused_vel;
    uint32_t n_rej_pos, n_rej_vel; /* gated out */
    uint32_t n_late;     /* older than the horizon, dropped */
    uint32_t n_full;     /* queue full, dropped */
    uint32_t n_bad_input;
    uint32_t n_resets;   /* non-finite state or P: filter reset */
    float nis_baro, nis_rng;          /* NIS of the last baro / range sample (1 DOF) */
    uint32_t n_fused_baro, n_fused_rng;
    uint32_t n_rej_baro, n_rej_rng;   /* gated out (range: or tilted beyond ST3M_NAV_RNG_COS_MIN) */
    uint32_t n_rng_resets;            /* height reset to the range finder */
    uint32_t n_fused_hgt, n_rej_hgt;  /* direct height samples */
    uint32_t rej_run_baro, rej_run_rng; /* rejections in a row */
} st3m_nav_t;

/* Defaults matching the MPU-6050 class IMU of st3m_vehicle_config.h. */
void st3m_nav_default_config(st3m_nav_config_t *cfg);

void st3m_nav_init(st3m_nav_t *nav, const st3m_nav_config_t *cfg);

/* One IMU sample: accel (specific force) m/s^2 and gyro rad/s, body FRD,
 * dt in s since the previous sample (clamped to 0..ST3M_NAV_DT_MAX_S).
 * Runs the delayed filter whenever a slot leaves the horizon. Returns false
 * (nothing changed) on non-finite input. */
bool st3m_nav_predict(st3m_nav_t *nav, const float accel_frd[3], const float gyro_frd[3], float dt);

/* A position sample, NED m, with per-axis 1-sigma (m), measured at
 * t_meas_us, given now_us (both the caller's u32 clock). Queued and fused
 * when the horizon reaches it. Returns false if refused: non-finite, sigma
 * <= 0, older than the horizon, or the queue is full (each counted). */
bool st3m_nav_fuse_pos(st3m_nav_t *nav, const float pos_ned[3], const float sigma[3],
                       uint32_t t_meas_us, uint32_t now_us);

/* A position sample whose error is correlated over corr_time_s (s, first-order
 * Gauss-Markov; 0 is white, as st3m_nav_fuse_pos): sigma is the error's
 * stationary 1-sigma, as the source reports it. Refused (counted as bad
 * input) if corr_time_s is not finite, < 0 or > ST3M_NAV_GM_TAU_MAX_S. */
bool st3m_nav_fuse_pos_corr(st3m_nav_t *nav, const float pos_ned[3], const float sigma[3],
                            float corr_time_s, uint32_t t_meas_us, uint32_t now_us);

/* The same for a velocity sample, NED m/s. */
bool st3m_nav_fuse_vel(st3m_nav_t *nav, const float vel_ned[3], const float sigma[3],
                       uint32_t t_meas_us, uint32_t now_us);

/* A barometer sample: altitude up above the baro's reference, m, 1-sigma m. */
bool st3m_nav_fuse_baro(st3m_nav_t *nav, float alt_m, float sigma_m, uint32_t t_meas_us, uint32_t now_us);

/* A direct height sample, NED down m (e.g. resting on the ground at the
 * take-off point: 0), 1-sigma m: the height reference. */
bool st3m_nav_fuse_height(st3m_nav_t *nav, float pos_d_m, float sigma_m, uint32_t t_meas_us, uint32_t now_us);

/* A downward range finder sample: slant range to the ground, m, 1-sigma m
 * (only valid readings: the caller drops out-of-range ones). */
bool st3m_nav_fuse_range(st3m_nav_t *nav, float range_m, float sigma_m, uint32_t t_meas_us,
                         uint32_t now_us);

/* The state at the newest IMU sample: the delayed state replayed through
 * the buffered slots. */
void st3m_nav_output(const st3m_nav_t *nav, st3m_nav_output_t *out);

/* The delayed state as 20 floats: p[3], v[3], q[4], ba[3], bg[3], bb, bp[3]. */
void st3m_nav_get_state(const st3m_nav_t *nav, float x[20]);

/* Diagnostics as 20 floats: nis_pos, nis_vel, then the counters n_fused_pos,
 * n_fused_vel, n_rej_pos, n_rej_vel, n_late, n_full, n_bad_input, n_resets;
 * then nis_baro, nis_rng, n_fused_baro, n_fused_rng, n_rej_baro, n_rej_rng,
 * n_rng_resets, baro_valid (0 / 1), n_fused_hgt, n_rej_hgt. */
void st3m_nav_get_diag(const st3m_nav_t *nav, float d[20]);

/* The covariance P of the delayed state, row-major 19 x 19. */
void st3m_nav_get_cov(const st3m_nav_t *nav, float P[ST3M_NAV_N * ST3M_NAV_N]);

/* sizeof(st3m_nav_t): host bindings allocate it as opaque bytes. */
uint32_t st3m_nav_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_NAV_H */
