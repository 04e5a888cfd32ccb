#include "st3m_ahrs.h"

#include <math.h>

static int st3m_finite3_(const float v[3]);
static void st3m_quat_normalise_(float q[4]);

static int st3m_finite3_(const float v[3])
{
    return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]);
}

static void st3m_quat_normalise_(float q[4])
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

void st3m_ahrs_init(st3m_ahrs_t *a, float kp, float ki)
{
    a->q[0] = 1.0f;
    a->q[1] = a->q[2] = a->q[3] = 0.0f;
    a->bias[0] = a->bias[1] = a->bias[2] = 0.0f;
    a->kp = kp;
    a->ki = ki;
    a->initialised = false;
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
    st3m_quat_normalise_(q);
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
    float fn;
    float *q = a->q;
    float qw, qx, qy, qz;

    if (!st3m_finite3_(accel) || !st3m_finite3_(gyro) || !isfinite(dt)) {
        return false;
    }
    if (dt < 0.0f) {
        dt = 0.0f;
    } else if (dt > 0.05f) {
        dt = 0.05f;
    }
    fn = sqrtf(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2]);

    if (!a->initialised) {
        if (fn > 0.5f * ST3M_GRAVITY && fn < 1.5f * ST3M_GRAVITY) {
            /* measured "down" in the body frame is -f / |f| */
            float dx = -accel[0] / fn, dy = -accel[1] / fn, dz = -accel[2] / fn;
            st3m_quat_from_euler(atan2f(dy, dz), atan2f(-dx, sqrtf(dy * dy + dz * dz)), 0.0f, q);
            a->initialised = true;
        }
        return true;
    }

    w[0] = gyro[0];
    w[1] = gyro[1];
    w[2] = gyro[2];
    if (fn > 0.5f * ST3M_GRAVITY && fn < 1.5f * ST3M_GRAVITY) {
        /* d: measured down; v: estimated down = third row of R(q) */
        float dx = -accel[0] / fn, dy = -accel[1] / fn, dz = -accel[2] / fn;
        float vx = 2.0f * (q[1] * q[3] - q[0] * q[2]);
        float vy = 2.0f * (q[2] * q[3] + q[0] * q[1]);
        float vz = 1.0f - 2.0f * (q[1] * q[1] + q[2] * q[2]);
        /* e = d x v rotates the estimate's v towards d */
        float ex = dy * vz - dz * vy;
        float ey = dz * vx - dx * vz;
        float ez = dx * vy - dy * vx;
        if (a->ki > 0.0f) {
            a->bias[0] += a->ki * ex * dt;
            a->bias[1] += a->ki * ey * dt;
            a->bias[2] += a->ki * ez * dt;
        }
        w[0] += a->kp * ex + a->bias[0];
        w[1] += a->kp * ey + a->bias[1];
        w[2] += a->kp * ez + a->bias[2];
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
    st3m_quat_normalise_(q);
    return true;
}
