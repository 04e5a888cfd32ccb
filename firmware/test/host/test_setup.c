/* test_setup.c: parameters and bench outputs over USB (st3m_setup.h), with the clock stepped.
 *
 * PARAM_GET / PARAM_SET / PARAM_SAVE and OUTPUT_TEST are taken only from the
 * USB port while DISARMED; a bad value changes nothing; a save goes through
 * the storage callback with the time; a test drives the outputs for its
 * duration and no longer; a corrupt stored image is reported to the ground. */
#include <string.h>

#include "fw_test.h"
#include "st3m_ahrs.h"
#include "st3m_crc32.h"
#include "st3m_fw.h"
#include "st3m_params.h"
#include "st3m_setup.h"

#define MS 1000u

static st3m_fw_t fw;
static st3m_setup_t setup;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;

/* The fake EEPROM behind the storage callback. */
static uint8_t eeprom[ST3M_PARAMS_IMAGE_SIZE];
static int store_calls;
static int store_fails;       /* 1: the next writes fail */
static uint32_t store_now_us; /* the time the last write was given */

static bool fake_store(const uint8_t *image, size_t len, uint32_t now_us, void *ctx)
{
    int *tag = (int *)ctx;
    store_calls++;
    store_now_us = now_us;
    FW_CHECK_EQ_INT(*tag, 42);
    FW_CHECK_EQ_INT(len, ST3M_PARAMS_IMAGE_SIZE);
    if (store_fails) {
        return false;
    }
    memcpy(eeprom, image, len);
    return true;
}
static int store_tag = 42;

static void imu_level(void)
{
    float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    st3m_fw_imu_sample(&fw, f, w, now);
}

static void send(st3m_msg_t m, int port)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n;
    m.seq = seq++;
    n = st3m_encode(&m, frame, sizeof frame);
    FW_CHECK(n > 0u);
    st3m_fw_rx_port(&fw, port, frame, n, now);
}

/* The answers waiting on the USB port (at most max); returns how many. */
static st3m_parser_t usb_down;
static size_t usb_answers(st3m_msg_t *msgs, size_t max)
{
    uint8_t buf[512];
    size_t n = st3m_fw_tx_port(&fw, ST3M_FW_PORT_USB, buf, sizeof buf), k, got = 0;
    for (k = 0; k < n; ++k) {
        st3m_msg_t m;
        if (st3m_parser_feed(&usb_down, buf[k], &m) == ST3M_PARSE_MESSAGE && got < max) {
            msgs[got++] = m;
        }
    }
    return got;
}

static st3m_msg_t get_msg(uint16_t index)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_PARAM_GET;
    m.u.param_get.index = index;
    return m;
}

static st3m_msg_t set_msg(uint16_t index, float v)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_PARAM_SET;
    m.u.param_set.index = index;
    m.u.param_set.value = v;
    return m;
}

static st3m_msg_t test_msg(uint8_t mask, float v, uint16_t ms)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_OUTPUT_TEST;
    m.u.output_test.mask = mask;
    m.u.output_test.value = v;
    m.u.output_test.duration_ms = ms;
    return m;
}

static st3m_msg_t save_msg(void)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_PARAM_SAVE;
    return m;
}

/* Exactly one answer on USB, of this type. */
static st3m_msg_t one_answer(uint8_t type)
{
    st3m_msg_t a[4];
    size_t n = usb_answers(a, 4);
    FW_CHECK_EQ_INT(n, 1);
    FW_CHECK_EQ_INT(a[0].type, type);
    return a[0];
}

static void tick(uint32_t ms, int cmd)
{
    uint32_t i;
    uint8_t sink[2048];
    for (i = 0; i < ms; ++i) {
        now += MS;
        imu_level();
        if (cmd && (now / MS) % 10u == 0u) {
            st3m_msg_t c;
            memset(&c, 0, sizeof c);
            c.type = ST3M_MSG_COMMAND;
            send(c, ST3M_FW_PORT_RADIO);
        }
        st3m_fw_update(&fw, now, &out);
        (void)st3m_fw_tx(&fw, sink, sizeof sink);
    }
}

static void reset(const st3m_params_t *p, st3m_params_status_t status, int with_store)
{
    now = 5000000u;
    seq = 0;
    store_calls = store_fails = 0;
    memset(eeprom, 0xFF, sizeof eeprom);
    st3m_parser_init(&usb_down);
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_setup_attach(&setup, &fw, p, status, with_store ? fake_store : NULL, &store_tag);
    tick(1, 0);
}

static void arm(void)
{
    st3m_msg_t m;
    tick(50, 1);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    m.u.arm.arm = 1;
    send(m, ST3M_FW_PORT_RADIO);
    tick(1, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
}

static void test_table(void)
{
    size_t i;
    st3m_params_t p, q;
    st3m_fw_config_t d;
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    for (i = 0; i < ST3M_SETUP_N_PARAMS; ++i) {
        float v;
        FW_CHECK(st3m_setup_param_name(i) != NULL);
        FW_CHECK(strlen(st3m_setup_param_name(i)) < ST3M_PARAM_NAME_SIZE);
        FW_CHECK_EQ_INT(st3m_setup_param_index(st3m_setup_param_name(i)), (long)i);
        FW_CHECK(st3m_setup_param_get(&p, i, &v));
        q = p;
        FW_CHECK(st3m_setup_param_put(&q, i, v)); /* every value goes back as it came */
        FW_CHECK(memcmp(&p, &q, sizeof p) == 0);
    }
    FW_CHECK(st3m_setup_param_name(ST3M_SETUP_N_PARAMS) == NULL);
    FW_CHECK_EQ_INT(st3m_setup_param_index("no_such"), -1);
    FW_CHECK_EQ_INT(st3m_setup_param_index("servo_us_per_rad_2"), 5);
    FW_CHECK(!st3m_setup_param_put(&q, 17, 1.5f)); /* axis map entries are integers */
}

static void test_get_set_save(void)
{
    st3m_msg_t a;
    st3m_params_t p;
    st3m_fw_config_t d, cfg;
    const int i_max = st3m_setup_param_index("esc_max_us");
    reset(NULL, ST3M_PARAMS_OK, 1);

    send(get_msg((uint16_t)i_max), ST3M_FW_PORT_USB);
    a = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(a.u.param_value.result, ST3M_SETUP_OK);
    FW_CHECK_EQ_INT(a.u.param_value.index, i_max);
    FW_CHECK_EQ_INT(a.u.param_value.count, ST3M_SETUP_N_PARAMS);
    FW_CHECK_NEAR(a.u.param_value.value, fw.cfg.esc_max_us, 0.0);
    FW_CHECK(strcmp(a.u.param_value.name, "esc_max_us") == 0);
    FW_CHECK_EQ_INT(a.u.param_value.unsaved, 0);

    send(get_msg(ST3M_SETUP_N_PARAMS), ST3M_FW_PORT_USB);
    a = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(a.u.param_value.result, ST3M_SETUP_UNKNOWN_PARAM);
    FW_CHECK_EQ_INT(a.u.param_value.name[0], 0);

    /* accepted: live at once (the ESC map), unsaved */
    send(set_msg((uint16_t)i_max, 1900.0f), ST3M_FW_PORT_USB);
    a = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(a.u.param_value.result, ST3M_SETUP_OK);
    FW_CHECK_NEAR(a.u.param_value.value, 1900.0, 0.0);
    FW_CHECK_EQ_INT(a.u.param_value.unsaved, 1);
    FW_CHECK_NEAR(fw.esc.max_us, 1900.0, 0.0);
    FW_CHECK_NEAR(fw.cfg.esc_max_us, 1900.0, 0.0);

    /* refused by the config check: nothing changes, the answer holds the value kept */
    send(set_msg((uint16_t)i_max, 2400.0f), ST3M_FW_PORT_USB); /* above ST3M_FW_ESC_MAX_PULSE_US */
    a = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(a.u.param_value.result, ST3M_SETUP_OUT_OF_RANGE);
    FW_CHECK_NEAR(a.u.param_value.value, 1900.0, 0.0);
    FW_CHECK_NEAR(fw.esc.max_us, 1900.0, 0.0);
    send(set_msg(0, 1950.0f), ST3M_FW_PORT_USB); /* esc_min above esc_max */
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_OUT_OF_RANGE);
    send(set_msg((uint16_t)st3m_setup_param_index("axis_map_y"), 1.0f), ST3M_FW_PORT_USB); /* not a permutation */
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_OUT_OF_RANGE);
    send(set_msg((uint16_t)st3m_setup_param_index("accel_scale_x"), 0.5f), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_OUT_OF_RANGE);
    send(set_msg((uint16_t)st3m_setup_param_index("hover_throttle"), 0.0f / 0.0f), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_OUT_OF_RANGE);
    send(set_msg(999, 1.0f), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_UNKNOWN_PARAM);
    FW_CHECK_EQ_INT(setup.counters.params_set, 1);

    /* a servo centre is live too */
    send(set_msg((uint16_t)st3m_setup_param_index("servo_center_us_2"), 1555.0f), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_OK);
    FW_CHECK_NEAR(fw.servo[1].center_us, 1555.0, 0.0);

    /* the save: the callback is given the image and the time; the image loads back */
    now += 123u;
    send(save_msg(), ST3M_FW_PORT_USB);
    a = one_answer(ST3M_MSG_SETUP_ACK);
    FW_CHECK_EQ_INT(a.u.setup_ack.request_type, ST3M_MSG_PARAM_SAVE);
    FW_CHECK_EQ_INT(a.u.setup_ack.result, ST3M_SETUP_OK);
    FW_CHECK_EQ_INT(a.u.setup_ack.request_seq, (uint16_t)(seq - 1u));
    FW_CHECK_EQ_INT(store_calls, 1);
    FW_CHECK_EQ_INT(store_now_us, now);
    st3m_fw_default_config(&d);
    FW_CHECK_EQ_INT(st3m_params_load(eeprom, sizeof eeprom, &d, &p, &cfg), ST3M_PARAMS_OK);
    FW_CHECK_NEAR(cfg.esc_max_us, 1900.0, 0.0);
    FW_CHECK_NEAR(cfg.servo_center_us[1], 1555.0, 0.0);
    send(get_msg(0), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.unsaved, 0);

    /* a failed write: reported, still unsaved after a change */
    send(set_msg((uint16_t)i_max, 2000.0f), ST3M_FW_PORT_USB);
    (void)one_answer(ST3M_MSG_PARAM_VALUE);
    store_fails = 1;
    send(save_msg(), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_STORE_FAILED);
    send(get_msg(0), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.unsaved, 1);
    FW_CHECK_NEAR(cfg.esc_max_us, 1900.0, 0.0);

    /* no storage at all */
    reset(NULL, ST3M_PARAMS_OK, 0);
    send(save_msg(), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_NO_STORE);
}

static void test_refusals(void)
{
    st3m_msg_t a[4], m;
    const int i_max = st3m_setup_param_index("esc_max_us");
    st3m_fw_counters_t c;
    reset(NULL, ST3M_PARAMS_OK, 1);

    /* the radio port: nothing changes, nothing answers, counted (STATUS.auth_rejected) */
    send(set_msg((uint16_t)i_max, 1900.0f), ST3M_FW_PORT_RADIO);
    send(get_msg(0), ST3M_FW_PORT_RADIO);
    send(save_msg(), ST3M_FW_PORT_RADIO);
    send(test_msg(0x07u, 0.5f, 1000u), ST3M_FW_PORT_RADIO);
    tick(5, 0);
    FW_CHECK_EQ_INT(usb_answers(a, 4), 0);
    FW_CHECK(fw.esc.max_us != 1900.0f);
    FW_CHECK_EQ_INT(store_calls, 0);
    FW_CHECK(!st3m_setup_test_active(&setup));
    FW_CHECK_NEAR(out.throttle[0], 0.0, 0.0);
    FW_CHECK_EQ_INT(setup.counters.refused_port, 4);

    /* an authenticated setup frame on USB is refused as well (flags must be 0) */
    {
        st3m_hmac_key_t k;
        uint8_t kb[32] = {0}, frame[ST3M_PROTO_MAX_FRAME];
        size_t n;
        st3m_hmac_key_init(&k, kb, sizeof kb);
        m = set_msg((uint16_t)i_max, 1900.0f);
        m.auth.session = 1u;
        m.auth.counter = 1u;
        n = st3m_encode_signed(&m, &k, frame, sizeof frame);
        st3m_fw_rx_port(&fw, ST3M_FW_PORT_USB, frame, n, now);
        FW_CHECK_EQ_INT(usb_answers(a, 4), 0);
        FW_CHECK_EQ_INT(setup.counters.refused_port, 5);
    }
    /* STATUS.auth_rejected carries them: the next STATUS */
    {
        st3m_parser_t down;
        uint8_t buf[4096];
        size_t n, k;
        uint32_t seen = 0xFFFFFFFFu;
        st3m_parser_init(&down);
        now += 1000000u;
        imu_level();
        st3m_fw_update(&fw, now, &out);
        n = st3m_fw_tx(&fw, buf, sizeof buf);
        for (k = 0; k < n; ++k) {
            if (st3m_parser_feed(&down, buf[k], &m) == ST3M_PARSE_MESSAGE && m.type == ST3M_MSG_STATUS) {
                seen = m.u.status.auth_rejected;
            }
        }
        FW_CHECK_EQ_INT(seen, 5);
    }

    /* armed: refused with an answer, nothing changes, no motor test */
    arm();
    send(set_msg((uint16_t)i_max, 1900.0f), ST3M_FW_PORT_USB);
    m = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(m.u.param_value.result, ST3M_SETUP_REFUSED_ARMED);
    FW_CHECK(fw.esc.max_us != 1900.0f);
    send(get_msg(0), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.result, ST3M_SETUP_REFUSED_ARMED);
    send(save_msg(), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_REFUSED_ARMED);
    FW_CHECK_EQ_INT(store_calls, 0);
    send(test_msg(0x01u, 0.9f, 1000u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_REFUSED_ARMED);
    tick(2, 1);
    FW_CHECK_NEAR(out.throttle[0], 0.0, 0.0); /* the ground's zero command, not 0.9 */
    FW_CHECK_EQ_INT(setup.counters.refused_armed, 4);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.keys_changed, 0);
}

static void test_output_test(void)
{
    st3m_msg_t m;
    uint32_t t0, i;
    float idle_esc, idle_servo1;
    reset(NULL, ST3M_PARAMS_OK, 1);
    idle_esc = out.esc_us[0];
    idle_servo1 = out.servo_us[1];

    /* ESC 2 at throttle 0.3 for 200 ms: exactly 200 ticks of 1 ms, then idle by itself */
    send(test_msg(0x02u, 0.3f, 200u), ST3M_FW_PORT_USB);
    m = one_answer(ST3M_MSG_SETUP_ACK);
    FW_CHECK_EQ_INT(m.u.setup_ack.request_type, ST3M_MSG_OUTPUT_TEST);
    FW_CHECK_EQ_INT(m.u.setup_ack.result, ST3M_SETUP_OK);
    t0 = now;
    for (i = 0; i < 199u; ++i) {
        tick(1, 0);
        FW_CHECK_NEAR(out.esc_us[1], st3m_esc_pulse_us(&fw.esc, 0.3f), 0.0);
        FW_CHECK_NEAR(out.esc_us[0], idle_esc, 0.0);
        FW_CHECK_NEAR(out.esc_us[2], idle_esc, 0.0);
    }
    tick(1, 0);
    FW_CHECK_EQ_INT(now - t0, 200000u);
    FW_CHECK_NEAR(out.esc_us[1], idle_esc, 0.0);
    FW_CHECK(!st3m_setup_test_active(&setup));
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);

    /* ESC range calibration: all three at throttle 1 = esc_max_us, then 0 = esc_min_us */
    send(test_msg(0x07u, 1.0f, 3000u), ST3M_FW_PORT_USB);
    (void)one_answer(ST3M_MSG_SETUP_ACK);
    tick(1, 0);
    for (i = 0; i < 3u; ++i) FW_CHECK_NEAR(out.esc_us[i], fw.cfg.esc_max_us, 0.0);
    send(test_msg(0x07u, 0.0f, 3000u), ST3M_FW_PORT_USB);
    (void)one_answer(ST3M_MSG_SETUP_ACK);
    tick(1, 0);
    for (i = 0; i < 3u; ++i) FW_CHECK_NEAR(out.esc_us[i], fw.cfg.esc_min_us, 0.0);
    /* a stop ends it at once */
    send(test_msg(0u, 0.0f, 0u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_OK);
    FW_CHECK(!st3m_setup_test_active(&setup));

    /* a servo at a raw pulse; the other keeps its idle pulse */
    send(test_msg(0x08u, 1700.0f, 100u), ST3M_FW_PORT_USB);
    (void)one_answer(ST3M_MSG_SETUP_ACK);
    tick(1, 0);
    FW_CHECK_NEAR(out.servo_us[0], 1700.0, 0.0);
    FW_CHECK_NEAR(out.servo_us[1], idle_servo1, 0.0);
    tick(100, 0);
    FW_CHECK(!st3m_setup_test_active(&setup));

    /* bad requests change nothing */
    send(test_msg(0x09u, 0.5f, 100u), ST3M_FW_PORT_USB); /* ESC and servo mixed */
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    send(test_msg(0x20u, 0.5f, 100u), ST3M_FW_PORT_USB); /* no such output */
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    send(test_msg(0x01u, 1.5f, 100u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    send(test_msg(0x01u, 0.5f, ST3M_OUTPUT_TEST_MAX_MS + 1u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    send(test_msg(0x01u, 0.5f, 0u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    send(test_msg(0x10u, 3000.0f, 100u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.result, ST3M_SETUP_BAD_REQUEST);
    tick(1, 0);
    FW_CHECK_NEAR(out.esc_us[0], idle_esc, 0.0);
    FW_CHECK_EQ_INT(setup.counters.tests, 4);

    /* arming ends a test for good: the ground's commands fly, and a disarm does not resume it */
    send(test_msg(0x01u, 0.4f, 5000u), ST3M_FW_PORT_USB);
    (void)one_answer(ST3M_MSG_SETUP_ACK);
    arm();
    FW_CHECK(!st3m_setup_test_active(&setup));
    FW_CHECK_NEAR(out.throttle[0], 0.0, 0.0);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    send(m, ST3M_FW_PORT_RADIO);
    tick(2, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_NEAR(out.esc_us[0], idle_esc, 0.0);
}

static void test_load_status_reported(void)
{
    uint8_t image[ST3M_PARAMS_IMAGE_SIZE];
    st3m_params_t p, loaded;
    st3m_fw_config_t d, cfg;
    st3m_params_status_t st;
    st3m_msg_t a;
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    p.esc_max_us = 1800.0f;
    (void)st3m_params_encode(&p, image, sizeof image);
    image[20] ^= 0x01u; /* corrupt */
    st = st3m_params_load(image, sizeof image, &d, &loaded, &cfg);
    FW_CHECK_EQ_INT(st, ST3M_PARAMS_BAD_CRC);
    reset(&loaded, st, 1);
    send(get_msg(1), ST3M_FW_PORT_USB);
    a = one_answer(ST3M_MSG_PARAM_VALUE);
    FW_CHECK_EQ_INT(a.u.param_value.load_status, ST3M_PARAMS_BAD_CRC);
    FW_CHECK_NEAR(a.u.param_value.value, d.esc_max_us, 0.0); /* the defaults, not 1800 */
    send(test_msg(0u, 0.0f, 0u), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.load_status, ST3M_PARAMS_BAD_CRC);
    /* a save writes a good image: the status becomes ok */
    send(save_msg(), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_SETUP_ACK).u.setup_ack.load_status, ST3M_PARAMS_OK);
    FW_CHECK_EQ_INT(st3m_params_load(eeprom, sizeof eeprom, &d, &loaded, &cfg), ST3M_PARAMS_OK);

    /* an old version is reported as such */
    (void)st3m_params_encode(&p, image, sizeof image);
    image[4] = 0x00u; /* version 0, with its CRC right: an image of an older firmware */
    {
        const uint32_t crc = st3m_crc32(image, ST3M_PARAMS_IMAGE_SIZE - 4u);
        image[ST3M_PARAMS_IMAGE_SIZE - 4u] = (uint8_t)crc;
        image[ST3M_PARAMS_IMAGE_SIZE - 3u] = (uint8_t)(crc >> 8);
        image[ST3M_PARAMS_IMAGE_SIZE - 2u] = (uint8_t)(crc >> 16);
        image[ST3M_PARAMS_IMAGE_SIZE - 1u] = (uint8_t)(crc >> 24);
    }
    st = st3m_params_load(image, sizeof image, &d, &loaded, &cfg);
    FW_CHECK_EQ_INT(st, ST3M_PARAMS_OTHER_VERSION);
    FW_CHECK_NEAR(loaded.esc_max_us, d.esc_max_us, 0.0);
    reset(&loaded, st, 1);
    send(get_msg(0), ST3M_FW_PORT_USB);
    FW_CHECK_EQ_INT(one_answer(ST3M_MSG_PARAM_VALUE).u.param_value.load_status, st);
}

int main(void)
{
    test_table();
    test_get_set_save();
    test_refusals();
    test_output_test();
    test_load_status_reported();
    return fw_test_finish("test_setup");
}
