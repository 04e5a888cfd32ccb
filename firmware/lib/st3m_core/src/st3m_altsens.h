/* st3m_altsens: the optional height sensors on the vehicle (a barometer and a
 * downward range finder), between the glue that reads them and the two users
 * of their readings:
 *
 *   - the on-board navigation filter (st3m_nav, in st3m_onboard_t): every
 *     valid reading is fused at its read time (baro sigma
 *     ST3M_ALTSENS_BARO_SIGMA_M, range ST3M_ALTSENS_RANGE_SIGMA_M plus
 *     ST3M_ALTSENS_RANGE_SIGMA_FRAC of the range);
 *   - the ground station: ALT_SENSORS (protocol/SPEC.md, 0x84) every
 *     ST3M_ALTSENS_PERIOD_US (10 Hz) with the newest reading of each, sent
 *     only when a sensor is present and a reading is new since the last one.
 *
 * A sensor is present when the glue found it at boot (st3m_altsens_present);
 * an absent sensor is never fused and is reported as absent in the flags.
 * Plain C99, no globals; time is an argument.
 */
#ifndef ST3M_ALTSENS_H
#define ST3M_ALTSENS_H

#include <stdbool.h>
#include <stdint.h>

#include "st3m_nav.h"
#include "st3m_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_ALTSENS_PERIOD_US 100000u     /* ALT_SENSORS at 10 Hz (SPEC.md bandwidth budget) */
#define ST3M_ALTSENS_BARO_SIGMA_M 0.15f    /* BMP388 class in flight (st3m.sim.altsensors) */
#define ST3M_ALTSENS_RANGE_SIGMA_M 0.02f   /* VL53L1X: +-20 mm */
#define ST3M_ALTSENS_RANGE_SIGMA_FRAC 0.005f
#define ST3M_ALTSENS_RANGE_MAX_M 4.0f      /* longer readings are refused as invalid */
#define ST3M_ALTSENS_ALT_MAX_M 10000.0f    /* |baro altitude| beyond this is refused */

typedef struct {
    st3m_alt_sensors_t last; /* newest readings and the flags sent */
    bool fresh;              /* a reading since the last ALT_SENSORS */
    bool sent_once;
    uint32_t last_tx_us;
    uint32_t n_baro, n_range;  /* valid readings taken */
    uint32_t n_invalid;        /* readings refused (absent sensor, flagged invalid, out of bounds) */
} st3m_altsens_t;

void st3m_altsens_init(st3m_altsens_t *a);

/* Which sensors the glue found at boot. */
void st3m_altsens_present(st3m_altsens_t *a, bool baro, bool range);

/* A baro reading (altitude up above its reference, m) taken at now_us; valid is the
 * glue's verdict. Fused into nav (may be NULL) when present, valid and finite. */
void st3m_altsens_baro(st3m_altsens_t *a, st3m_nav_t *nav, float alt_m, bool valid, uint32_t now_us);

/* A range reading (slant range, m) taken at now_us, the same way. */
void st3m_altsens_range(st3m_altsens_t *a, st3m_nav_t *nav, float range_m, bool valid, uint32_t now_us);

/* True when an ALT_SENSORS is due at now_us (out filled): a sensor present, a new
 * reading, and ST3M_ALTSENS_PERIOD_US since the last one. */
bool st3m_altsens_due(st3m_altsens_t *a, uint32_t now_us, st3m_alt_sensors_t *out);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_ALTSENS_H */
