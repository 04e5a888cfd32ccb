#include "st3m_setup.h"

#include <math.h>
#include <string.h>

#include "st3m_outputs.h"
#include "st3m_vz.h"

/* One parameter: a float or an int8 at an offset of st3m_params_t. */
#define ST3M_SETUP_F_(name, field) {name, offsetof(st3m_params_t, field), 0u}
#define ST3M_SETUP_I8_(name, field) {name, offsetof(st3m_params_t, field), 1u}
static const struct {
    const char *name;
    size_t offset;
    uint8_t is_i8;
} st3m_setup_table_[ST3M_SETUP_N_PARAMS] = {
    ST3M_SETUP_F_("esc_min_us", esc_min_us),
    ST3M_SETUP_F_("esc_max_us", esc_max_us),
    ST3M_SETUP_F_("servo_center_us_1", servo_center_us[0]),
    ST3M_SETUP_F_("servo_center_us_2", servo_center_us[1]),
    ST3M_SETUP_F_("servo_us_per_rad_1", servo_us_per_rad[0]),
    ST3M_SETUP_F_("servo_us_per_rad_2", servo_us_per_rad[1]),
    ST3M_SETUP_F_("servo_min_us_1", servo_min_us[0]),
    ST3M_SETUP_F_("servo_min_us_2", servo_min_us[1]),
    ST3M_SETUP_F_("servo_max_us_1", servo_max_us[0]),
    ST3M_SETUP_F_("servo_max_us_2", servo_max_us[1]),
    ST3M_SETUP_F_("hover_throttle", hover_throttle),
    ST3M_SETUP_F_("accel_bias_x", accel_bias_m_s2[0]),
    ST3M_SETUP_F_("accel_bias_y", accel_bias_m_s2[1]),
    ST3M_SETUP_F_("accel_bias_z", accel_bias_m_s2[2]),
    ST3M_SETUP_F_("accel_scale_x", accel_scale[0]),
    ST3M_SETUP_F_("accel_scale_y", accel_scale[1]),
    ST3M_SETUP_F_("accel_scale_z", accel_scale[2]),
    ST3M_SETUP_I8_("axis_map_x", axis_map[0]),
    ST3M_SETUP_I8_("axis_map_y", axis_map[1]),
    ST3M_SETUP_I8_("axis_map_z", axis_map[2]),
};
#undef ST3M_SETUP_F_
#undef ST3M_SETUP_I8_

static void st3m_setup_apply_(st3m_fw_t *fw, const st3m_params_t *p);
static void st3m_setup_answer_value_(st3m_setup_t *s, st3m_fw_t *fw, size_t index, uint8_t result);
static void st3m_setup_answer_ack_(st3m_setup_t *s, st3m_fw_t *fw, const st3m_msg_t *req, uint8_t result);
static uint8_t st3m_setup_set_(st3m_setup_t *s, st3m_fw_t *fw, size_t index, float value);
static uint8_t st3m_setup_save_(st3m_setup_t *s, uint32_t now_us);
static uint8_t st3m_setup_test_(st3m_setup_t *s, const st3m_output_test_t *t, uint32_t now_us);

void st3m_setup_attach(st3m_setup_t *setup, st3m_fw_t *fw, const st3m_params_t *params,
                       st3m_params_status_t status, st3m_setup_store_fn store, void *store_ctx)
{
    memset(setup, 0, sizeof *setup);
    if (params != NULL) {
        setup->params = *params;
    } else {
        st3m_params_from_config(&fw->cfg, &setup->params);
    }
    setup->stored = setup->params;
    setup->load_status = (uint8_t)status;
    setup->store = store;
    setup->store_ctx = store_ctx;
    fw->setup = setup;
}

const char *st3m_setup_param_name(size_t i)
{
    return i < ST3M_SETUP_N_PARAMS ? st3m_setup_table_[i].name : NULL;
}

int st3m_setup_param_index(const char *name)
{
    size_t i;
    for (i = 0; i < ST3M_SETUP_N_PARAMS; ++i) {
        if (strcmp(name, st3m_setup_table_[i].name) == 0) {
            return (int)i;
        }
    }
    return -1;
}

bool st3m_setup_param_get(const st3m_params_t *p, size_t i, float *value)
{
    const uint8_t *base = (const uint8_t *)p;
    if (i >= ST3M_SETUP_N_PARAMS) {
        return false;
    }
    if (st3m_setup_table_[i].is_i8) {
        int8_t v;
        memcpy(&v, base + st3m_setup_table_[i].offset, sizeof v);
        *value = (float)v;
    } else {
        memcpy(value, base + st3m_setup_table_[i].offset, sizeof *value);
    }
    return true;
}

bool st3m_setup_param_put(st3m_params_t *p, size_t i, float value)
{
    uint8_t *base = (uint8_t *)p;
    if (i >= ST3M_SETUP_N_PARAMS) {
        return false;
    }
    if (st3m_setup_table_[i].is_i8) {
        int8_t v;
        if (!(isfinite(value) && value >= -127.0f && value <= 127.0f && value == rintf(value))) {
            return false;
        }
        v = (int8_t)value;
        memcpy(base + st3m_setup_table_[i].offset, &v, sizeof v);
    } else {
        memcpy(base + st3m_setup_table_[i].offset, &value, sizeof value);
    }
    return true;
}

const st3m_params_t *st3m_setup_params(const st3m_setup_t *setup) { return &setup->params; }

size_t st3m_setup_sizeof(int which)
{
    return which == 0 ? sizeof(st3m_setup_t) : which == 1 ? sizeof(st3m_params_t) : 0u;
}

bool st3m_setup_test_active(const st3m_setup_t *setup) { return setup->test_mask != 0u; }

/* The calibration in p, live in fw (DISARMED only): config, ESC and servo maps, hover throttle. */
static void st3m_setup_apply_(st3m_fw_t *fw, const st3m_params_t *p)
{
    int k;
    st3m_params_apply(p, &fw->cfg);
    fw->esc.min_us = fw->cfg.esc_min_us;
    fw->esc.max_us = fw->cfg.esc_max_us;
    for (k = 0; k < 2; ++k) {
        fw->servo[k].center_us = fw->cfg.servo_center_us[k];
        fw->servo[k].us_per_rad = fw->cfg.servo_us_per_rad[k];
        fw->servo[k].min_us = fw->cfg.servo_min_us[k];
        fw->servo[k].max_us = fw->cfg.servo_max_us[k];
    }
    st3m_vzc_init(&fw->vzc, fw->cfg.vz_kp, fw->cfg.vz_ki, fw->cfg.hover_throttle,
                  ST3M_FW_VZ_U_MIN_FRAC * fw->cfg.hover_throttle,
                  st3m_clampf(ST3M_FW_VZ_U_MAX_FRAC * fw->cfg.hover_throttle, 0.0f, 1.0f));
}

static void st3m_setup_answer_value_(st3m_setup_t *s, st3m_fw_t *fw, size_t index, uint8_t result)
{
    st3m_msg_t m;
    const char *name = st3m_setup_param_name(index);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_PARAM_VALUE;
    m.u.param_value.index = (uint16_t)(index > 0xFFFFu ? 0xFFFFu : index);
    m.u.param_value.count = (uint16_t)ST3M_SETUP_N_PARAMS;
    if (!st3m_setup_param_get(&s->params, index, &m.u.param_value.value)) {
        m.u.param_value.value = 0.0f;
    }
    m.u.param_value.result = result;
    m.u.param_value.load_status = s->load_status;
    m.u.param_value.unsaved = memcmp(&s->params, &s->stored, sizeof s->params) != 0 ? 1u : 0u;
    if (name != NULL) {
        size_t n = strlen(name);
        memcpy(m.u.param_value.name, name, n < ST3M_PARAM_NAME_SIZE ? n : ST3M_PARAM_NAME_SIZE);
    }
    (void)st3m_fw_queue_usb(fw, &m);
}

static void st3m_setup_answer_ack_(st3m_setup_t *s, st3m_fw_t *fw, const st3m_msg_t *req, uint8_t result)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_SETUP_ACK;
    m.u.setup_ack.request_type = req->type;
    m.u.setup_ack.result = result;
    m.u.setup_ack.request_seq = req->seq;
    m.u.setup_ack.load_status = s->load_status;
    (void)st3m_fw_queue_usb(fw, &m);
}

static uint8_t st3m_setup_set_(st3m_setup_t *s, st3m_fw_t *fw, size_t index, float value)
{
    st3m_params_t p = s->params;
    if (index >= ST3M_SETUP_N_PARAMS) {
        return ST3M_SETUP_UNKNOWN_PARAM;
    }
    if (!st3m_setup_param_put(&p, index, value) || st3m_params_check(&p, &fw->cfg) != 0) {
        return ST3M_SETUP_OUT_OF_RANGE;
    }
    s->params = p;
    st3m_setup_apply_(fw, &p);
    s->counters.params_set++;
    return ST3M_SETUP_OK;
}

static uint8_t st3m_setup_save_(st3m_setup_t *s, uint32_t now_us)
{
    uint8_t image[ST3M_PARAMS_IMAGE_SIZE];
    if (s->store == NULL) {
        return ST3M_SETUP_NO_STORE;
    }
    (void)st3m_params_encode(&s->params, image, sizeof image);
    if (!s->store(image, sizeof image, now_us, s->store_ctx)) {
        return ST3M_SETUP_STORE_FAILED;
    }
    s->stored = s->params;
    s->load_status = (uint8_t)ST3M_PARAMS_OK;
    s->counters.saves++;
    return ST3M_SETUP_OK;
}

static uint8_t st3m_setup_test_(st3m_setup_t *s, const st3m_output_test_t *t, uint32_t now_us)
{
    const uint8_t esc = (uint8_t)(t->mask & ST3M_OUTPUT_TEST_ESC_MASK);
    const uint8_t servo = (uint8_t)(t->mask & ST3M_OUTPUT_TEST_SERVO_MASK);
    if (t->mask == 0u) {
        s->test_mask = 0u; /* stop */
        return ST3M_SETUP_OK;
    }
    if ((t->mask & (uint8_t)~(ST3M_OUTPUT_TEST_ESC_MASK | ST3M_OUTPUT_TEST_SERVO_MASK)) != 0u ||
        (esc != 0u && servo != 0u) || t->duration_ms == 0u || t->duration_ms > ST3M_OUTPUT_TEST_MAX_MS ||
        !isfinite(t->value)) {
        return ST3M_SETUP_BAD_REQUEST;
    }
    if (esc != 0u ? !(t->value >= 0.0f && t->value <= 1.0f)
                  : !(t->value >= ST3M_SETUP_SERVO_PULSE_MIN_US && t->value <= ST3M_SETUP_SERVO_PULSE_MAX_US)) {
        return ST3M_SETUP_BAD_REQUEST;
    }
    s->test_mask = t->mask;
    s->test_value = t->value;
    s->test_start_us = now_us;
    s->test_duration_us = (uint32_t)t->duration_ms * 1000u;
    s->counters.tests++;
    return ST3M_SETUP_OK;
}

void st3m_setup_on_msg(st3m_setup_t *s, st3m_fw_t *fw, int port, const st3m_msg_t *msg, uint32_t now_us)
{
    const bool disarmed = fw->fs.state == ST3M_STATE_DISARMED;
    uint8_t r;
    if (port != ST3M_FW_PORT_USB || msg->flags != 0u) {
        s->counters.refused_port++;
        return;
    }
    if (!disarmed) {
        s->counters.refused_armed++;
        s->test_mask = 0u;
    }
    switch (msg->type) {
    case ST3M_MSG_PARAM_GET:
        st3m_setup_answer_value_(s, fw, msg->u.param_get.index,
                                 !disarmed ? (uint8_t)ST3M_SETUP_REFUSED_ARMED
                                 : msg->u.param_get.index < ST3M_SETUP_N_PARAMS ? (uint8_t)ST3M_SETUP_OK
                                                                                : (uint8_t)ST3M_SETUP_UNKNOWN_PARAM);
        break;
    case ST3M_MSG_PARAM_SET:
        r = disarmed ? st3m_setup_set_(s, fw, msg->u.param_set.index, msg->u.param_set.value)
                     : (uint8_t)ST3M_SETUP_REFUSED_ARMED;
        st3m_setup_answer_value_(s, fw, msg->u.param_set.index, r);
        break;
    case ST3M_MSG_PARAM_SAVE:
        r = disarmed ? st3m_setup_save_(s, now_us) : (uint8_t)ST3M_SETUP_REFUSED_ARMED;
        st3m_setup_answer_ack_(s, fw, msg, r);
        break;
    case ST3M_MSG_OUTPUT_TEST:
        r = disarmed ? st3m_setup_test_(s, &msg->u.output_test, now_us) : (uint8_t)ST3M_SETUP_REFUSED_ARMED;
        st3m_setup_answer_ack_(s, fw, msg, r);
        break;
    default:
        break;
    }
}

void st3m_setup_on_update(st3m_setup_t *s, const st3m_fw_t *fw, uint8_t state, uint32_t now_us,
                          st3m_fw_outputs_t *out)
{
    int k;
    if (s->test_mask == 0u) {
        return;
    }
    if (state != ST3M_STATE_DISARMED || (uint32_t)(now_us - s->test_start_us) >= s->test_duration_us) {
        s->test_mask = 0u; /* ended: the outputs computed by the core stand */
        return;
    }
    for (k = 0; k < 3; ++k) {
        if (s->test_mask & (1u << k)) {
            out->throttle[k] = s->test_value;
            out->esc_us[k] = st3m_esc_pulse_us(&fw->esc, s->test_value);
        }
    }
    for (k = 0; k < 2; ++k) {
        if (s->test_mask & (1u << (3 + k))) {
            out->servo_us[k] = s->test_value;
        }
    }
}
