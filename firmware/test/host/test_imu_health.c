/* test_imu_health.c: the IMU health state machine (st3m_imu_health.h) against
 * a fake MPU-6050 / MPU-6500 driver, with the clock stepped like the Teensy's
 * 1 kHz loop. A failed operation costs the loop `stall_us` (Wire's bus
 * recovery and timeouts: 15-50 ms on a stuck bus). */
#include <math.h>
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_imu_health.h"

#define TICK_US 1000u

typedef struct {
    bool bus_ok;          /* false: every transaction fails (stuck SDA/SCL) */
    uint32_t stall_us;    /* loop time a failed transaction takes */
    uint8_t who;          /* WHO_AM_I */
    uint8_t pwr;          /* PWR_MGMT_1 as the part holds it */
    uint8_t int_enable;   /* INT_ENABLE */
    bool configured;      /* sampling (after CONFIGURE, until a reset or brown-out) */
    bool frozen;          /* configured and awake but the data registers never change */
    bool drdy_when_frozen;
    bool pwr_lies_asleep; /* CHECK reads 0x40 while the data still flows (a part reset by a glitch) */
    float bias[3];        /* gyro offset, rad/s */
    float noise;          /* gyro / accel noise amplitude (uniform +-) */
    float motion;         /* gyro motion amplitude, rad/s (0 = still) */
    float nan_next;       /* nonzero: the next fresh sample is NaN */
    uint32_t rng;
    uint32_t ops[7];
    float a[3], g[3];     /* data registers */
} fake_imu_t;

typedef struct {
    uint32_t fed;
    uint32_t first_fed_us;
    uint32_t last_fed_us;
    uint32_t stalled_us;
    uint32_t failed_ops;
    float last_gyro[3];
} run_stats_t;

static float frand_(fake_imu_t *f)
{
    f->rng = f->rng * 1664525u + 1013904223u;
    return (float)(f->rng >> 8) / 16777216.0f * 2.0f - 1.0f;
}

static void fake_init(fake_imu_t *f, uint8_t who)
{
    memset(f, 0, sizeof *f);
    f->bus_ok = true;
    f->stall_us = 25000u;
    f->who = who;
    f->pwr = 0x40u; /* power-on: asleep */
    f->bias[0] = 0.02f;
    f->bias[1] = -0.01f;
    f->bias[2] = 0.03f;
    f->noise = 0.002f;
    f->rng = 12345u;
}

/* The part's own power-on reset: the MPU-6050 comes back asleep (PWR_MGMT_1
 * 0x40, no data); the MPU-6500 family awake (0x01), sampling at its reset
 * ranges with DATA_RDY set, its configuration cleared. */
static bool fake_is_6500(const fake_imu_t *f) { return st3m_imu_identify(f->who) == ST3M_IMU_CHIP_MPU6500; }

static void fake_power_on_reset(fake_imu_t *f)
{
    f->pwr = fake_is_6500(f) ? ST3M_MPU_PWR_RUN : 0x40u;
    f->int_enable = 0u;
    f->configured = false;
}

static void fake_brownout(fake_imu_t *f) { fake_power_on_reset(f); }

/* Perform op on the fake part at time t (the sample's phase for motion). */
static void fake_do(fake_imu_t *f, st3m_imu_op_t op, uint32_t t, st3m_imu_io_t *io)
{
    int k;
    memset(io, 0, sizeof *io);
    f->ops[op]++;
    if (op == ST3M_IMU_OP_NONE) {
        return;
    }
    if (!f->bus_ok) {
        io->ok = false;
        return;
    }
    io->ok = true;
    switch (op) {
    case ST3M_IMU_OP_RESET:
        fake_power_on_reset(f);
        break;
    case ST3M_IMU_OP_WAKE:
        f->pwr = ST3M_MPU_PWR_RUN;
        break;
    case ST3M_IMU_OP_IDENTIFY:
        io->value = f->who;
        break;
    case ST3M_IMU_OP_CONFIGURE:
        f->configured = true;
        f->int_enable = ST3M_MPU_INT_DATA_RDY_EN;
        break;
    case ST3M_IMU_OP_CHECK:
        io->value = f->pwr_lies_asleep ? 0x40u : f->pwr;
        io->value2 = f->int_enable;
        break;
    case ST3M_IMU_OP_READ: {
        /* an unconfigured MPU-6500 still samples (at its reset ranges) */
        bool sampling = (f->configured || fake_is_6500(f)) && f->pwr == ST3M_MPU_PWR_RUN;
        if (sampling && !f->frozen) {
            float ph = (float)t * 1e-6f * 6.0f;
            for (k = 0; k < 3; ++k) {
                f->g[k] = f->bias[k] + f->noise * frand_(f) + f->motion * sinf(ph + (float)k);
                f->a[k] = (k == 2 ? -9.80665f : 0.0f) + 10.0f * f->noise * frand_(f) +
                          2.0f * f->motion * cosf(ph + (float)k);
            }
            if (f->nan_next != 0.0f) {
                f->g[0] = NAN;
                f->nan_next = 0.0f;
            }
            io->value = ST3M_MPU_INT_DATA_RDY;
        } else if (sampling && f->frozen && f->drdy_when_frozen) {
            io->value = ST3M_MPU_INT_DATA_RDY;
        } else {
            io->value = 0u; /* asleep or unconfigured: DATA_RDY never sets, registers hold */
        }
        for (k = 0; k < 3; ++k) {
            io->accel[k] = f->a[k];
            io->gyro[k] = f->g[k];
        }
        break;
    }
    case ST3M_IMU_OP_NONE:
    default:
        break;
    }
}

/* Run the glue's loop from *t to t_end: one operation per 1 ms tick; a
 * failed one costs stall_us more. Feeds fw if given. */
static void run(st3m_imu_health_t *h, fake_imu_t *f, st3m_fw_t *fw, uint32_t *t, uint32_t t_end, bool may_cal,
                run_stats_t *st)
{
    while ((int32_t)(*t - t_end) < 0) {
        st3m_imu_io_t io;
        float gyro[3];
        st3m_imu_op_t op = st3m_imu_health_next(h, *t);
        uint32_t cost = 0u;
        fake_do(f, op, *t, &io);
        if (op != ST3M_IMU_OP_NONE && !io.ok) {
            cost = f->stall_us;
            st->stalled_us += f->stall_us;
            st->failed_ops++;
        }
        if (st3m_imu_health_result(h, op, &io, *t + cost, may_cal, gyro)) {
            if (st->fed == 0u) {
                st->first_fed_us = *t;
            }
            st->fed++;
            st->last_fed_us = *t;
            memcpy(st->last_gyro, gyro, sizeof gyro);
            if (fw != NULL) {
                st3m_fw_imu_sample(fw, io.accel, gyro, *t);
            }
        }
        if (fw != NULL) {
            st3m_fw_outputs_t out;
            (void)st3m_fw_update(fw, *t, &out);
        }
        *t += cost + TICK_US;
    }
}

/* Bring a healthy part up and calibrate it: returns the time of the first fed sample. */
static uint32_t bring_up(st3m_imu_health_t *h, fake_imu_t *f, uint32_t *t)
{
    run_stats_t st;
    memset(&st, 0, sizeof st);
    run(h, f, NULL, t, *t + 1000000u, true, &st);
    return st.fed > 0u ? st.first_fed_us : 0u;
}

static void test_identify(void)
{
    FW_CHECK_EQ_INT(st3m_imu_identify(0x68u), ST3M_IMU_CHIP_MPU6050);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x69u), ST3M_IMU_CHIP_MPU6050);
    FW_CHECK_EQ_INT(st3m_imu_identify(0xE8u), ST3M_IMU_CHIP_MPU6050); /* bit 7 reserved on the 6050 */
    FW_CHECK_EQ_INT(st3m_imu_identify(0x70u), ST3M_IMU_CHIP_MPU6500);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x71u), ST3M_IMU_CHIP_MPU6500);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x73u), ST3M_IMU_CHIP_MPU6500);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x00u), ST3M_IMU_CHIP_UNKNOWN);
    FW_CHECK_EQ_INT(st3m_imu_identify(0xFFu), ST3M_IMU_CHIP_UNKNOWN);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x72u), ST3M_IMU_CHIP_UNKNOWN);
    FW_CHECK_EQ_INT(st3m_imu_identify(0x98u), ST3M_IMU_CHIP_UNKNOWN);
}

/* Power-on: reset 100 ms, wake 10 ms, settle 200 ms, then 0.5 s of still
 * samples: the first sample is fed 810 ms after power-on (plus the ticks the
 * operations take), not before, with the bias of the part removed. */
static void test_startup_timing_and_bias(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 5000u;
    memset(&st, 0, sizeof st);
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    run(&h, &f, NULL, &t, 5000u + 800000u, true, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK(!st3m_imu_health_ok(&h, t));
    run(&h, &f, NULL, &t, 5000u + 820000u, true, &st);
    FW_CHECK(st.fed > 0u);
    /* reset at 5 ms, wake at 105, identify 115, configure 116, run from 316, window
     * 316..816; the tick at 816 is a PWR_MGMT_1 check (every 100 ms from 316), so the
     * read that closes the window is at 817 */
    FW_CHECK_EQ_INT(st.first_fed_us, 5000u + 812000u);
    FW_CHECK(st3m_imu_health_ok(&h, t));
    FW_CHECK_EQ_INT(h.counters.inits, 1u);
    FW_CHECK_EQ_INT(st3m_imu_health_chip(&h), ST3M_IMU_CHIP_MPU6050);
    FW_CHECK_NEAR(h.bias[0], 0.02f, 3e-4);
    FW_CHECK_NEAR(h.bias[1], -0.01f, 3e-4);
    FW_CHECK_NEAR(h.bias[2], 0.03f, 3e-4);
    FW_CHECK_NEAR(st.last_gyro[2], 0.0f, 0.003);
    FW_CHECK_EQ_INT(f.ops[ST3M_IMU_OP_RESET], 1u);
    FW_CHECK_EQ_INT(f.ops[ST3M_IMU_OP_IDENTIFY], 1u);
}

/* The MPU-6500 family (GY-521 clones): identified and brought up. */
static void test_mpu6500_family(void)
{
    const uint8_t whos[3] = {0x70u, 0x71u, 0x73u};
    int i;
    for (i = 0; i < 3; ++i) {
        st3m_imu_health_t h;
        fake_imu_t f;
        uint32_t t = 0u;
        fake_init(&f, whos[i]);
        st3m_imu_health_init(&h, NULL, t);
        FW_CHECK(bring_up(&h, &f, &t) != 0u);
        FW_CHECK_EQ_INT(st3m_imu_health_chip(&h), ST3M_IMU_CHIP_MPU6500);
    }
}

/* A part that answers with another WHO_AM_I is never run, and the bring-up is
 * retried (with a reset each time) rather than given up. */
static void test_unknown_chip_retried(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u;
    memset(&st, 0, sizeof st);
    fake_init(&f, 0x00u);
    st3m_imu_health_init(&h, NULL, t);
    run(&h, &f, NULL, &t, 2000000u, true, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK_EQ_INT(f.ops[ST3M_IMU_OP_CONFIGURE], 0u);
    FW_CHECK(h.counters.bad_who_am_i >= 10u);
    FW_CHECK(f.ops[ST3M_IMU_OP_RESET] >= 10u);
    /* the right part appears (re-seated connector): it comes up */
    f.who = 0x68u;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t + 1000000u, true, &st);
    FW_CHECK(st.fed > 0u);
}

/* A part absent at power-on (bus dead) is retried with back-off until it answers. */
static void test_init_retried_with_backoff(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u;
    memset(&st, 0, sizeof st);
    fake_init(&f, 0x68u);
    f.bus_ok = false;
    st3m_imu_health_init(&h, NULL, t);
    run(&h, &f, NULL, &t, 3000000u, true, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    /* stall + 2, 4, ... 64 ms, then stall + 100 ms: about 28 attempts in 3 s, not 3000 */
    FW_CHECK(st.failed_ops >= 20u && st.failed_ops <= 35u);
    FW_CHECK(st.stalled_us < 3000000u * 3u / 10u);
    f.bus_ok = true;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t + 1200000u, true, &st);
    FW_CHECK(st.fed > 0u);
}

/* A bus that dies in flight: reads back off (2, 4, 8 ms ...), the part is
 * re-initialised after 3 failures, the loop stalls for under 30 % of the
 * time instead of all of it, and when the bus recovers the samples resume
 * with the bias kept (no recalibration in the air). */
static void test_stuck_bus_backoff_and_recovery(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    float bias0[3];
    uint32_t t = 0u, t_fail, t_back;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    memcpy(bias0, h.bias, sizeof bias0);

    f.bus_ok = false;
    t_fail = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t_fail + 2000000u, false, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK(!st3m_imu_health_ok(&h, t));
    FW_CHECK(h.counters.faults >= 1u);
    printf("dead bus for 2 s (each failed transaction stalls %u ms): %u attempts, loop stalled %u ms (%.0f %%)\n",
           (unsigned)(f.stall_us / 1000u), (unsigned)st.failed_ops, (unsigned)(st.stalled_us / 1000u),
           100.0 * (double)st.stalled_us / 2e6);
    FW_CHECK(st.stalled_us < 2000000u * 3u / 10u);
    FW_CHECK(st.failed_ops >= 10u && st.failed_ops <= 25u);

    f.bus_ok = true;
    t_back = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t_back + 600000u, false, &st); /* armed: may not calibrate */
    FW_CHECK(st.fed > 0u);
    /* at most one back-off (100 ms) + reset 100 + wake 10 + settle 200 ms */
    FW_CHECK((uint32_t)(st.first_fed_us - t_back) <= 420000u);
    FW_CHECK(h.calibrated);
    FW_CHECK_NEAR(h.bias[0], bias0[0], 0.0);
    FW_CHECK_NEAR(h.bias[2], bias0[2], 0.0);
}

/* The back-off doubles from backoff_min_us and stops at backoff_max_us. */
static void test_backoff_sequence(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    uint32_t t = 0u, last = 0u;
    uint32_t gaps[12];
    int n = 0;
    fake_init(&f, 0x68u);
    f.bus_ok = false;
    f.stall_us = 0u;
    st3m_imu_health_init(&h, NULL, t);
    while (n < 12) {
        st3m_imu_io_t io;
        float g[3];
        st3m_imu_op_t op = st3m_imu_health_next(&h, t);
        if (op != ST3M_IMU_OP_NONE) {
            if (t != 0u) {
                gaps[n++] = t - last;
            }
            last = t;
        }
        fake_do(&f, op, t, &io);
        (void)st3m_imu_health_result(&h, op, &io, t, true, g);
        t += TICK_US;
    }
    FW_CHECK_EQ_INT(gaps[0], 2000u);
    FW_CHECK_EQ_INT(gaps[1], 4000u);
    FW_CHECK_EQ_INT(gaps[2], 8000u);
    FW_CHECK_EQ_INT(gaps[5], 64000u);
    FW_CHECK_EQ_INT(gaps[6], 100000u);
    FW_CHECK_EQ_INT(gaps[11], 100000u);
}

/* Brown-out: the part resets, comes back asleep, still answers, and its data
 * registers hold the last sample with DATA_RDY clear. Found within 10 reads,
 * re-initialised, and running again after reset + wake + settle. */
static void test_brownout_stale_detected(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t_bo;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    fake_brownout(&f);
    t_bo = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t_bo + 11000u, false, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK_EQ_INT(h.state, ST3M_IMU_STATE_WAKE); /* already reset again */
    FW_CHECK_EQ_INT(h.counters.stale_faults, 1u);
    run(&h, &f, NULL, &t, t_bo + 400000u, false, &st);
    FW_CHECK(st.fed > 0u);
    FW_CHECK((uint32_t)(st.first_fed_us - t_bo) <= 325000u);
    FW_CHECK_EQ_INT(h.counters.inits, 2u);
}

/* One read without DATA_RDY now and then (the 1 kHz loop beating against the
 * part's own 1 kHz clock) is not a fault. */
static void test_occasional_stale_read_is_not_a_fault(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    uint32_t t = 0u;
    int i;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    for (i = 0; i < 1000; ++i) {
        st3m_imu_io_t io;
        float g[3];
        st3m_imu_op_t op = st3m_imu_health_next(&h, t);
        fake_do(&f, op, t, &io);
        if (op == ST3M_IMU_OP_READ && i % 50 == 0) {
            io.value = 0u;
        }
        (void)st3m_imu_health_result(&h, op, &io, t, false, g);
        t += TICK_US;
    }
    FW_CHECK_EQ_INT(h.counters.faults, 0u);
    FW_CHECK(h.counters.stale_reads >= 19u);
    FW_CHECK(st3m_imu_health_ok(&h, t));
}

/* A part whose clock runs 2 % slow leaves one read in 50 without DATA_RDY:
 * the calibration still completes 0.5 s after it started. */
static void test_calibration_with_beating_clocks(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    uint32_t t = 0u, first = 0u;
    int reads = 0;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    while (t < 1000000u && first == 0u) {
        st3m_imu_io_t io;
        float g[3];
        st3m_imu_op_t op = st3m_imu_health_next(&h, t);
        fake_do(&f, op, t, &io);
        if (op == ST3M_IMU_OP_READ && ++reads % 50 == 0) {
            io.value = 0u;
        }
        if (st3m_imu_health_result(&h, op, &io, t, true, g)) {
            first = t;
        }
        t += TICK_US;
    }
    FW_CHECK_EQ_INT(first, 812000u); /* as without the stale reads (test_startup_timing_and_bias, from 0) */
    FW_CHECK(h.counters.stale_reads >= 9u);
    FW_CHECK_EQ_INT(h.counters.cal_restarts, 0u);
}

/* A part that keeps setting DATA_RDY but returns the same sample forever. */
static void test_frozen_sample_detected(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t0;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    f.frozen = true;
    f.drdy_when_frozen = true;
    t0 = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t0 + 30000u, false, &st);
    FW_CHECK_EQ_INT(h.counters.frozen_faults, 1u);
    FW_CHECK(st.fed <= 20u); /* the first of the identical samples is indistinguishable from a real one */
    FW_CHECK(st.last_fed_us - t0 < 21000u);
}

/* PWR_MGMT_1 read every 100 ms: a part found reset or asleep is re-initialised. */
static void test_pwr_mgmt_check(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t0;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    FW_CHECK(f.ops[ST3M_IMU_OP_CHECK] >= 5u); /* 0.5 s calibration + 0.2 s running: checks every 100 ms */
    f.pwr_lies_asleep = true;
    t0 = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t0 + 101000u, false, &st);
    FW_CHECK_EQ_INT(h.counters.sleep_faults, 1u);
    FW_CHECK(h.state != ST3M_IMU_STATE_RUN);
}

/* An MPU-6500 that resets itself comes back awake and keeps setting DATA_RDY
 * (at its reset ranges: +-250 deg/s, +-2 g, wrong by 4x here): no stale
 * read shows it. The periodic check finds INT_ENABLE cleared within 100 ms. */
static void test_mpu6500_reset_found_by_check(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t0;
    fake_init(&f, 0x71u);
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);
    fake_brownout(&f);
    FW_CHECK_EQ_INT(f.pwr, ST3M_MPU_PWR_RUN); /* PWR_MGMT_1 alone would not show it */
    t0 = t;
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, t0 + 101000u, false, &st);
    FW_CHECK_EQ_INT(h.counters.sleep_faults, 1u);
    FW_CHECK_EQ_INT(h.counters.stale_faults, 0u);
    FW_CHECK(st.last_fed_us - t0 <= 100000u);
    run(&h, &f, NULL, &t, t0 + 500000u, false, &st);
    FW_CHECK_EQ_INT(f.int_enable, ST3M_MPU_INT_DATA_RDY_EN); /* configured again */
    FW_CHECK(st3m_imu_health_ok(&h, t));
}

/* Calibration waits for stillness: a vehicle carried about for 3 s is not
 * calibrated (no sample fed: the core's IMU fault stays set); once still it
 * is calibrated 0.5 s later. Armed, it is never calibrated. */
static void test_calibration_needs_stillness(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t_still;
    fake_init(&f, 0x68u);
    f.motion = 0.3f;
    st3m_imu_health_init(&h, NULL, t);
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, 3000000u, true, &st);
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK(!h.calibrated);
    FW_CHECK(h.counters.cal_restarts > 50u);

    f.motion = 0.0f;
    t_still = t;
    run(&h, &f, NULL, &t, t_still + 600000u, false, &st); /* still, but armed */
    FW_CHECK_EQ_INT(st.fed, 0u);
    FW_CHECK(!h.calibrated);

    t_still = t;
    run(&h, &f, NULL, &t, t_still + 600000u, true, &st);
    FW_CHECK(st.fed > 0u);
    FW_CHECK((uint32_t)(st.first_fed_us - t_still) >= 500000u);
    FW_CHECK((uint32_t)(st.first_fed_us - t_still) <= 502000u);
    FW_CHECK_NEAR(h.bias[1], -0.01f, 3e-4);
}

/* A small motion (a hand resting on the airframe: 0.03 rad/s) is "still";
 * a slow rotation is not. */
static void test_calibration_threshold(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    uint32_t t = 0u;
    fake_init(&f, 0x68u);
    f.motion = 0.02f; /* peak to peak 0.04 < 0.05 */
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) != 0u);

    fake_init(&f, 0x68u);
    f.motion = 0.03f; /* peak to peak 0.06 > 0.05 */
    t = 0u;
    st3m_imu_health_init(&h, NULL, t);
    FW_CHECK(bring_up(&h, &f, &t) == 0u);
}

/* A failed read or a NaN sample in the window restarts it; a NaN never reaches the bias. */
static void test_calibration_miss_restarts_window(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    uint32_t t = 0u, t_nan;
    fake_init(&f, 0x68u);
    st3m_imu_health_init(&h, NULL, t);
    memset(&st, 0, sizeof st);
    run(&h, &f, NULL, &t, 600000u, true, &st); /* inside the window (316..816 ms) */
    FW_CHECK_EQ_INT(st.fed, 0u);
    f.nan_next = 1.0f;
    t_nan = t;
    run(&h, &f, NULL, &t, t_nan + 499000u, true, &st);
    FW_CHECK_EQ_INT(st.fed, 0u); /* the window restarted after the NaN */
    run(&h, &f, NULL, &t, t_nan + 503000u, true, &st);
    FW_CHECK(st.fed > 0u);
    FW_CHECK(isfinite(h.bias[0]));
    FW_CHECK_NEAR(h.bias[0], 0.02f, 3e-4);
}

/* Results for an operation that was not asked for are ignored. */
static void test_unrequested_result_ignored(void)
{
    st3m_imu_health_t h;
    st3m_imu_io_t io;
    float g[3];
    memset(&io, 0, sizeof io);
    io.ok = true;
    st3m_imu_health_init(&h, NULL, 0u);
    FW_CHECK(!st3m_imu_health_result(&h, ST3M_IMU_OP_READ, &io, 0u, true, g));
    FW_CHECK_EQ_INT(h.state, ST3M_IMU_STATE_RESET);
    FW_CHECK(!st3m_imu_health_result(&h, ST3M_IMU_OP_NONE, &io, 0u, true, g));
    io.ok = false;
    FW_CHECK(!st3m_imu_health_result(&h, ST3M_IMU_OP_WAKE, &io, 0u, true, g));
    FW_CHECK_EQ_INT(h.counters.failed_ops, 0u);
}

/* Through the core: TELEMETRY's IMU-fault flag (bit 1) is set until the gyro
 * is calibrated, clears once it is, and is set again 20 ms into a dead bus. */
static void test_core_flag_follows_health(void)
{
    st3m_imu_health_t h;
    fake_imu_t f;
    run_stats_t st;
    st3m_fw_t fw;
    st3m_fw_outputs_t out;
    uint32_t t = 0u;
    fake_init(&f, 0x68u);
    f.motion = 0.3f;
    st3m_imu_health_init(&h, NULL, t);
    (void)st3m_fw_init(&fw, NULL, t);
    memset(&st, 0, sizeof st);
    run(&h, &f, &fw, &t, 2000000u, true, &st);
    (void)st3m_fw_update(&fw, t, &out);
    FW_CHECK((out.flags & ST3M_TLM_FLAG_IMU_FAULT) != 0u); /* moving: calibration not done */
    f.motion = 0.0f;
    run(&h, &f, &fw, &t, t + 600000u, true, &st);
    (void)st3m_fw_update(&fw, t, &out);
    FW_CHECK((out.flags & ST3M_TLM_FLAG_IMU_FAULT) == 0u);
    f.bus_ok = false;
    run(&h, &f, &fw, &t, t + 60000u, false, &st);
    (void)st3m_fw_update(&fw, t, &out);
    FW_CHECK((out.flags & ST3M_TLM_FLAG_IMU_FAULT) != 0u);
}

int main(void)
{
    test_identify();
    test_startup_timing_and_bias();
    test_mpu6500_family();
    test_unknown_chip_retried();
    test_init_retried_with_backoff();
    test_stuck_bus_backoff_and_recovery();
    test_backoff_sequence();
    test_brownout_stale_detected();
    test_occasional_stale_read_is_not_a_fault();
    test_calibration_with_beating_clocks();
    test_frozen_sample_detected();
    test_pwr_mgmt_check();
    test_mpu6500_reset_found_by_check();
    test_calibration_needs_stillness();
    test_calibration_threshold();
    test_calibration_miss_restarts_window();
    test_unrequested_result_ignored();
    test_core_flag_follows_health();
    return fw_test_finish("test_imu_health");
}
