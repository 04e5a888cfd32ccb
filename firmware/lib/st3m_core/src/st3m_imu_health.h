/* st3m_imu_health: bring-up, fault handling and gyro calibration of an
 * InvenSense MPU-6050 / MPU-6500 / MPU-9250 on I2C, as a pure state machine.
 *
 * The glue owns the bus and does one I2C operation per control tick; this
 * module decides which, from the results it is given and the time (u32 us of
 * any free-running clock, wrapping):
 *
 *     op = st3m_imu_health_next(&h, now);                 -> ST3M_IMU_OP_*
 *     (glue performs op on the bus, fills an st3m_imu_io_t)
 *     if (st3m_imu_health_result(&h, op, &io, micros(), disarmed, gyro))
 *         st3m_fw_imu_sample(&fw, io.accel, gyro, now);   (bias removed)
 *
 * What it handles:
 *   - a failed transaction (a stuck bus blocks Wire for 15-50 ms): the next
 *     operation waits backoff_min_us, doubling per consecutive failure up to
 *     backoff_max_us, so a dead bus stalls a small fraction of the ticks
 *     instead of every one; after fault_after_failures in a row the part is
 *     re-initialised (with the same back-off);
 *   - stale data: each read is a burst from INT_STATUS, and a read whose
 *     DATA_RDY bit is clear carries no new sample (not fed). stale_after_reads
 *     of them in a row, or frozen_after_samples DATA_RDY samples identical in
 *     all six axes (a real MEMS sample has noise), or a PWR_MGMT_1 or
 *     INT_ENABLE that no longer reads the configured value (checked every
 *     check_period_us: an MPU-6050 that browned out comes back asleep and
 *     still answers; an MPU-6500 comes back awake, sampling at its reset
 *     ranges, and only its cleared configuration shows it) mean the part
 *     has lost its state: re-initialise;
 *   - initialisation, retried until it works: device reset, reset_us, wake,
 *     wake_us, WHO_AM_I (the MPU-6050 family and the MPU-6500 / 9250 / 9255),
 *     configuration, then settle_us before any sample is used (the gyro's
 *     start-up and the low-pass filter's transient);
 *   - gyro bias: averaged over cal_us of consecutive fresh samples during
 *     which the vehicle was still (every gyro axis within cal_gyro_span_rad_s
 *     and every accelerometer axis within cal_accel_span_m_s2, peak to peak),
 *     and only while the caller allows it (disarmed). Motion, a failed
 *     transaction, a re-initialisation or arming restarts the window (a read
 *     without DATA_RDY only adds nothing to it). Until the bias is known no sample is fed,
 *     so the core reports an IMU fault (TELEMETRY flags bit 1) and refuses
 *     ARM: "calibration failed" is that flag staying set. A re-initialisation
 *     after a fault keeps the bias (the vehicle may be flying).
 *
 * No globals, no heap, no clock: the host tests step the clock.
 */
#ifndef ST3M_IMU_HEALTH_H
#define ST3M_IMU_HEALTH_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Register map shared by the MPU-6050 and MPU-6500 families. */
#define ST3M_MPU_REG_SMPLRT_DIV 0x19u
#define ST3M_MPU_REG_CONFIG 0x1Au
#define ST3M_MPU_REG_GYRO_CONFIG 0x1Bu
#define ST3M_MPU_REG_ACCEL_CONFIG 0x1Cu
#define ST3M_MPU_REG_ACCEL_CONFIG2 0x1Du /* MPU-6500 family only: accelerometer DLPF */
#define ST3M_MPU_REG_INT_ENABLE 0x38u
#define ST3M_MPU_REG_INT_STATUS 0x3Au    /* then ACCEL_XOUT_H .. GYRO_ZOUT_L: 15 bytes */
#define ST3M_MPU_REG_PWR_MGMT_1 0x6Bu
#define ST3M_MPU_REG_WHO_AM_I 0x75u
#define ST3M_MPU_INT_DATA_RDY 0x01u      /* INT_STATUS bit 0 (cleared by reading INT_STATUS) */
#define ST3M_MPU_INT_DATA_RDY_EN 0x01u   /* INT_ENABLE as configured (a reset clears it to 0) */
#define ST3M_MPU_PWR_RESET 0x80u         /* PWR_MGMT_1: device reset */
#define ST3M_MPU_PWR_RUN 0x01u           /* PWR_MGMT_1: awake, clock = PLL on gyro X */

/* What the glue does on the bus this tick. */
typedef enum {
    ST3M_IMU_OP_NONE = 0,  /* nothing (backing off, or waiting for the part) */
    ST3M_IMU_OP_RESET,     /* restart the I2C peripheral; write PWR_MGMT_1 = RESET */
    ST3M_IMU_OP_WAKE,      /* write PWR_MGMT_1 = RUN */
    ST3M_IMU_OP_IDENTIFY,  /* read WHO_AM_I into io.value */
    ST3M_IMU_OP_CONFIGURE, /* write the rate, filter, range and INT_ENABLE registers
                            * for st3m_imu_health_chip() (see firmware/teensy/mpu6050.cpp) */
    ST3M_IMU_OP_READ,      /* burst-read 15 bytes from INT_STATUS: io.value = INT_STATUS,
                            * io.accel / io.gyro = the sample (body FRD, bias not removed) */
    ST3M_IMU_OP_CHECK      /* read PWR_MGMT_1 into io.value and INT_ENABLE into io.value2 */
} st3m_imu_op_t;

typedef enum {
    ST3M_IMU_CHIP_UNKNOWN = 0,
    ST3M_IMU_CHIP_MPU6050 = 1, /* WHO_AM_I & 0x7E == 0x68 (MPU-6050, MPU-6000) */
    ST3M_IMU_CHIP_MPU6500 = 2  /* 0x70 MPU-6500, 0x71 MPU-9250, 0x73 MPU-9255 */
} st3m_imu_chip_t;

typedef enum {
    ST3M_IMU_STATE_RESET = 0,  /* next: device reset */
    ST3M_IMU_STATE_WAKE,       /* next: wake, once reset_us has passed */
    ST3M_IMU_STATE_IDENTIFY,   /* next: WHO_AM_I, once wake_us has passed */
    ST3M_IMU_STATE_CONFIGURE,  /* next: configuration */
    ST3M_IMU_STATE_RUN         /* after settle_us: reading samples (and calibrating until
                                * the bias is known) */
} st3m_imu_state_t;

/* The result of one operation, filled by the glue. */
typedef struct {
    bool ok;          /* the transaction completed: acknowledged, every byte read */
    uint8_t value;    /* IDENTIFY: WHO_AM_I; CHECK: PWR_MGMT_1; READ: INT_STATUS */
    uint8_t value2;   /* CHECK: INT_ENABLE */
    float accel[3];   /* READ: specific force, m/s^2, body FRD */
    float gyro[3];    /* READ: angular rate, rad/s, body FRD, bias not removed */
} st3m_imu_io_t;

typedef struct {
    uint32_t backoff_min_us;       /* wait after a first failed operation */
    uint32_t backoff_max_us;       /* longest wait (the doubling stops here) */
    uint32_t fault_after_failures; /* failed operations in a row while running -> re-initialise */
    uint32_t stale_after_reads;    /* reads in a row without DATA_RDY -> re-initialise */
    uint32_t frozen_after_samples; /* identical DATA_RDY samples in a row -> re-initialise */
    uint32_t check_period_us;      /* PWR_MGMT_1 / INT_ENABLE check period while running */
    uint32_t reset_us;             /* wait after the device reset */
    uint32_t wake_us;              /* wait after the wake-up */
    uint32_t settle_us;            /* wait after the configuration before samples count */
    uint32_t cal_us;               /* gyro calibration window */
    float cal_gyro_span_rad_s;     /* still: peak-to-peak of every gyro axis below this */
    float cal_accel_span_m_s2;     /* still: peak-to-peak of every accelerometer axis below this */
} st3m_imu_health_config_t;

/* Counters for a bench readout (never reset, wrap mod 2^32). */
typedef struct {
    uint32_t failed_ops;      /* operations the glue reported as failed */
    uint32_t stale_reads;     /* reads without DATA_RDY */
    uint32_t faults;          /* re-initialisations after a fault while running */
    uint32_t stale_faults;    /* ... of which for stale data */
    uint32_t frozen_faults;   /* ... for a frozen sample */
    uint32_t sleep_faults;    /* ... for PWR_MGMT_1 not RUN or INT_ENABLE cleared (reset, asleep) */
    uint32_t bad_who_am_i;    /* IDENTIFY answered with an unknown chip */
    uint32_t inits;           /* completed initialisations */
    uint32_t cal_restarts;    /* calibration windows restarted (motion, a failure, armed) */
} st3m_imu_health_counters_t;

typedef struct {
    st3m_imu_health_config_t cfg;
    st3m_imu_state_t state;
    st3m_imu_chip_t chip;
    uint32_t wait_until_us;       /* no operation before this (back-off or a device wait) */
    st3m_imu_op_t issued;         /* what st3m_imu_health_next last asked for */
    uint32_t failures;            /* consecutive failed operations */
    uint32_t stale;               /* consecutive reads without DATA_RDY */
    uint32_t frozen;              /* consecutive identical samples */
    uint32_t last_check_us;
    bool have_last;
    float last_accel[3];
    float last_gyro[3];
    /* calibration */
    bool calibrated;
    float bias[3];                /* rad/s, subtracted from every fed gyro sample */
    bool cal_active;
    uint32_t cal_start_us;
    uint32_t cal_n;
    float cal_sum[3];
    float cal_gmin[3], cal_gmax[3];
    float cal_amin[3], cal_amax[3];
    st3m_imu_health_counters_t counters;
} st3m_imu_health_t;

/* Defaults (the Teensy glue's): back-off 2 ms .. 100 ms, re-initialise after
 * 3 failures, 10 stale reads or 20 frozen samples, PWR_MGMT_1 and INT_ENABLE every 100 ms,
 * reset 100 ms, wake 10 ms, settle 200 ms, calibration 0.5 s still to within
 * 0.05 rad/s (2.9 deg/s) and 0.5 m/s^2 peak to peak. */
void st3m_imu_health_default_config(st3m_imu_health_config_t *cfg);

/* Start from power-on: RESET at once, no bias. NULL cfg = the defaults. */
void st3m_imu_health_init(st3m_imu_health_t *h, const st3m_imu_health_config_t *cfg, uint32_t now_us);

/* The operation to perform now (ST3M_IMU_OP_NONE: none this tick). */
st3m_imu_op_t st3m_imu_health_next(st3m_imu_health_t *h, uint32_t now_us);

/* Report the result of the operation st3m_imu_health_next returned, with
 * now_us the time the transaction ended (back-off and device waits count
 * from there: a failed transaction may itself have taken 50 ms). Returns
 * true when io holds a fresh sample to feed to the core, with the bias
 * removed from the gyro into gyro_out (rad/s); false otherwise (gyro_out
 * untouched). may_calibrate: the vehicle may be calibrated now (disarmed). */
bool st3m_imu_health_result(st3m_imu_health_t *h, st3m_imu_op_t op, const st3m_imu_io_t *io, uint32_t now_us,
                            bool may_calibrate, float gyro_out[3]);

/* Which family WHO_AM_I names. */
st3m_imu_chip_t st3m_imu_identify(uint8_t who_am_i);

/* The chip found by the last IDENTIFY (for CONFIGURE). */
st3m_imu_chip_t st3m_imu_health_chip(const st3m_imu_health_t *h);

/* Running, settled, calibrated and not missing: samples are being fed. */
bool st3m_imu_health_ok(const st3m_imu_health_t *h, uint32_t now_us);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_IMU_HEALTH_H */
