/* st3m_nav: the IMU + delayed position/velocity filter, clock stepped by
 * hand (1 kHz IMU). Truth is a level vehicle (static or at constant
 * velocity); the IMU reads -g plus its biases plus seeded noise. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_nav.h"

#define IMU_US 1000u

typedef struct {
    uint32_t s;
} rng_t;

/* uniform (0, 1), LCG (Numerical Recipes) */
static float rng_u(rng_t *r)
{
    r->s = r->s * 1664525u + 1013904223u;
    return ((float)(r->s >> 8) + 0.5f) / 16777216.0f;
}

/* standard normal, Box-Muller */
static float rng_n(rng_t *r)
{
    float u1 = rng_u(r), u2 = rng_u(r);
    return sqrtf(-2.0f * logf(u1)) * cosf(6.2831853f * u2);
}

typedef struct {
    float v[3];        /* truth velocity NED, constant */
    float ba[3];       /* accelerometer bias */
    float bg[3];       /* gyro bias */
    float imu_sigma;   /* per-sample accel noise, m/s^2 (gyro: /100 rad/s) */
    float pos_sigma;   /* position sample noise, m */
    float vel_sigma;   /* velocity sample noise, m/s (0: no velocity samples) */
    uint32_t delay_us; /* true sample age */
    uint32_t period_us; /* sample period */
    float stated_sigma; /* sigma told to the filter */
    bool claim_fresh;  /* tell the filter age 0 (to show the delay matters) */
} run_t;

/* fly `seconds` from the origin; returns the final output's position error */
static float fly(st3m_nav_t *nav, const run_t *r, float seconds, uint32_t *t_us, rng_t *g)
{
    uint32_t n = (uint32_t)(seconds * 1e6f) / IMU_US, i;
    st3m_nav_output_t o;
    float err = 0.0f;
    int k;
    for (i = 0; i < n; ++i) {
        float a[3], w[3];
        *t_us += IMU_US;
        for (k = 0; k < 3; ++k) {
            a[k] = r->ba[k] + r->imu_sigma * rng_n(g);
            w[k] = r->bg[k] + 0.01f * r->imu_sigma * rng_n(g);
        }
        a[2] += -ST3M_GRAVITY;
        FW_CHECK(st3m_nav_predict(nav, a, w, 1e-3f));
        if (*t_us % r->period_us == 0 && *t_us > r->delay_us) {
            uint32_t tm = *t_us - r->delay_us;
            float tsec = (float)tm * 1e-6f, z[3], s3[3];
            for (k = 0; k < 3; ++k) {
                z[k] = r->v[k] * tsec + r->pos_sigma * rng_n(g);
                s3[k] = r->stated_sigma;
            }
            st3m_nav_fuse_pos(nav, z, s3, r->claim_fresh ? *t_us : tm, *t_us);
            if (r->vel_sigma > 0.0f) {
                for (k = 0; k < 3; ++k) {
                    z[k] = r->v[k] + r->vel_sigma * rng_n(g);
                    s3[k] = 2.0f * r->vel_sigma;
                }
                st3m_nav_fuse_vel(nav, z, s3, r->claim_fresh ? *t_us : tm, *t_us);
            }
        }
    }
    st3m_nav_output(nav, &o);
    for (k = 0; k < 3; ++k) {
        float e = o.p[k] - r->v[k] * (float)*t_us * 1e-6f;
        err += e * e;
    }
    return sqrtf(err);
}

static run_t base_run(void)
{
    run_t r;
    memset(&r, 0, sizeof r);
    r.imu_sigma = 0.05f;
    r.pos_sigma = 0.3f;
    r.stated_sigma = 0.3f;
    r.period_us = 100000u;
    return r;
}

static void test_static_convergence(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    run_t r = base_run();
    rng_t g = {1u};
    uint32_t t = 0;
    st3m_nav_output_t o;
    float err;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    FW_CHECK(!nav.pos_valid);
    err = fly(&nav, &r, 30.0f, &t, &g);
    st3m_nav_output(&nav, &o);
    FW_CHECK(nav.aligned && nav.pos_valid);
    FW_CHECK(err < 0.25f);
    FW_CHECK(fabsf(o.v[0]) < 0.05f && fabsf(o.v[1]) < 0.05f && fabsf(o.v[2]) < 0.05f);
    FW_CHECK(fabsf(o.q[1]) < 0.005f && fabsf(o.q[2]) < 0.005f); /* level within 0.6 deg */
    /* the reported position sigma is below the sample's */
    FW_CHECK(nav.P[0] < 0.3f * 0.3f && nav.P[0] > 0.0f);
    FW_CHECK(nav.P[2 * ST3M_NAV_N + 2] < 0.3f * 0.3f);
    FW_CHECK(nav.n_fused_pos >= 290u);
    FW_CHECK(nav.n_rej_pos == 0u);
    FW_CHECK(nav.n_resets == 0u && nav.n_late == 0u);
    FW_CHECK(isfinite(nav.nis_pos) && nav.nis_pos >= 0.0f);
    /* P symmetric */
    FW_CHECK(nav.P[1 * ST3M_NAV_N + 4] == nav.P[4 * ST3M_NAV_N + 1]);
}

/* 10 m/s, samples 100 ms old: the output at the newest IMU sample is right
 * only if the age is used; telling the filter the samples are fresh leaves
 * it a metre behind (v * delay). */
static void test_constant_velocity_delayed(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    run_t r = base_run();
    rng_t g = {7u};
    uint32_t t = 0;
    float err_ok, err_fresh;
    st3m_nav_output_t o;
    r.v[0] = 10.0f;
    r.v[1] = -3.0f;
    r.pos_sigma = 0.02f;
    r.stated_sigma = 0.05f;
    r.vel_sigma = 0.05f;
    r.delay_us = 100000u;
    st3m_nav_default_config(&c);
    c.sigma_vel0 = 12.0f; /* starts at 0 while the truth moves at 10.4 m/s */
    st3m_nav_init(&nav, &c);
    err_ok = fly(&nav, &r, 20.0f, &t, &g);
    st3m_nav_output(&nav, &o);
    FW_CHECK(err_ok < 0.08f);
    FW_CHECK_NEAR(o.v[0], 10.0, 0.05);
    FW_CHECK_NEAR(o.v[1], -3.0, 0.05);
    FW_CHECK(nav.n_late == 0u && nav.n_resets == 0u);

    r.claim_fresh = true;
    g.s = 7u;
    t = 0;
    st3m_nav_init(&nav, &c);
    err_fresh = fly(&nav, &r, 20.0f, &t, &g);
    FW_CHECK(err_fresh > 0.7f);
    FW_CHECK(err_fresh > 8.0f * err_ok);
    printf("  constant velocity, 100 ms delay: output error %.3f m (age used), %.3f m (age ignored)\n",
           (double)err_ok, (double)err_fresh);
}

/* at rest, position and velocity at 10 Hz: the vertical accelerometer bias
 * and the roll/pitch gyro biases are observable and learnt */
static void test_bias_estimation(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    run_t r = base_run();
    rng_t g = {11u};
    uint32_t t = 0;
    r.ba[2] = 0.2f;
    r.bg[0] = 0.01f;
    r.bg[1] = -0.008f;
    r.vel_sigma = 0.05f;
    r.pos_sigma = 0.05f;
    r.stated_sigma = 0.05f;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    (void)fly(&nav, &r, 60.0f, &t, &g);
    FW_CHECK_NEAR(nav.ba[2], 0.2, 0.02);
    FW_CHECK_NEAR(nav.bg[0], 0.01, 0.001);
    FW_CHECK_NEAR(nav.bg[1], -0.008, 0.001);
    /* and it reports the bias as known better than at the start */
    FW_CHECK(nav.P[11 * ST3M_NAV_N + 11] < 0.1f * c.sigma_acc_bias0 * c.sigma_acc_bias0);
    printf("  biases learnt: ba_z %.4f (0.2), bg_x %.5f (0.01), bg_y %.5f (-0.008)\n",
           (double)nav.ba[2], (double)nav.bg[0], (double)nav.bg[1]);
}

static void test_outlier_gating_and_late(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    run_t r = base_run();
    rng_t g = {3u};
    uint32_t t = 0, rej;
    float z[3] = {20.0f, 0.0f, 0.0f}, s3[3] = {0.3f, 0.3f, 0.3f}, x0[20], x1[20];
    int k;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    (void)fly(&nav, &r, 10.0f, &t, &g);
    for (k = 0; k < 250; ++k) { /* the queued samples are fused */
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        st3m_nav_predict(&nav, a, w, 1e-3f);
        t += IMU_US;
    }
    FW_CHECK_EQ_INT(nav.queue_count, 0);
    rej = nav.n_rej_pos;
    st3m_nav_get_state(&nav, x0);
    FW_CHECK(st3m_nav_fuse_pos(&nav, z, s3, t, t)); /* queued ... */
    for (k = 0; k < 250; ++k) {                      /* ... and gated at the horizon */
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        st3m_nav_predict(&nav, a, w, 1e-3f);
        t += IMU_US;
    }
    st3m_nav_get_state(&nav, x1);
    FW_CHECK_EQ_INT(nav.n_rej_pos, rej + 1u);
    FW_CHECK(nav.nis_pos > c.gate_nis);
    FW_CHECK(fabsf(x1[0] - x0[0] - 0.25f * x0[3]) < 0.01f); /* only its own velocity */
    /* a sample older than the horizon is refused and counted */
    FW_CHECK(!st3m_nav_fuse_pos(&nav, z, s3, t - 500000u, t));
    FW_CHECK_EQ_INT(nav.n_late, 1);
    /* a wider gate accepts the same jump */
    c.gate_nis = 1e6f;
    nav.cfg.gate_nis = c.gate_nis;
    FW_CHECK(st3m_nav_fuse_pos(&nav, z, s3, t - 150000u, t));
    FW_CHECK_EQ_INT(nav.n_rej_pos, rej + 1u);
    st3m_nav_get_state(&nav, x1);
    FW_CHECK_EQ_INT(nav.queue_count, 1); /* not reached yet */
    for (k = 0; k < 100; ++k) {
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        st3m_nav_predict(&nav, a, w, 1e-3f);
        t += IMU_US;
    }
    st3m_nav_get_state(&nav, x1);
    FW_CHECK_EQ_INT(nav.queue_count, 0);
    FW_CHECK(x1[0] > 1.0f);
}

static void test_non_finite(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    run_t r = base_run();
    rng_t g = {5u};
    uint32_t t = 0;
    float nanv = (float)NAN, a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    float bad[3] = {0.0f, 0.0f, 0.0f}, s3[3] = {0.3f, 0.3f, 0.3f}, x[20];
    int k;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    (void)fly(&nav, &r, 5.0f, &t, &g);
    a[1] = nanv;
    FW_CHECK(!st3m_nav_predict(&nav, a, w, 1e-3f));
    a[1] = 0.0f;
    w[2] = (float)INFINITY;
    FW_CHECK(!st3m_nav_predict(&nav, a, w, 1e-3f));
    w[2] = 0.0f;
    FW_CHECK(!st3m_nav_predict(&nav, a, w, nanv));
    bad[0] = nanv;
    FW_CHECK(!st3m_nav_fuse_pos(&nav, bad, s3, t, t));
    bad[0] = 0.0f;
    s3[1] = 0.0f;
    FW_CHECK(!st3m_nav_fuse_vel(&nav, bad, s3, t, t));
    FW_CHECK_EQ_INT(nav.n_bad_input, 5);
    FW_CHECK_EQ_INT(nav.n_resets, 0);
    FW_CHECK(nav.pos_valid);
    /* a corrupted covariance: the filter resets and re-aligns */
    nav.P[3 * ST3M_NAV_N + 3] = nanv;
    for (k = 0; k < 20; ++k) {
        st3m_nav_predict(&nav, a, w, 1e-3f);
    }
    FW_CHECK_EQ_INT(nav.n_resets, 1);
    FW_CHECK(!nav.pos_valid);
    st3m_nav_get_state(&nav, x);
    for (k = 0; k < 16; ++k) {
        FW_CHECK(isfinite(x[k]));
    }
    for (k = 0; k < 400; ++k) {
        st3m_nav_predict(&nav, a, w, 1e-3f);
    }
    FW_CHECK(nav.aligned);
    /* a huge dt is clamped, not integrated */
    FW_CHECK(st3m_nav_predict(&nav, a, w, 1e9f));
    FW_CHECK(nav.acc.dt <= ST3M_NAV_DT_MAX_S + 1e-6f);
}

/* Hover at 10 m (truth p_d = -10, still), the height known (2 cm) for the
 * first 5 s as on the ground before take-off. The GPS height has a
 * Gauss-Markov error (sigma 0.8 m, 5 s correlation, 10 Hz, the gps preset);
 * the baro (25 Hz, 0.15 m noise) has a 3 m offset. Returns the RMS height error of the
 * output over the last `score_s` of `seconds`. */
static float fly_height(bool baro, float seconds, float score_s, uint32_t seed, st3m_nav_t *nav)
{
    st3m_nav_config_t c;
    rng_t g = {seed};
    uint32_t t = 0, n = (uint32_t)(seconds * 1e6f) / IMU_US, i;
    float e_gps[3] = {0.0f, 0.0f, 0.0f}, phi = expf(-0.1f / 5.0f), sum = 0.0f;
    float sig[3] = {0.5f, 0.5f, 0.8f};
    int k, cnt = 0;
    st3m_nav_default_config(&c);
    st3m_nav_init(nav, &c);
    for (k = 0; k < 3; ++k) {
        e_gps[k] = sig[k] * rng_n(&g);
    }
    for (i = 0; i < n; ++i) {
        float a[3], w[3];
        t += IMU_US;
        for (k = 0; k < 3; ++k) {
            a[k] = 0.05f * rng_n(&g);
            w[k] = 0.0005f * rng_n(&g);
        }
        a[2] += -ST3M_GRAVITY;
        FW_CHECK(st3m_nav_predict(nav, a, w, 1e-3f));
        if (t % 100000u == 0u) { /* GPS, 100 ms old */
            float z[3], vz[3], sv[3] = {0.1f, 0.1f, 0.1f};
            for (k = 0; k < 3; ++k) {
                e_gps[k] = phi * e_gps[k] + sqrtf(1.0f - phi * phi) * sig[k] * rng_n(&g);
                z[k] = e_gps[k];
                vz[k] = 0.1f * rng_n(&g);
            }
            z[2] += -10.0f;
            st3m_nav_fuse_pos(nav, z, sig, t - 100000u, t);
            st3m_nav_fuse_vel(nav, vz, sv, t - 100000u, t);
        }
        if (t <= 5000000u && t % 100000u == 0u) { /* resting at a known height for 5 s */
            FW_CHECK(st3m_nav_fuse_height(nav, -10.0f, 0.02f, t, t));
        }
        if (baro && t % 40000u == 0u) {
            FW_CHECK(st3m_nav_fuse_baro(nav, 10.0f + 3.0f + 0.15f * rng_n(&g), 0.15f, t, t));
        }
        if ((float)t * 1e-6f > seconds - score_s && t % 10000u == 0u) {
            st3m_nav_output_t o;
            st3m_nav_output(nav, &o);
            sum += (o.p[2] + 10.0f) * (o.p[2] + 10.0f);
            cnt++;
        }
    }
    return sqrtf(sum / (float)cnt);
}

/* A GPS-like source resting at 10 m: Gauss-Markov error 0.5 / 0.8 m, tau 5 s, 10 Hz, 100 ms old.
 * Returns the mean NEES per horizontal axis (error^2 / the filter's variance) over the last
 * score_s, and the RMS of (bias estimate - the source's true error) horizontally. */
static float fly_gm(st3m_nav_t *nav, float tau_told, float seconds, float score_s, uint32_t seed,
                    float *bias_err_rms)
{
    const float sig[3] = {0.5f, 0.5f, 0.8f}, phi = expf(-0.1f / 5.0f);
    st3m_nav_config_t c;
    rng_t g = {seed};
    uint32_t t = 0, n = (uint32_t)(seconds * 1e6f) / IMU_US, i;
    float e_gps[3], nees = 0.0f, berr = 0.0f;
    int k, cnt = 0;
    st3m_nav_default_config(&c);
    c.acc_noise = 0.005f; /* the truth's IMU below */
    c.gyro_noise = 0.0005f;
    st3m_nav_init(nav, &c);
    for (k = 0; k < 3; ++k) {
        e_gps[k] = sig[k] * rng_n(&g);
    }
    for (i = 0; i < n; ++i) {
        float a[3], w[3];
        t += IMU_US;
        for (k = 0; k < 3; ++k) {
            a[k] = 0.05f * rng_n(&g);
            w[k] = 0.0005f * rng_n(&g);
        }
        a[2] += -ST3M_GRAVITY;
        FW_CHECK(st3m_nav_predict(nav, a, w, 1e-3f));
        if (t % 100000u == 0u) {
            float z[3], vz[3], sv[3] = {0.1f, 0.1f, 0.1f};
            for (k = 0; k < 3; ++k) {
                e_gps[k] = phi * e_gps[k] + sqrtf(1.0f - phi * phi) * sig[k] * rng_n(&g);
                z[k] = e_gps[k];
                vz[k] = 0.1f * rng_n(&g);
            }
            z[2] += -10.0f;
            FW_CHECK(st3m_nav_fuse_pos_corr(nav, z, sig, tau_told, t - 100000u, t));
            FW_CHECK(st3m_nav_fuse_vel(nav, vz, sv, t - 100000u, t));
            if ((float)t * 1e-6f > seconds - score_s) {
                float x[20];
                st3m_nav_get_state(nav, x);
                for (k = 0; k < 2; ++k) {
                    nees += x[k] * x[k] / nav->P[k * ST3M_NAV_N + k];
                    berr += (x[17 + k] - e_gps[k]) * (x[17 + k] - e_gps[k]);
                }
                cnt += 2;
            }
        }
    }
    *bias_err_rms = sqrtf(berr / (float)cnt);
    return nees / (float)cnt;
}

/* Told the correlation time, the filter's horizontal variance covers its error (NEES near 1) and
 * its bias state follows the source's error; fused as white (tau 0) it is over-confident. */
static void test_correlated_source(void)
{
    st3m_nav_t nav;
    float nees_gm = 0.0f, nees_w = 0.0f, b_gm = 0.0f, b_w = 0.0f, b;
    uint32_t seed;
    float x[20];
    for (seed = 11u; seed < 14u; ++seed) {
        nees_gm += fly_gm(&nav, 5.0f, 200.0f, 150.0f, seed, &b) / 3.0f;
        b_gm += b / 3.0f;
        FW_CHECK(nav.n_rej_pos <= 5u && nav.n_resets == 0); /* gate p = 0.001, 2000 samples */
        nees_w += fly_gm(&nav, 0.0f, 200.0f, 150.0f, seed, &b) / 3.0f;
        b_w += b / 3.0f;
    }
    printf("  correlated GPS at rest: NEES per axis %.2f with the bias state, %.2f as white; "
           "bias error RMS %.3f m (white: %.3f)\n",
           (double)nees_gm, (double)nees_w, (double)b_gm, (double)b_w);
    FW_CHECK(nees_gm > 0.5f && nees_gm < 2.0f);
    FW_CHECK(nees_w > 4.0f);
    FW_CHECK(b_gm < 0.6f * b_w); /* white leaves it at 0: its error is the whole 0.5 m */
    /* bad correlation times are refused and counted, the filter untouched */
    {
        const float z[3] = {0.0f, 0.0f, 0.0f}, s3[3] = {1.0f, 1.0f, 1.0f};
        uint32_t bad = nav.n_bad_input;
        FW_CHECK(!st3m_nav_fuse_pos_corr(&nav, z, s3, -1.0f, 0u, 0u));
        FW_CHECK(!st3m_nav_fuse_pos_corr(&nav, z, s3, NAN, 0u, 0u));
        FW_CHECK(!st3m_nav_fuse_pos_corr(&nav, z, s3, 2.0f * ST3M_NAV_GM_TAU_MAX_S, 0u, 0u));
        FW_CHECK(nav.n_bad_input == bad + 3u);
    }
    /* a sample with tau 0 turns the bias state off: bias zero, its covariance row cleared */
    (void)fly_gm(&nav, 5.0f, 20.0f, 1.0f, 21u, &b);
    st3m_nav_get_state(&nav, x);
    FW_CHECK(nav.gm_tau_s == 5.0f && fabsf(x[17]) + fabsf(x[18]) > 0.0f && nav.P[16] < 0.0f);
    {
        const float z[3] = {x[0] + x[17], x[1] + x[18], x[2] + x[19]}, s3[3] = {0.5f, 0.5f, 0.8f};
        const float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        uint32_t t = nav.t_us;
        int i;
        FW_CHECK(st3m_nav_fuse_pos(&nav, z, s3, t - 100000u, t));
        for (i = 0; i < 150; ++i) {
            FW_CHECK(st3m_nav_predict(&nav, a, w, 1e-3f));
        }
    }
    st3m_nav_get_state(&nav, x);
    FW_CHECK(x[17] == 0.0f && x[18] == 0.0f && x[19] == 0.0f && nav.gm_tau_s == 0.0f);
    FW_CHECK(nav.P[0 * ST3M_NAV_N + 16] == 0.0f && nav.P[16 * ST3M_NAV_N + 16] <= 1e-12f);
}

/* With a baro the height error drops well below the GPS's 0.8 m, averaged over seeds. */
static void test_baro_height(void)
{
    st3m_nav_t nav;
    float e_gps = 0.0f, e_baro = 0.0f;
    uint32_t s;
    for (s = 1u; s <= 4u; ++s) {
        e_gps += 0.25f * fly_height(false, 200.0f, 150.0f, s, &nav);
        FW_CHECK(nav.n_fused_baro == 0u && !nav.baro_valid);
        e_baro += 0.25f * fly_height(true, 200.0f, 150.0f, s, &nav);
        FW_CHECK(nav.baro_valid && nav.n_fused_baro > 4900u && nav.n_rej_baro < 10u);
        FW_CHECK_NEAR(nav.bb, 3.0f, 0.2f); /* the offset is learned */
        FW_CHECK(nav.n_full == 0u && nav.n_late == 0u && nav.n_resets == 0u);
    }
    printf("  height RMS over 150 s, 4 seeds: GPS only %.3f m, GPS + baro %.3f m\n", (double)e_gps,
           (double)e_baro);
    FW_CHECK(e_gps > 0.3f);
    FW_CHECK(e_baro < 0.5f * e_gps);
}

/* At 2 m above the ground with the GPS height 0.8 m off (constant), the range
 * finder (30 Hz, 2 cm) brings the height to within centimetres: the first
 * samples fail the gate, the height is reset to the range, then it is fused. */
static void test_range_height(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    rng_t g = {7u};
    uint32_t t = 0, i;
    st3m_nav_output_t o;
    float sig[3] = {0.5f, 0.5f, 0.8f};
    int k;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    for (i = 0; i < 20000u; ++i) {
        float a[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
        t += IMU_US;
        for (k = 0; k < 3; ++k) {
            a[k] += 0.05f * rng_n(&g);
        }
        st3m_nav_predict(&nav, a, w, 1e-3f);
        if (t % 100000u == 0u) {
            float z[3] = {0.0f, 0.0f, -2.0f + 0.8f}, v[3] = {0.0f, 0.0f, 0.0f}, sv[3] = {0.1f, 0.1f, 0.1f};
            st3m_nav_fuse_pos(&nav, z, sig, t - 100000u, t);
            st3m_nav_fuse_vel(&nav, v, sv, t - 100000u, t);
        }
        if (t > 10000000u && t % 33000u == 0u) { /* the range finder from t = 10 s */
            FW_CHECK(st3m_nav_fuse_range(&nav, 2.0f + c.rng_offset_m + 0.02f * rng_n(&g), 0.02f, t, t));
        }
        if (t == 10000000u) {
            st3m_nav_output(&nav, &o);
            FW_CHECK(fabsf(o.p[2] - (-1.2f)) < 0.3f); /* on the GPS height before */
        }
    }
    st3m_nav_output(&nav, &o);
    FW_CHECK_NEAR(o.p[2], -2.0f, 0.05f);
    FW_CHECK(nav.n_rng_resets >= 1u && nav.n_fused_rng > 250u);
    /* a range older than the horizon is refused; a non-finite or sigma <= 0 one too */
    FW_CHECK(!st3m_nav_fuse_range(&nav, 2.0f, 0.02f, t - 400000u, t));
    FW_CHECK(!st3m_nav_fuse_range(&nav, NAN, 0.02f, t, t));
    FW_CHECK(!st3m_nav_fuse_baro(&nav, 1.0f, 0.0f, t, t));
}

/* Tilted 40 deg (the accelerometer aligns the filter so), every range sample is refused. */
static void test_range_tilt(void)
{
    st3m_nav_t nav;
    st3m_nav_config_t c;
    uint32_t t = 0, i, fused;
    float th = 40.0f * 0.0174532925f;
    st3m_nav_default_config(&c);
    st3m_nav_init(&nav, &c);
    for (i = 0; i < 3000u; ++i) {
        float a[3] = {0.0f, ST3M_GRAVITY * sinf(th), -ST3M_GRAVITY * cosf(th)}, w[3] = {0.0f, 0.0f, 0.0f};
        t += IMU_US;
        st3m_nav_predict(&nav, a, w, 1e-3f);
        if (t % 100000u == 0u) {
            float z[3] = {0.0f, 0.0f, -2.0f}, s3[3] = {0.3f, 0.3f, 0.3f};
            st3m_nav_fuse_pos(&nav, z, s3, t, t);
        }
        if (t > 1000000u && t % 33000u == 0u) {
            st3m_nav_fuse_range(&nav, 2.0f / cosf(th), 0.02f, t, t);
        }
    }
    fused = nav.n_fused_rng;
    FW_CHECK(fused == 0u && nav.n_rej_rng > 50u && nav.n_rng_resets == 0u);
}

int main(void)
{
    test_static_convergence();
    test_constant_velocity_delayed();
    test_bias_estimation();
    test_outlier_gating_and_late();
    test_non_finite();
    test_baro_height();
    test_range_height();
    test_range_tilt();
    test_correlated_source();
    printf("  st3m_nav_t is %u bytes\n", (unsigned)st3m_nav_sizeof());
    return fw_test_finish("test_nav");
}
