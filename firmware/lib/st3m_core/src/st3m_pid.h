/* st3m_pid: the dual-loop PID baseline on board (python/st3m/control/pid.py, one vehicle).
 *
 * A C port of DualLoopPID, bound to it by a parity test (tests/test_firmware_pid.py):
 *
 *   - outer loop: three position PIDs (north, east, down) with integrators
 *     (each integral term at most ST3M_PID_I_ACC_MAX m/s^2), derivative on the
 *     measured velocity with the target's velocity fed forward (the target's
 *     filtered difference, ST3M_PID_TV_TAU_S), the horizontal demand limited to
 *     acc_xy_max_m_s2 and the vertical one to -0.8 g .. 0.6 g;
 *   - the transition schedule: beta, a smoothstep of the north speed from
 *     v_trans_lo_m_s to v_trans_hi_m_s, blends the multicopter pitch (point
 *     the thrust) into the cruise pitch; the forward force the pitch does not
 *     give goes to the rotor tilt (gamma = alpha_f + theta, within gamma_max);
 *   - the inner loop: the geometric attitude error on SO(3) with integrators
 *     (+-ST3M_PID_I_ATT_MAX rad s) and rate damping, times the inertia plus the
 *     gyroscopic term, gives the body moments; yaw is held north;
 *   - the tilt-aware mixer (python/st3m/control/mixer.py) gives the three
 *     throttles and two tilts, plus the hover-trim feed-forward (trim_corr_*:
 *     the trim command minus the mixer's output at m g and zero moments);
 *   - the land detector (python/st3m/control/land.py): a target and a vehicle
 *     both within landed_height_m above the ground (NED z = 0), slower than
 *     ST3M_PID_LAND_SLOW_M_S, the target not climbing: the motors idle at the
 *     trim tilt and the integrators are cleared.
 *
 * Gains and geometry (st3m_pid_config_t) come from ONE truth: pid_gains.toml
 * and the vehicle file, through python/st3m/firmware/pid_header.py, which
 * writes st3m_pid_config.h (st3m_pid_default_config) and fills the same struct
 * for the host build. Arithmetic is float32 (the Cortex-M7's FPU).
 * Plain C99, no globals, no heap; the control period is an argument.
 */
#ifndef ST3M_PID_H
#define ST3M_PID_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_PID_TV_TAU_S 0.05f      /* s, time constant of the target-velocity filter */
#define ST3M_PID_TV_MAX_M_S 30.0f    /* m/s, the target's raw difference is clipped to this */
#define ST3M_PID_I_ACC_MAX 2.0f      /* m/s^2, the largest integral term of a position loop */
#define ST3M_PID_I_ATT_MAX 0.3f      /* rad s, the attitude integrators' limit */
#define ST3M_PID_LAND_SLOW_M_S 0.5f  /* landed: the vehicle slower than this */
#define ST3M_PID_LAND_CLIMB_M_S 0.05f /* landed: the target not rising faster than this */

/* Gains (names and units of pid_gains.toml [gains]) and the vehicle's constants. All float. */
typedef struct {
    float pos_xy_kp;        /* 1/s^2: m/s^2 per m */
    float pos_xy_ki;        /* 1/s^3 */
    float pos_xy_kd;        /* 1/s: m/s^2 per m/s */
    float pos_z_kp;         /* 1/s^2 */
    float pos_z_ki;         /* 1/s^3 */
    float pos_z_kd;         /* 1/s */
    float vel_ff;           /* fraction of the target's velocity fed forward */
    float att_rp_kp;        /* 1/s^2: rad/s^2 per rad */
    float att_rp_ki;        /* 1/s^3 */
    float att_rp_kd;        /* 1/s */
    float att_yaw_kp;       /* 1/s^2 */
    float att_yaw_ki;       /* 1/s^3 */
    float att_yaw_kd;       /* 1/s */
    float tilt_max_deg;     /* largest roll / pitch reference, deg */
    float acc_xy_max_m_s2;  /* largest horizontal acceleration demand */
    float v_trans_lo_m_s;   /* the blend to fixed-wing style starts at this north speed */
    float v_trans_hi_m_s;   /* and is complete at this one (> v_trans_lo_m_s) */
    float cruise_pitch_deg; /* body pitch held in fixed-wing style, deg */
    float gravity_m_s2;     /* g */
    float mass_kg;          /* nominal mass */
    float ixx_kgm2;         /* nominal inertia, body axes */
    float iyy_kgm2;
    float izz_kgm2;
    float gamma_max_rad;    /* largest thrust-direction tilt (MixerGeometry.gamma_max) */
    float l1_m;             /* mixer geometry (MixerGeometry / geo_array) */
    float l2_m;
    float l3_m;
    float c_m;              /* K_M / K_F, m */
    float spin_1;           /* rotor spins, +-1 */
    float spin_2;
    float spin_3;
    float thrust_max_n;     /* one rotor's thrust at omega_max */
    float mu_min_rad;       /* tilt travel */
    float mu_max_rad;
    float max_delta_rad;    /* largest differential tilt */
    float trim_corr_1;      /* hover-trim feed-forward: trim command minus mix(m g, 0, 0) */
    float trim_corr_2;
    float trim_corr_3;
    float trim_corr_4;      /* rad */
    float trim_corr_5;      /* rad */
    float idle_tilt_1_rad;  /* tilts while landed: the trim's */
    float idle_tilt_2_rad;
    float landed_height_m;  /* gear height plus the land detector's margin, m */
} st3m_pid_config_t;

#define ST3M_PID_CONFIG_FLOATS 43u /* the number of floats in st3m_pid_config_t */

/* The controller's memory. */
typedef struct {
    float i_pos[3];       /* position integrators, m s (NED) */
    float i_att[3];       /* attitude integrators, rad s (body) */
    float v_target[3];    /* filtered target velocity, m/s NED */
    float prev_target[3]; /* the previous call's target, m NED */
    bool has_prev;
} st3m_pid_t;

/* What the PID sees of the vehicle. */
typedef struct {
    float pos[3];   /* m NED */
    float vel[3];   /* m/s NED */
    float q[4];     /* attitude w x y z, body (FRD) -> NED, unit */
    float omega[3]; /* body rates, rad/s */
} st3m_pid_state_t;

/* The generated config (st3m_pid_config.h: the shipped vehicle and pid_gains.toml). */
void st3m_pid_default_config(st3m_pid_config_t *c);

/* Every field finite, gains >= 0, the transition speeds ordered, mass, inertia, arms and
 * thrust > 0, the tilt travel ordered; false otherwise. */
bool st3m_pid_config_valid(const st3m_pid_config_t *c);

/* A fresh flight: integrators and the target's history cleared. */
void st3m_pid_reset(st3m_pid_t *p);

/* One control period of dt_s (> 0, the period the gains were tuned for: 0.01 s): writes
 * out[0..2] throttles 0..1 and out[3..4] tilts (rad, within the travel) and *landed.
 * False (nothing changed, out untouched) when an input is not finite or dt_s <= 0,
 * or when the output would not be finite (then the state is restored). */
bool st3m_pid_step(st3m_pid_t *p, const st3m_pid_config_t *c, const st3m_pid_state_t *s, const float target[3],
                   float dt_s, float out[5], bool *landed);

/* sizeof(st3m_pid_t) (which 0) and sizeof(st3m_pid_config_t) (which 1), for host bindings. */
uint32_t st3m_pid_sizeof(int which);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_PID_H */
