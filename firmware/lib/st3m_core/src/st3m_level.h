/* st3m_level: the failsafe attitude loop. Levels the airframe (roll = pitch
 * = 0) with a PD law on the AHRS attitude and the gyro rates, mixed onto the
 * three rotors around a base throttle (hover in FAILSAFE_HOLD, descent in
 * FAILSAFE_DESCEND). Tilts stay at their hover position, so yaw is left
 * free. Rotor 1 is the front lift rotor (x = +l1), rotor 2 the right rear
 * (y = +l3), rotor 3 the left rear (y = -l3); body FRD.
 *
 * Mixer (keeps the first-order total thrust):
 *   u_roll  = -(kp_roll  * roll  + kd_roll  * p)     [throttle]
 *   u_pitch = -(kp_pitch * pitch + kd_pitch * q)     [throttle]
 *   t1 = base + u_pitch
 *   t2 = base - u_pitch / 2 - u_roll / 2
 *   t3 = base - u_pitch / 2 + u_roll / 2
 * each correction clamped to +-max_correction, each throttle to 0..1.
 */
#ifndef ST3M_LEVEL_H
#define ST3M_LEVEL_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    float kp_roll;        /* throttle per rad   */
    float kd_roll;        /* throttle per rad/s */
    float kp_pitch;
    float kd_pitch;
    float max_correction; /* throttle */
} st3m_level_gains_t;

/* throttle[3] from the base throttle, the attitude (rad) and body rates
 * (rad/s: p, q, r). `attitude_ok` = 0 (IMU fault): all three at base. */
void st3m_level_mix(const st3m_level_gains_t *g, float base, float roll, float pitch,
                    const float rates[3], int attitude_ok, float throttle[3]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_LEVEL_H */
