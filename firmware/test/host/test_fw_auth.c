/* The device's authentication and provisioning rules through the real codec
 * (SPEC.md, "Authenticated frames"): v1 unchanged without a key; with a key
 * only verifying, this-session, fresh-counter COMMAND/ARM frames are applied;
 * every other frame is counted and changes nothing (outputs, flags, link-loss
 * timer); signed telemetry; KEY_SET / KEY_CLEAR only on USB while disarmed. */
#include <string.h>

#include "fw_test.h"
#include "st3m_fw.h"
#include "st3m_keystore.h"
#include "st3m_vehicle_config.h"

#define MS 1000u
#define S 0xC0FFEE01u

static const uint8_t kKey[32] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13, 14, 15,
                                 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31};

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;
static uint32_t counter;     /* the ground's counter in S */
static st3m_hmac_key_t gkey; /* the ground's key */
static uint8_t txbuf[8192];
static uint8_t last_frame[ST3M_PROTO_MAX_FRAME];
static st3m_parser_t down;    /* the ground's parser of the downlink */
static st3m_msg_t last_status;
static int n_status;
static size_t last_len;

/* A COMMAND or ARM message with the ground's next seq. */
static st3m_msg_t cmd_msg(float thr)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    m.seq = seq++;
    m.u.command.throttle[0] = m.u.command.throttle[1] = m.u.command.throttle[2] = thr;
    m.u.command.tilt[0] = 0.1f;
    m.u.command.tilt[1] = -0.1f;
    return m;
}

static st3m_msg_t arm_msg(uint8_t a)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    m.seq = seq++;
    m.u.arm.arm = a;
    return m;
}

/* Send m on a port, signed (session, next counter) or not; keeps the frame in last_frame. */
static void send(st3m_msg_t m, int signed_, uint32_t session, int port)
{
    if (signed_) {
        m.auth.session = session;
        m.auth.counter = ++counter;
        last_len = st3m_encode_signed(&m, &gkey, last_frame, sizeof last_frame);
    } else {
        last_len = st3m_encode(&m, last_frame, sizeof last_frame);
    }
    FW_CHECK(last_len > 0u);
    st3m_fw_rx_port(&fw, port, last_frame, last_len, now);
}

static void imu_level(void)
{
    float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    st3m_fw_imu_sample(&fw, f, w, now);
}

/* ms ticks of 1 ms; a signed command every 10 ms when cmd; drain: the
 * downlink is read each tick (STATUS frames kept in last_status). */
static int drain;
static void run(uint32_t ms, int cmd, int signed_, float thr)
{
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        now += MS;
        imu_level();
        if (cmd && (now / MS) % 10u == 0u) {
            send(cmd_msg(thr), signed_, S, ST3M_FW_PORT_RADIO);
        }
        st3m_fw_update(&fw, now, &out);
        if (drain) {
            size_t n = st3m_fw_tx(&fw, txbuf, sizeof txbuf), k;
            for (k = 0; k < n; ++k) {
                st3m_msg_t m;
                if (st3m_parser_feed(&down, txbuf[k], &m) == ST3M_PARSE_MESSAGE && m.type == ST3M_MSG_STATUS) {
                    last_status = m;
                    n_status++;
                }
            }
        }
    }
}

static void reset(const uint8_t *key)
{
    now = 1000000u;
    seq = 0;
    counter = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_fw_auth_begin(&fw, S, key);
    st3m_hmac_key_init(&gkey, kKey, sizeof kKey);
    imu_level();
    st3m_fw_update(&fw, now, &out);
    (void)st3m_fw_tx(&fw, txbuf, sizeof txbuf);
}

static void arm_signed(int signed_)
{
    run(50, 1, signed_, 0.0f);
    send(arm_msg(1), signed_, S, ST3M_FW_PORT_RADIO);
    st3m_fw_update(&fw, now, &out);
}

static uint32_t auth_rejected(void)
{
    st3m_fw_counters_t c;
    st3m_fw_get_counters(&fw, &c);
    return c.auth_unauthenticated + c.auth_no_key + c.auth_bad_tag + c.auth_session + c.auth_replay +
           c.key_refused;
}

static void test_v1_without_key(void)
{
    st3m_fw_counters_t c;
    reset(NULL);
    arm_signed(0);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    run(30, 1, 0, 0.5f);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 1e-6);
    /* authenticated frames cannot be verified without a key: refused, counted */
    send(cmd_msg(1.0f), 1, S, ST3M_FW_PORT_RADIO);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 1e-6);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.auth_no_key, 1);
    /* telemetry stays v1 */
    {
        size_t n = st3m_fw_tx(&fw, txbuf, sizeof txbuf), i;
        st3m_parser_t p;
        st3m_msg_t m;
        int seen = 0;
        st3m_parser_init(&p);
        for (i = 0; i < n; ++i) {
            if (st3m_parser_feed(&p, txbuf[i], &m) == ST3M_PARSE_MESSAGE) {
                FW_CHECK_EQ_INT(m.flags, 0);
                seen++;
            }
        }
        FW_CHECK(seen > 0);
    }
}

static void test_flight_with_key_and_signed_telemetry(void)
{
    size_t n, i;
    st3m_parser_t p;
    st3m_auth_t ground;
    uint32_t last_counter = 0;
    int telemetry = 0;
    reset(kKey);
    (void)st3m_fw_tx(&fw, txbuf, sizeof txbuf);
    arm_signed(1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    run(100, 1, 1, 0.5f);
    FW_CHECK_NEAR(out.throttle[1], 0.5, 1e-6);
    FW_CHECK_EQ_INT(auth_rejected(), 0);
    /* every downlink frame is signed with S and increasing counters, and verifies */
    n = st3m_fw_tx(&fw, txbuf, sizeof txbuf);
    st3m_parser_init(&p);
    st3m_auth_init(&ground, S);
    st3m_auth_set_key(&ground, kKey);
    for (i = 0; i < n; ++i) {
        st3m_msg_t m;
        if (st3m_parser_feed(&p, txbuf[i], &m) == ST3M_PARSE_MESSAGE) {
            size_t blen;
            const uint8_t *body = st3m_parser_body(&p, &blen);
            FW_CHECK_EQ_INT(m.flags, ST3M_FLAG_AUTH_TAG);
            FW_CHECK(m.auth.session == S);
            FW_CHECK(m.auth.counter > last_counter);
            last_counter = m.auth.counter;
            FW_CHECK_EQ_INT(st3m_auth_check(&ground, body, blen, true), ST3M_AUTH_ACCEPT);
            telemetry += m.type == ST3M_MSG_TELEMETRY;
        }
    }
    FW_CHECK(telemetry >= 9);
}

/* While flying at 0.5, an attacker without the key sends full throttle every
 * way it can: nothing is applied, each frame is counted once. */
static void test_attacks_change_nothing(void)
{
    st3m_fw_counters_t c;
    st3m_msg_t m;
    uint8_t replay[ST3M_PROTO_MAX_FRAME];
    size_t replay_len, i;
    uint32_t before;
    st3m_hmac_key_t wrong;
    uint8_t wrong_key[32];
    reset(kKey);
    arm_signed(1);
    run(100, 1, 1, 0.5f);
    memcpy(replay, last_frame, last_len); /* an accepted COMMAND of this flight */
    replay_len = last_len;
    before = auth_rejected();

    send(cmd_msg(1.0f), 0, S, ST3M_FW_PORT_RADIO);      /* unauthenticated */
    send(arm_msg(0), 0, S, ST3M_FW_PORT_RADIO);         /* unauthenticated disarm */
    send(cmd_msg(1.0f), 1, S ^ 0x10u, ST3M_FW_PORT_RADIO); /* another session (a recording) */
    m = cmd_msg(1.0f);                                    /* random tag */
    m.flags = ST3M_FLAG_AUTH_TAG;
    m.auth.session = S;
    m.auth.counter = counter + 100u;
    for (i = 0; i < 8u; ++i) {
        m.auth.tag[i] = (uint8_t)(0x5Au + 17u * i);
    }
    last_len = st3m_encode(&m, last_frame, sizeof last_frame);
    st3m_fw_rx(&fw, last_frame, last_len, now);
    memcpy(wrong_key, kKey, 32u);
    wrong_key[0] ^= 0x80u;
    st3m_hmac_key_init(&wrong, wrong_key, 32u);
    m.auth.counter = counter + 200u;                      /* another key */
    last_len = st3m_encode_signed(&m, &wrong, last_frame, sizeof last_frame);
    st3m_fw_rx(&fw, last_frame, last_len, now);
    st3m_fw_rx(&fw, replay, replay_len, now);             /* replay */
    st3m_fw_rx_port(&fw, ST3M_FW_PORT_USB, replay, replay_len, now); /* replay on the other port */
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_NEAR(out.throttle[0], 0.5, 1e-6);
    FW_CHECK_EQ_INT(out.flags & ST3M_TLM_FLAG_CMD_REJECTED, 0);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(auth_rejected() - before, 7);
    FW_CHECK_EQ_INT(c.auth_unauthenticated, 2);
    FW_CHECK_EQ_INT(c.auth_session, 1);
    FW_CHECK_EQ_INT(c.auth_bad_tag, 2);
    FW_CHECK_EQ_INT(c.auth_replay, 2);

    /* STATUS reports the sum (signed like everything else) */
    (void)st3m_fw_tx(&fw, txbuf, sizeof txbuf);
    st3m_parser_init(&down);
    n_status = 0;
    drain = 1;
    run(1000, 1, 1, 0.5f);
    drain = 0;
    FW_CHECK_EQ_INT(n_status, 1);
    FW_CHECK_EQ_INT(last_status.flags, ST3M_FLAG_AUTH_TAG);
    FW_CHECK_EQ_INT(last_status.u.status.auth_rejected, auth_rejected());
    FW_CHECK_EQ_INT(last_status.u.status.auth_rejected, 7);

    /* The genuine ground stops; the attacker keeps replaying accepted frames:
     * the link-loss timer is not refreshed, the failsafe takes over on time. */
    for (i = 0; i < 200u; ++i) {
        now += MS;
        imu_level();
        if (i % 10u == 0u) {
            st3m_fw_rx(&fw, replay, replay_len, now);
        }
        st3m_fw_update(&fw, now, &out);
        if (i == ST3M_FW_DEFAULT_LINK_TIMEOUT_US / MS - 5u) {
            FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
        }
    }
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
}

static size_t usb_answer(st3m_msg_t *info)
{
    uint8_t buf[64];
    size_t n = st3m_fw_tx_port(&fw, ST3M_FW_PORT_USB, buf, sizeof buf), i, got = 0;
    st3m_parser_t p;
    st3m_msg_t m;
    st3m_parser_init(&p);
    for (i = 0; i < n; ++i) {
        if (st3m_parser_feed(&p, buf[i], &m) == ST3M_PARSE_MESSAGE) {
            *info = m;
            got++;
        }
    }
    return got;
}

static void test_provisioning(void)
{
    st3m_fw_counters_t c;
    st3m_msg_t m, info;
    uint8_t image[ST3M_KEYSTORE_IMAGE_SIZE], stored[32], id[4];
    uint32_t session;
    reset(NULL);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_KEY_SET;
    memcpy(m.u.key_set.key, kKey, 32u);

    send(m, 0, S, ST3M_FW_PORT_RADIO); /* never over the radio */
    FW_CHECK(!st3m_fw_key_info(&fw, id, &session));
    FW_CHECK_EQ_INT(usb_answer(&info), 0);
    FW_CHECK(!st3m_fw_take_key_image(&fw, image));

    send(m, 0, S, ST3M_FW_PORT_USB); /* USB, disarmed: taken, answered */
    FW_CHECK(st3m_fw_key_info(&fw, id, &session));
    FW_CHECK(id[0] == 0x63u && id[1] == 0x0du && id[2] == 0xcdu && id[3] == 0x29u);
    FW_CHECK(session == S);
    FW_CHECK_EQ_INT(usb_answer(&info), 1);
    FW_CHECK_EQ_INT(info.type, ST3M_MSG_KEY_INFO);
    FW_CHECK_EQ_INT(info.flags, 0);
    FW_CHECK(memcmp(info.u.key_info.key_id, id, 4u) == 0 && info.u.key_info.key_set == 1u);
    FW_CHECK(st3m_fw_take_key_image(&fw, image));
    FW_CHECK_EQ_INT(st3m_keystore_unpack(image, sizeof image, stored), ST3M_KEYSTORE_KEY);
    FW_CHECK(memcmp(stored, kKey, 32u) == 0);
    FW_CHECK(!st3m_fw_take_key_image(&fw, image)); /* once */

    /* now armed (signed): KEY_CLEAR on USB is refused */
    arm_signed(1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_KEY_CLEAR;
    send(m, 0, S, ST3M_FW_PORT_USB);
    FW_CHECK(st3m_fw_key_info(&fw, id, &session));
    send(arm_msg(0), 1, S, ST3M_FW_PORT_RADIO);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    send(m, 1, S, ST3M_FW_PORT_USB); /* flagged KEY_* are refused too */
    FW_CHECK(st3m_fw_key_info(&fw, id, &session));
    send(m, 0, S, ST3M_FW_PORT_USB); /* disarmed, USB: cleared */
    FW_CHECK(!st3m_fw_key_info(&fw, id, &session));
    FW_CHECK_EQ_INT(usb_answer(&info), 1);
    FW_CHECK(info.u.key_info.key_set == 0u && info.u.key_info.key_id[0] == 0u);
    FW_CHECK(st3m_fw_take_key_image(&fw, image));
    FW_CHECK_EQ_INT(st3m_keystore_unpack(image, sizeof image, stored), ST3M_KEYSTORE_CLEARED);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.key_refused, 3);
    FW_CHECK_EQ_INT(c.keys_changed, 2);
    FW_CHECK_EQ_INT(c.usb_frames_ok, 4);
}

/* A new boot draws a new session: frames recorded in the old one are refused. */
static void test_new_session_refuses_old_recordings(void)
{
    uint8_t rec[ST3M_PROTO_MAX_FRAME];
    size_t rec_len;
    st3m_fw_counters_t c;
    reset(kKey);
    arm_signed(1);
    memcpy(rec, last_frame, last_len); /* the ARM of that boot */
    rec_len = last_len;
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_fw_auth_begin(&fw, S + 1u, kKey);
    run(50, 0, 0, 0.0f);
    st3m_fw_rx(&fw, rec, rec_len, now);
    st3m_fw_update(&fw, now, &out);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    st3m_fw_get_counters(&fw, &c);
    FW_CHECK_EQ_INT(c.auth_session, 1);
}

int main(void)
{
    test_v1_without_key();
    test_flight_with_key_and_signed_telemetry();
    test_attacks_change_nothing();
    test_provisioning();
    test_new_session_refuses_old_recordings();
    return fw_test_finish("test_fw_auth");
}
