#include "st3m_ahrs.h"

#include <math.h>

static int st3m_finite3_(const float v[3]);
static float st3m_fade_(float x, float full, float zero);
static float st3m_clampf_(float x, float lim);

#define ST3M_AHRS_DEG_ 0.0174532925f

static int st3m_finite3_(const float v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

void st3m_quat_normalise(float q[4])
{
    float n = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 1e-6f) || !isfinite(n)) {
        q[0] = 1.0f;
        q[1] = q[2] = q[3] = 0.0f;
        return;
    }
    q[0] /= n;
    q[1] /= n;
    q[2] /= n;
    q[3] /= n;
    if (q[0] < 0.0f) { /* keep w >= 0: one representative of +-q */
        q[0] = -q[0];
        q[1] = -q[1];
        q[2] = -q[2];
        q[3] = -q[3];
    }
}

/* 1 for x <= full, 0 for x >= zero, linear between */
static float st3m_fade_(float x, float full, float zero)
{
    if (x <= full) {
        return 1.0f;
    }
    if (x >= zero) {
        return 0.0f;
    }
    return (zero - x) / (zero - full);
}

static float st3m_clampf_(float x, float lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

void st3m_ahrs_init(st3m_ahrs_t *a, float kp, float ki)
{
    a->q[0] = 1.0f;
    a->q[1] = a->q[2] = a->q[3] = 0.0f;
    a->bias[0] = a->bias[1] = a->bias[2] = 0.0f;
    a->kp = kp;
    a->ki = ki;
    a->initialised = false;
    a->aligning = false;
    a->recovering = false;
    a->reject_s = 0.0f;
    a->acc_weight = 0.0f;
    a->still_s = a->moving_s = 0.0f;
    a->f_lpf[0] = a->f_lpf[1] = a->f_lpf[2] = 0.0f;
}

void st3m_quat_from_euler(float roll, float pitch, float yaw, float q[4])
{
    float cr = cosf(0.5f * roll), sr = sinf(0.5f * roll);
    float cp = cosf(0.5f * pitch), sp = sinf(0.5f * pitch);
    float cy = cosf(0.5f * yaw), sy = sinf(0.5f * yaw);
    q[0] = cr * cp * cy + sr * sp * sy;
    q[1] = sr * cp * cy - cr * sp * sy;
    q[2] = cr * sp * cy + sr * cp * sy;
    q[3] = cr * cp * sy - sr * sp * cy;
    st3m_quat_normalise(q);
}

void st3m_ahrs_euler(const st3m_ahrs_t *a, float *roll, float *pitch, float *yaw)
{
    const float w = a->q[0], x = a->q[1], y = a->q[2], z = a->q[3];
    float s = 2.0f * (w * y - x * z);
    if (s > 1.0f) {
        s = 1.0f;
    } else if (s < -1.0f) {
        s = -1.0f;
    }
    *roll = atan2f(2.0f * (w * x + y * z), 1.0f - 2.0f * (x * x + y * y));
    *pitch = asinf(s);
    *yaw = atan2f(2.0f * (w * z + x * y), 1.0f - 2.0f * (y * y + z * z));
}

bool st3m_ahrs_update(st3m_ahrs_t *a, const float accel[3], const float gyro[3], float dt)
{
    float w[3];
    float fn, dev, wn, weight = 0.0f;
    float kp = a->kp, ki = a->ki;
    float *q = a->q;
    float qw, qx, qy, qz;
    int k;
    bool at_rest;

    if (!st3m_finite3_(accel) || !st3m_finite3_(gyro) || !isfinite(dt)) {
        return false;
    }
    if (dt < 0.0f) {
        dt = 0.0f;
    } else if (dt > 0.05f) {
        dt = 0.05f;
    }
    fn = sqrtf(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]);
    dev = fabsf(fn / ST3M_GRAVITY - 1.0f);

    if (!a->initialised) {
        if (fn > 0.5f * ST3M_GRAVITY && fn < 1.5f * ST3M_GRAVITY) {
            /* measured "down" in the body frame is -f / |f| */
            float dx = -accel[0] / fn, dy = -accel[1] / fn, dz = -accel[2] / fn;
            st3m_quat_from_euler(atan2f(dy, dz), atan2f(-dx, sqrtf(dy * dy + dz * dz)), 0.0f, q);
            a->initialised = true;
            a->aligning = true;
            a->recovering = false;
            a->reject_s = 0.0f;
            a->still_s = a->moving_s = 0.0f;
            for (k = 0; k < 3; ++k) {
                a->f_lpf[k] = accel[k];
            }
        }
        return true;
    }

    /* at rest: no rotation, |f| near g and f steady (within ST3M_AHRS_STILL_ACC_M_S2
     * of its low-pass), for ST3M_AHRS_STILL_S; the initial alignment ends for good
     * once the vehicle has not been at rest for ST3M_AHRS_MOVED_S in a row */
    {
        float c = dt / (ST3M_AHRS_STILL_LPF_S + dt), dd = 0.0f;
        for (k = 0; k < 3; ++k) {
            float d = accel[k] - a->f_lpf[k];
            dd += d * d;
            a->f_lpf[k] += c * d;
        }
        if (sqrtf(gyro[0] * gyro[0] + gyro[1] * gyro[1] + gyro[2] * gyro[2]) < ST3M_AHRS_STILL_GYRO_RAD_S &&
            dev < ST3M_AHRS_STILL_NORM && dd < ST3M_AHRS_STILL_ACC_M_S2 * ST3M_AHRS_STILL_ACC_M_S2) {
            a->still_s += dt;
            a->moving_s = 0.0f;
        } else {
            a->still_s = 0.0f;
            a->moving_s += dt;
            if (a->moving_s >= ST3M_AHRS_MOVED_S) {
                a->aligning = false;
            }
        }
    }
    at_rest = a->aligning && a->still_s >= ST3M_AHRS_STILL_S;
    if (at_rest) {
        kp = kp > 0.0f && kp < ST3M_AHRS_KP_ALIGN ? ST3M_AHRS_KP_ALIGN : kp; /* kp = 0: gyro only */
        if (ki > 0.0f) { /* not rotating: the gyro reads its bias (the integral is -bias) */
            float cb = dt / (ST3M_AHRS_BIAS_REST_S + dt);
            for (k = 0; k < 3; ++k) {
                a->bias[k] = st3m_clampf_(a->bias[k] + cb * (-gyro[k] - a->bias[k]), ST3M_AHRS_BIAS_MAX_RAD_S);
            }
        }
    }

    w[0] = gyro[0];
    w[1] = gyro[1];
    w[2] = gyro[2];
    wn = st3m_fade_(dev, ST3M_AHRS_NORM_FULL, ST3M_AHRS_NORM_ZERO);
    if (wn > 0.0f) { /* so |f| >= 0.8 g */
        /* d: measured down; v: estimated down = third row of R(q) */
        float dx = -accel[0] / fn, dy = -accel[1] / fn, dz = -accel[2] / fn;
        float vx = 2.0f * (q[1] * q[3] - q[0] * q[2]);
        float vy = 2.0f * (q[2] * q[3] + q[0] * q[1]);
        float vz = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);
        /* e = d x v rotates the estimate's v towards d; |e| = sin(angle) */
        float ex = dy * vz - dz * vy;
        float ey = dz * vx - dx * vz;
        float ez = dx * vy - dy * vx;
        float angle = atan2f(sqrtf(ex * ex + ey * ey + ez * ez), dx * vx + dy * vy + dz * vz);
        float wi = st3m_fade_(angle, ST3M_AHRS_INNOV_FULL_DEG * ST3M_AHRS_DEG_,
                              ST3M_AHRS_INNOV_ZERO_DEG * ST3M_AHRS_DEG_);
        if (at_rest) {
            wi = 1.0f;
            a->reject_s = 0.0f;
        } else if (a->recovering) {
            if (angle <= ST3M_AHRS_INNOV_FULL_DEG * ST3M_AHRS_DEG_) {
                a->recovering = false;
                a->reject_s = 0.0f;
            }
            wi = 1.0f;
        } else if (wn >= 1.0f) { /* a trusted norm: count how long its direction is rejected */
            if (wi < 1.0f) {
                a->reject_s += dt;
                if (a->reject_s >= ST3M_AHRS_RECOVERY_S) {
                    a->recovering = true;
                    wi = 1.0f;
                }
            } else {
                a->reject_s = 0.0f;
            }
        }
        weight = wn * wi;
        if (weight >= 1.0f && ki > 0.0f && !a->recovering && !at_rest) { /* learn the bias only on full trust */
            a->bias[0] = st3m_clampf_(a->bias[0] + ki * ex * dt, ST3M_AHRS_BIAS_MAX_RAD_S);
            a->bias[1] = st3m_clampf_(a->bias[1] + ki * ey * dt, ST3M_AHRS_BIAS_MAX_RAD_S);
            a->bias[2] = st3m_clampf_(a->bias[2] + ki * ez * dt, ST3M_AHRS_BIAS_MAX_RAD_S);
        }
        w[0] += kp * weight * ex;
        w[1] += kp * weight * ey;
        w[2] += kp * weight * ez;
    }
    a->acc_weight = weight;
    for (k = 0; k < 3; ++k) {
        w[k] += a->bias[k]; /* the learnt bias applies whether or not the accel is used */
    }
    /* q_dot = 0.5 q (x) (0, w) */
    qw = q[0];
    qx = q[1];
    qy = q[2];
    qz = q[3];
    q[0] += 0.5f * dt * (-qx * w[0] - qy * w[1] - qz * w[2]);
    q[1] += 0.5f * dt * (qw * w[0] + qy * w[2] - qz * w[1]);
    q[2] += 0.5f * dt * (qw * w[1] - qx * w[2] + qz * w[0]);
    q[3] += 0.5f * dt * (qw * w[2] + qx * w[1] - qy * w[0]);
    st3m_quat_normalise(q);
    return true;
}
