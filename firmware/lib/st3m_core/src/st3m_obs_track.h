/* st3m_obs_track: the track controller's observation (v2) built on board, the C mirror of
 * python/st3m/envs/observation.py (TrackMemory, track_update, build_observation_track,
 * OBS2_LAYOUT "st3m-obs-v2").
 *
 * 32 floats, everything that depends on heading seen from the yaw frame psi
 * (Rpsi^T: (x, y, z) -> (c x + s y, -s x + c y, z)), sc_c(x) = c tanh(x / c):
 *
 *   0:3   Rpsi^T R[:,0]               3:6   Rpsi^T R[:,2]
 *   6:9   0.25 sc30(v_body)           9:12  sc10(omega_body)
 *   12:15 0.25 sc10(Rpsi^T (p_ref - p))
 *   15:18 0.1 sc30(Rpsi^T v_ref)      18:21 0.25 sc10(Rpsi^T (v_ref - v))
 *   21:24 0.25 sc10(Rpsi^T a_ref)     24:27 0.5 Rpsi^T I
 *   27:32 the previous action in [-1, 1]
 *
 * The memory (st3m_obs_track_mem_t) is part of the builder, as in Python: the
 * last reference position, the reference velocity and acceleration (low-passed,
 * clipped differences of the reference positions given each tick), the heading
 * psi (turns towards the reference's horizontal velocity above 1 m/s, at the
 * full rate above 3 m/s, held below) and the bounded error integral
 * I += dt clip(p_ref - p, +-1 m), clipped to +-2 m s. Update it once per
 * control tick with that tick's reference and position (st3m_obs_track_update),
 * then build (st3m_obs_track_build, which only reads it).
 *
 * Computed in double and rounded once to float, as the Python does;
 * tests/test_firmware_obs_track.py holds the memory and the observation equal
 * to the Python builder's on random sequences through the host build.
 * Plain C99, no globals, no heap; time is the argument dt.
 */
#ifndef ST3M_OBS_TRACK_H
#define ST3M_OBS_TRACK_H

#include <stdbool.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_OBS_TRACK_DIM 32
#define ST3M_OBS_TRACK_LAYOUT                                                                      \
    "st3m-obs-v2:yaw(psi);Rpsi^T R[:,0](3),Rpsi^T R[:,2](3),0.25*sc30(v_body)(3),sc10(omega_body)(3)," \
    "0.25*sc10(p_ref-p)(3),0.1*sc30(v_ref)(3),0.25*sc10(v_ref-v)(3),0.25*sc10(a_ref)(3),"            \
    "0.5*I(3),prev_action(5);mem:v_ref=lp(d p_ref/dt,0.05s,clip20),a_ref=lp(d v_ref/dt,0.1s,clip10),"  \
    "psi->atan2(v_ref) above 1-3m/s tau0.3s,I+=dt*clip(e,1) clip2"

/* The memory's constants (observation.py: VREF_CLIP ... I_MAX). */
#define ST3M_OBS_TRACK_VREF_CLIP 20.0    /* m/s per axis */
#define ST3M_OBS_TRACK_AREF_CLIP 10.0    /* m/s^2 per axis */
#define ST3M_OBS_TRACK_TAU_V 0.05        /* s, low-pass of the reference velocity */
#define ST3M_OBS_TRACK_TAU_A 0.10        /* s, low-pass of the reference acceleration */
#define ST3M_OBS_TRACK_PSI_SPEED_LO 1.0  /* m/s: below this the heading holds */
#define ST3M_OBS_TRACK_PSI_SPEED_HI 3.0  /* m/s: above this it follows at its full rate */
#define ST3M_OBS_TRACK_TAU_PSI 0.3       /* s */
#define ST3M_OBS_TRACK_I_ERR_CLIP 1.0    /* m per axis, the error the integral sees */
#define ST3M_OBS_TRACK_I_MAX 2.0         /* m s per axis */

/* TrackMemory for one vehicle (NED). */
typedef struct {
    double ref[3];      /* m, the last reference position */
    double v[3];        /* m/s, reference velocity */
    double a[3];        /* m/s^2, reference acceleration */
    double psi;         /* rad, heading of the yaw frame */
    double integral[3]; /* m s, the bounded error integral */
} st3m_obs_track_mem_t;

/* ST3M_OBS_TRACK_LAYOUT, for bindings and a check against the policy's layout. */
const char *st3m_obs_track_layout(void);

/* TrackMemory.reset: reference position (m), heading (rad) and the reference's velocity
 * (m/s, NULL: at rest); acceleration and integral zero. */
void st3m_obs_track_reset(st3m_obs_track_mem_t *m, const float ref[3], float psi, const float v_ref[3]);

/* track_update: one tick of dt s (> 0; double, as the Python's 0.01) with this tick's reference ref and the vehicle's
 * position pos (m NED). */
void st3m_obs_track_update(st3m_obs_track_mem_t *m, const float ref[3], const float pos[3], double dt);

/* build_observation_track for one sample: quat (w x y z, unit, body -> NED), v_body m/s,
 * omega_body rad/s, pos m NED, prev_action in [-1, 1] -> obs[ST3M_OBS_TRACK_DIM]. */
void st3m_obs_track_build(const st3m_obs_track_mem_t *m, const float quat[4], const float v_body[3],
                          const float omega_body[3], const float pos[3], const float prev_action[5],
                          float obs[ST3M_OBS_TRACK_DIM]);

/* sizeof(st3m_obs_track_mem_t), for host bindings. */
unsigned st3m_obs_track_mem_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_OBS_TRACK_H */
