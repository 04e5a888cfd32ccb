/* st3m_land: the one land detector (is the vehicle resting on the ground?), for every landing.
 *
 * Altitude cannot decide it: a GPS-class source is off by a metre in height,
 * so a landing that trusts altitude either pushes into the ground or stops
 * above it. The detector decides from the IMU alone, in three steps:
 *
 *   1. an impact: a sample of |specific force| more than impact_m_s2 above g
 *      (the gear meeting the ground), seen since the last re-arm;
 *   2. stillness: over a sliding window (ST3M_LAND_BUCKETS buckets of
 *      bucket_us) the mean of |f| is within accel_tol_m_s2 of g, its standard
 *      deviation below accel_std_m_s2 and the RMS of |gyro| below
 *      gyro_max_rad_s, and this has held for still_us;
 *   3. a throttle probe: stillness cannot tell a vehicle resting on its gear
 *      from one in a steady descent (both read |f| = g), so the caller lowers
 *      the thrust while st3m_land_step() says PROBING. In the air |f| then
 *      falls below g - accel_tol_m_s2 (AIRBORNE at once: the detector
 *      re-arms and the descent goes on); on the ground the gear keeps it at
 *      g, and after probe_us the verdict is LANDED.
 *
 * With probe_on_impact the probe begins at the impact itself (the hint
 * true), and stillness is judged under the lowered thrust: the controller's
 * own command on the gear (a reference below the ground winds it up) may
 * rock the airframe, the probe's balanced low thrust lets it settle. LANDED
 * then needs probe_us of probe and still_us of stillness; a probe that finds
 * no stillness within probe_max_us gives up (AIRBORNE, the impact forgotten).
 * In that mode a probe begun by stillness alone (still_noimpact_us) is judged
 * the same way: a vehicle tipped onto two legs by its controller settles
 * back onto three under the probe, and that is not a reason to give up.
 *
 * A gust or a hard manoeuvre may give an impact, and a hover after it is
 * still; the probe is what finds it airborne. With still_noimpact_us > 0 a
 * stillness that long starts a probe without an impact too (a touchdown too
 * gentle to register), and only while the caller's hint allows. The hint is
 * the caller's weak altitude evidence (the estimate below a few metres and a
 * descent commanded): false never lets a probe begin, true never decides.
 *
 * Plain C99, no globals, no heap; time is an argument (u32 microseconds,
 * differences modulo 2^32).
 */
#ifndef ST3M_LAND_H
#define ST3M_LAND_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_LAND_BUCKETS 8 /* the stillness window is this many buckets of bucket_us */

typedef struct {
    float impact_m_s2;       /* |f| - g above this (sample and fast low-pass): an impact; 0: none needed */
    float accel_tol_m_s2;    /* still: |window mean of |f| - g| below this; probe: fast |f| below g - this */
    float accel_std_m_s2;    /* still: standard deviation of |f| over the window below this */
    float gyro_max_rad_s;    /* still: RMS of |gyro| over the window below this */
    float lpf_tau_s;         /* time constant of the fast |f| low-pass (impact and probe), s */
    uint32_t bucket_us;      /* one window bucket; the window is ST3M_LAND_BUCKETS of them */
    uint32_t still_us;       /* the window still this long before a probe */
    uint32_t still_noimpact_us; /* still this long (hint true) starts a probe without an impact; 0: never */
    uint32_t probe_us;       /* the probe's length */
    uint32_t probe_on_impact; /* 1: the probe begins at the impact (hint true); 0: after still_us */
    uint32_t probe_max_us;   /* a probe begun at the impact gives up after this without stillness */
} st3m_land_config_t;

/* Bounds: a sample beyond them is refused by st3m_land_feed() (no IMU reads it; a corrupt one would
 * poison the low-pass), and a probe shorter than ST3M_LAND_PROBE_MIN_US (or 5 low-pass time
 * constants) is refused by st3m_land_config_valid(): a fall could not show in it. */
#define ST3M_LAND_ACCEL_MAX_M_S2 1000.0f
#define ST3M_LAND_GYRO_MAX_RAD_S 100.0f
#define ST3M_LAND_PROBE_MIN_US 100000u

/* Verdicts of st3m_land_step(). */
enum {
    ST3M_LAND_AIRBORNE = 0, /* fly as usual */
    ST3M_LAND_PROBING = 1,  /* lower the thrust to the probe level */
    ST3M_LAND_LANDED = 2    /* resting on the ground: idle the motors and disarm */
};

typedef struct {
    float sum;   /* sum of |f| - g, m/s^2 */
    float sum2;  /* sum of (|f| - g)^2 */
    float wsum2; /* sum of |gyro|^2, rad^2/s^2 */
    uint32_t n;
} st3m_land_bucket_t;

typedef struct {
    st3m_land_config_t cfg;
    st3m_land_bucket_t ring[ST3M_LAND_BUCKETS]; /* completed buckets */
    uint32_t ring_count;                        /* how many of them are filled (<= ST3M_LAND_BUCKETS) */
    uint32_t ring_head;                         /* the next to overwrite */
    st3m_land_bucket_t cur;                     /* the bucket being filled */
    uint32_t cur_start_us;
    float f_fast;         /* fast low-pass of |f|, m/s^2 */
    bool have_sample;
    uint32_t last_us;
    bool still;           /* the window's verdict after the last sample */
    uint32_t still_since_us;
    bool impact_seen;     /* since the last re-arm */
    bool probing;
    bool settling;        /* the probe began at the impact: stillness is judged under it */
    uint32_t probe_since_us;
    uint32_t impacts;     /* counters (since init): impacts seen, probes begun, probes that found air */
    uint32_t probes;
    uint32_t probes_airborne;
} st3m_land_t;

/* The defaults of the controlled landing (the values st3m_land_default_config sets, documented there). */
void st3m_land_default_config(st3m_land_config_t *cfg);

/* Whether a config is usable: finite, non-negative thresholds, tolerances > 0, bucket_us > 0. */
bool st3m_land_config_valid(const st3m_land_config_t *cfg);

/* Start empty (no window yet); an invalid cfg is replaced by the defaults (returns false). */
bool st3m_land_init(st3m_land_t *ld, const st3m_land_config_t *cfg);

/* Forget the impact, the stillness timer and any probe (the window stays): called when a
 * landing or a failsafe descent begins, and by the detector when a probe finds air. */
void st3m_land_rearm(st3m_land_t *ld);

/* One IMU sample (body axes, m/s^2 and rad/s) at now_us. Non-finite values are refused (false). */
bool st3m_land_feed(st3m_land_t *ld, const float accel[3], const float gyro[3], uint32_t now_us);

/* The verdict at now_us (once per control tick). `hint`: the caller's weak altitude evidence
 * (pass true where there is none, as the failsafe descent does). */
uint8_t st3m_land_step(st3m_land_t *ld, uint32_t now_us, bool hint);

/* The window's figures (mean |f| - g, std of |f|, RMS |gyro|; NaN without a full window). */
void st3m_land_window(const st3m_land_t *ld, float *mean_m_s2, float *std_m_s2, float *gyro_rms_rad_s);

/* What the detector holds: out[0] impacts, [1] probes begun, [2] probes that found air (counts
 * since init), [3] flags: bit 0 impact seen since the re-arm, bit 1 still, bit 2 probing. */
void st3m_land_info(const st3m_land_t *ld, uint32_t out[4]);

/* sizeof(st3m_land_t): host bindings allocate it as opaque bytes. */
uint32_t st3m_land_sizeof(void);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_LAND_H */
