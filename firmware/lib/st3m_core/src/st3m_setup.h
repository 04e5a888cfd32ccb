/* st3m_setup: parameters and bench outputs over USB, for bringing up an airframe.
 *
 * The setup messages (protocol/SPEC.md "Setup messages"): PARAM_GET,
 * PARAM_SET, PARAM_SAVE and OUTPUT_TEST, answered with PARAM_VALUE or
 * SETUP_ACK on the USB port. As KEY_SET / KEY_CLEAR, they are taken only
 * from the USB port and only unauthenticated (flags 0): from the radio port
 * they are counted (refused_port, in STATUS.auth_rejected) and never
 * answered. On USB while the vehicle is not DISARMED they change nothing and
 * are answered with result ST3M_SETUP_REFUSED_ARMED.
 *
 * Parameters are the stored calibration (st3m_params_t), one float each, by
 * index (st3m_setup_param_name). A PARAM_SET is checked with
 * st3m_params_check (which runs st3m_fw_config_check, ST3M_FW_CONFIG_BAD):
 * a value that fails changes nothing. An accepted one is live at once (ESC
 * range, servo calibration, hover throttle; the IMU correction is applied by
 * the glue through st3m_setup_params). PARAM_SAVE writes the image
 * (st3m_params_encode) through the storage callback.
 *
 * OUTPUT_TEST drives ESCs (throttle through the ESC calibration) or tilt
 * servos (raw pulse) for at most ST3M_OUTPUT_TEST_MAX_MS while DISARMED:
 * the pulses replace the idle outputs in st3m_fw_update until the duration
 * ends, a stop (mask 0) arrives, or the state leaves DISARMED. That is the
 * motor test and the ESC range calibration (throttle 1, then 0).
 *
 * Time is an argument; there are no globals: the device owns a st3m_setup_t
 * and attaches it with st3m_setup_attach.
 */
#ifndef ST3M_SETUP_H
#define ST3M_SETUP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "st3m_fw.h"
#include "st3m_params.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Parameters by index (declaration order of st3m_params_t, arrays by element). */
#define ST3M_SETUP_N_PARAMS 20u

#define ST3M_SETUP_SERVO_PULSE_MIN_US 500.0f
#define ST3M_SETUP_SERVO_PULSE_MAX_US 2500.0f

/* Store the ST3M_PARAMS_IMAGE_SIZE-byte image; true when it was written (and
 * read back equal). Called from st3m_fw_rx_port, while DISARMED. */
typedef bool (*st3m_setup_store_fn)(const uint8_t *image, size_t len, uint32_t now_us, void *ctx);

typedef struct {
    uint32_t refused_port;   /* setup frames off USB or authenticated: not answered */
    uint32_t refused_armed;  /* setup frames while not DISARMED: answered, nothing changed */
    uint32_t params_set;     /* PARAM_SETs accepted */
    uint32_t saves;          /* PARAM_SAVEs stored */
    uint32_t tests;          /* OUTPUT_TESTs started */
} st3m_setup_counters_t;

typedef struct st3m_setup {
    st3m_params_t params;       /* live */
    st3m_params_t stored;       /* what the storage holds (the defaults after a failed load) */
    uint8_t load_status;        /* st3m_params_status_t of the image at power-on; OK after a save */
    st3m_setup_store_fn store;  /* NULL: PARAM_SAVE answers ST3M_SETUP_NO_STORE */
    void *store_ctx;
    /* the bench output test */
    uint8_t test_mask;          /* 0: none running */
    float test_value;
    uint32_t test_start_us;
    uint32_t test_duration_us;
    st3m_setup_counters_t counters;
} st3m_setup_t;

/*
 * Attach setup to fw: params and status are what st3m_params_load gave at
 * power-on (params = the defaults with a status other than OK; NULL params:
 * st3m_params_from_config(&fw->cfg)). store may be NULL. fw keeps the pointer.
 */
void st3m_setup_attach(st3m_setup_t *setup, st3m_fw_t *fw, const st3m_params_t *params,
                       st3m_params_status_t status, st3m_setup_store_fn store, void *store_ctx);

/* Name of parameter i ("esc_min_us", "servo_center_us_1", ...), NULL past the last. */
const char *st3m_setup_param_name(size_t i);
/* Index of the parameter called name, or -1. */
int st3m_setup_param_index(const char *name);
/* Its value in p (integers as floats); false past the last. */
bool st3m_setup_param_get(const st3m_params_t *p, size_t i, float *value);
/* p with parameter i set to value; false if i is unknown or the value is not
 * representable (an axis map entry not an integer). Not range-checked. */
bool st3m_setup_param_put(st3m_params_t *p, size_t i, float value);

/* The live parameters (the glue maps IMU samples with them). */
const st3m_params_t *st3m_setup_params(const st3m_setup_t *setup);

/* Called by st3m_fw: one setup frame (type 0x10..0x1F) from a port. */
void st3m_setup_on_msg(st3m_setup_t *setup, st3m_fw_t *fw, int port, const st3m_msg_t *msg, uint32_t now_us);
/* Called by st3m_fw_update with the state reached: replaces out's idle
 * pulses while a test runs and the state is DISARMED; ends it otherwise. */
void st3m_setup_on_update(st3m_setup_t *setup, const st3m_fw_t *fw, uint8_t state, uint32_t now_us,
                          st3m_fw_outputs_t *out);
/* sizeof st3m_setup_t (which 0) and st3m_params_t (which 1), for the host binding; 0 otherwise. */
size_t st3m_setup_sizeof(int which);

/* Whether a bench output test is running (as of the last update). */
bool st3m_setup_test_active(const st3m_setup_t *setup);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_SETUP_H */
