/* st3m_failsafe: the vehicle state machine of the portable core.
 *
 *   DISARMED --ARM (link fresh, throttles idle, IMU ok)--> ARMED
 *   ARMED --no valid COMMAND for link_timeout_us--> FAILSAFE_HOLD
 *   FAILSAFE_HOLD --hold_us--> FAILSAFE_DESCEND
 *   FAILSAFE_DESCEND --touchdown or descend_max_us--> DISARMED
 *   FAILSAFE_* --valid COMMANDs spanning recovery_us--> ARMED
 *   any --DISARM--> DISARMED (immediately)
 *
 * Time is an argument (microseconds of a free-running u32 clock; differences
 * are taken modulo 2^32, so the Teensy's micros() wrap after 71 min is
 * harmless). Nothing here reads a clock or a pin.
 */
#ifndef ST3M_FAILSAFE_H
#define ST3M_FAILSAFE_H

#include <stdbool.h>
#include <stdint.h>

#include "st3m_protocol.h" /* ST3M_STATE_*: the TELEMETRY state field */

#ifdef __cplusplus
extern "C" {
#endif

/* One of the protocol's ST3M_STATE_* values (TELEMETRY state field). */
typedef uint8_t st3m_state_t;

typedef struct {
    uint32_t link_timeout_us;      /* no valid COMMAND this long -> FAILSAFE_HOLD (100 ms) */
    uint32_t hold_us;              /* FAILSAFE_HOLD -> FAILSAFE_DESCEND after this long (1 s) */
    uint32_t descend_max_us;       /* FAILSAFE_DESCEND -> DISARMED after this long at the latest */
    uint32_t recovery_us;          /* valid commands must span this long to leave failsafe (200 ms) */
    uint32_t recovery_max_gap_us;  /* a larger gap between valid commands restarts that span */
} st3m_failsafe_config_t;

/* The touchdown verdict st3m_failsafe_update() takes comes from the one land detector,
 * st3m_land.h (impact, stillness, throttle probe). */

typedef struct {
    st3m_failsafe_config_t cfg;
    st3m_state_t state;
    uint32_t state_since_us;      /* when the current state was entered */
    bool have_cmd;                /* a valid COMMAND has ever been received */
    uint32_t last_cmd_us;         /* time of the last valid COMMAND */
    bool streak;                  /* a run of valid commands is under way */
    uint32_t streak_start_us;     /* first valid command of that run */
} st3m_failsafe_t;

void st3m_failsafe_init(st3m_failsafe_t *fs, const st3m_failsafe_config_t *cfg, uint32_t now_us);

/* The link is fresh: a valid COMMAND arrived less than link_timeout_us ago. */
bool st3m_failsafe_link_fresh(const st3m_failsafe_t *fs, uint32_t now_us);

/* A valid COMMAND arrived at now_us. */
void st3m_failsafe_on_valid_command(st3m_failsafe_t *fs, uint32_t now_us);

/* A COMMAND was rejected at now_us: the recovery run restarts. */
void st3m_failsafe_on_rejected_command(st3m_failsafe_t *fs);

/* ARM frame. arm = false disarms at once from any state (returns true).
 * arm = true is accepted only from DISARMED, with the link fresh and
 * `may_arm` (the caller's checks: commanded throttles idle, IMU healthy);
 * from ARMED it is a no-op that returns true; in failsafe it returns false
 * (recovery is by commands, not by ARM). */
bool st3m_failsafe_on_arm(st3m_failsafe_t *fs, bool arm, bool may_arm, uint32_t now_us);

/* Advance timers at now_us. `touchdown` is the detector's verdict. Returns
 * the state after the update. */
st3m_state_t st3m_failsafe_update(st3m_failsafe_t *fs, uint32_t now_us, bool touchdown);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_FAILSAFE_H */
