/*
 * test_protocol.c - the C codec against protocol/vectors.json (compiled in as
 * protocol_vectors.inc), plus known answers for CRC-32 and COBS, buffer-size
 * checks of the encoders and bad-input sweeps (every bit flip, every
 * truncation, a delimiter at every position). Exit 0 = pass.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "proto_test.h"
#include "st3m_auth.h"
#include "st3m_cobs.h"
#include "st3m_crc32.h"
#include "st3m_protocol.h"

#include "protocol_vectors.inc"

#define N_ELEMS(a) (sizeof(a) / sizeof((a)[0]))

static size_t msg_words(const st3m_msg_t *m, uint32_t *w);
static void msg_from_vector(const st3m_vec_good_t *g, st3m_msg_t *m);
static st3m_parse_result_t feed_all(st3m_parser_t *p, const uint8_t *data, size_t len, st3m_msg_t *out,
                                    size_t *n_messages);
static void counters_array(const st3m_parser_counters_t *c, uint32_t out[8]);

static uint32_t f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

static float f32_of(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* Fields of a message as u32 words in wire order (as in the .inc). */
static size_t msg_words(const st3m_msg_t *m, uint32_t *w)
{
    size_t n = 0, i;
    switch (m->type) {
    case ST3M_MSG_COMMAND:
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(m->u.command.throttle[i]);
        for (i = 0; i < 2u; i++) w[n++] = f32_bits(m->u.command.tilt[i]);
        break;
    case ST3M_MSG_ARM:
        w[n++] = m->u.arm.arm;
        break;
    case ST3M_MSG_NAV_UPLINK: {
        const st3m_nav_uplink_t *u = &m->u.nav_uplink;
        w[n++] = u->t_meas_us;
        w[n++] = u->t_ref_us;
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(u->pos[i]);
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(u->vel[i]);
        w[n++] = f32_bits(u->pos_sigma);
        w[n++] = f32_bits(u->vel_sigma);
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(u->ref_pos[i]);
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(u->ref_vel[i]);
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(u->ref_acc[i]);
        w[n++] = f32_bits(u->ref_yaw);
        break;
    }
    case ST3M_MSG_TELEMETRY:
        w[n++] = m->u.telemetry.time_us;
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(m->u.telemetry.accel[i]);
        for (i = 0; i < 3u; i++) w[n++] = f32_bits(m->u.telemetry.gyro[i]);
        for (i = 0; i < 4u; i++) w[n++] = f32_bits(m->u.telemetry.quat[i]);
        w[n++] = m->u.telemetry.last_cmd_seq;
        w[n++] = m->u.telemetry.state;
        w[n++] = m->u.telemetry.flags;
        break;
    case ST3M_MSG_STATUS:
        w[n++] = m->u.status.time_us;
        w[n++] = m->u.status.frames_ok;
        w[n++] = m->u.status.crc_errors;
        w[n++] = m->u.status.framing_errors;
        w[n++] = m->u.status.rejected_commands;
        w[n++] = m->u.status.loop_overruns;
        w[n++] = m->u.status.battery_mv;
        w[n++] = m->u.status.auth_rejected;
        break;
    case ST3M_MSG_KEY_SET: /* bytes: one word each */
        for (i = 0; i < 32u; i++) w[n++] = m->u.key_set.key[i];
        break;
    case ST3M_MSG_KEY_INFO:
        for (i = 0; i < 4u; i++) w[n++] = m->u.key_info.key_id[i];
        w[n++] = m->u.key_info.key_set;
        break;
    case ST3M_MSG_ALT_SENSORS:
        w[n++] = m->u.alt_sensors.baro_t_us;
        w[n++] = m->u.alt_sensors.range_t_us;
        w[n++] = f32_bits(m->u.alt_sensors.baro_alt_m);
        w[n++] = f32_bits(m->u.alt_sensors.range_m);
        w[n++] = m->u.alt_sensors.flags;
        break;
    case ST3M_MSG_PARAM_GET:
        w[n++] = m->u.param_get.index;
        break;
    case ST3M_MSG_PARAM_SET:
        w[n++] = m->u.param_set.index;
        w[n++] = f32_bits(m->u.param_set.value);
        break;
    case ST3M_MSG_OUTPUT_TEST:
        w[n++] = m->u.output_test.mask;
        w[n++] = f32_bits(m->u.output_test.value);
        w[n++] = m->u.output_test.duration_ms;
        break;
    case ST3M_MSG_PARAM_VALUE:
        w[n++] = m->u.param_value.index;
        w[n++] = m->u.param_value.count;
        w[n++] = f32_bits(m->u.param_value.value);
        w[n++] = m->u.param_value.result;
        w[n++] = m->u.param_value.load_status;
        w[n++] = m->u.param_value.unsaved;
        w[n++] = m->u.param_value.reserved;
        for (i = 0; i < ST3M_PARAM_NAME_SIZE; i++) w[n++] = (uint8_t)m->u.param_value.name[i];
        break;
    case ST3M_MSG_SETUP_ACK:
        w[n++] = m->u.setup_ack.request_type;
        w[n++] = m->u.setup_ack.result;
        w[n++] = m->u.setup_ack.request_seq;
        w[n++] = m->u.setup_ack.load_status;
        break;
    default: /* KEY_CLEAR, PARAM_SAVE: no fields */
        break;
    }
    return n;
}

/* The inverse of msg_words, from a vector. */
static void msg_from_vector(const st3m_vec_good_t *g, st3m_msg_t *m)
{
    const uint32_t *w = g->words;
    size_t i;
    memset(m, 0, sizeof *m);
    m->type = g->type;
    m->seq = g->seq;
    switch (g->type) {
    case ST3M_MSG_COMMAND:
        for (i = 0; i < 3u; i++) m->u.command.throttle[i] = f32_of(w[i]);
        for (i = 0; i < 2u; i++) m->u.command.tilt[i] = f32_of(w[3u + i]);
        break;
    case ST3M_MSG_ARM:
        m->u.arm.arm = (uint8_t)w[0];
        break;
    case ST3M_MSG_NAV_UPLINK: {
        st3m_nav_uplink_t *u = &m->u.nav_uplink;
        u->t_meas_us = w[0];
        u->t_ref_us = w[1];
        for (i = 0; i < 3u; i++) u->pos[i] = f32_of(w[2u + i]);
        for (i = 0; i < 3u; i++) u->vel[i] = f32_of(w[5u + i]);
        u->pos_sigma = f32_of(w[8]);
        u->vel_sigma = f32_of(w[9]);
        for (i = 0; i < 3u; i++) u->ref_pos[i] = f32_of(w[10u + i]);
        for (i = 0; i < 3u; i++) u->ref_vel[i] = f32_of(w[13u + i]);
        for (i = 0; i < 3u; i++) u->ref_acc[i] = f32_of(w[16u + i]);
        u->ref_yaw = f32_of(w[19]);
        break;
    }
    case ST3M_MSG_TELEMETRY:
        m->u.telemetry.time_us = w[0];
        for (i = 0; i < 3u; i++) m->u.telemetry.accel[i] = f32_of(w[1u + i]);
        for (i = 0; i < 3u; i++) m->u.telemetry.gyro[i] = f32_of(w[4u + i]);
        for (i = 0; i < 4u; i++) m->u.telemetry.quat[i] = f32_of(w[7u + i]);
        m->u.telemetry.last_cmd_seq = (uint16_t)w[11];
        m->u.telemetry.state = (uint8_t)w[12];
        m->u.telemetry.flags = (uint8_t)w[13];
        break;
    case ST3M_MSG_KEY_SET:
        for (i = 0; i < 32u; i++) m->u.key_set.key[i] = (uint8_t)w[i];
        break;
    case ST3M_MSG_KEY_INFO:
        for (i = 0; i < 4u; i++) m->u.key_info.key_id[i] = (uint8_t)w[i];
        m->u.key_info.key_set = (uint8_t)w[4];
        break;
    case ST3M_MSG_ALT_SENSORS:
        m->u.alt_sensors.baro_t_us = w[0];
        m->u.alt_sensors.range_t_us = w[1];
        m->u.alt_sensors.baro_alt_m = f32_of(w[2]);
        m->u.alt_sensors.range_m = f32_of(w[3]);
        m->u.alt_sensors.flags = (uint8_t)w[4];
        break;
    case ST3M_MSG_KEY_CLEAR:
    case ST3M_MSG_PARAM_SAVE:
        break;
    case ST3M_MSG_PARAM_GET:
        m->u.param_get.index = (uint16_t)w[0];
        break;
    case ST3M_MSG_PARAM_SET:
        m->u.param_set.index = (uint16_t)w[0];
        m->u.param_set.value = f32_of(w[1]);
        break;
    case ST3M_MSG_OUTPUT_TEST:
        m->u.output_test.mask = (uint8_t)w[0];
        m->u.output_test.value = f32_of(w[1]);
        m->u.output_test.duration_ms = (uint16_t)w[2];
        break;
    case ST3M_MSG_PARAM_VALUE:
        m->u.param_value.index = (uint16_t)w[0];
        m->u.param_value.count = (uint16_t)w[1];
        m->u.param_value.value = f32_of(w[2]);
        m->u.param_value.result = (uint8_t)w[3];
        m->u.param_value.load_status = (uint8_t)w[4];
        m->u.param_value.unsaved = (uint8_t)w[5];
        m->u.param_value.reserved = (uint8_t)w[6];
        for (i = 0; i < ST3M_PARAM_NAME_SIZE; i++) m->u.param_value.name[i] = (char)w[7u + i];
        break;
    case ST3M_MSG_SETUP_ACK:
        m->u.setup_ack.request_type = (uint8_t)w[0];
        m->u.setup_ack.result = (uint8_t)w[1];
        m->u.setup_ack.request_seq = (uint16_t)w[2];
        m->u.setup_ack.load_status = (uint8_t)w[3];
        break;
    default:
        m->u.status.time_us = w[0];
        m->u.status.frames_ok = w[1];
        m->u.status.crc_errors = w[2];
        m->u.status.framing_errors = w[3];
        m->u.status.rejected_commands = w[4];
        m->u.status.loop_overruns = (uint16_t)w[5];
        m->u.status.battery_mv = (uint16_t)w[6];
        m->u.status.auth_rejected = w[7];
        break;
    }
}

/* Feeds bytes; returns the last non-INCOMPLETE result (INCOMPLETE if none). */
static st3m_parse_result_t feed_all(st3m_parser_t *p, const uint8_t *data, size_t len, st3m_msg_t *out,
                                    size_t *n_messages)
{
    st3m_parse_result_t last = ST3M_PARSE_INCOMPLETE;
    size_t i;
    for (i = 0; i < len; i++) {
        const st3m_parse_result_t r = st3m_parser_feed(p, data[i], out);
        if (r != ST3M_PARSE_INCOMPLETE) {
            last = r;
        }
        if (r == ST3M_PARSE_MESSAGE && n_messages != NULL) {
            (*n_messages)++;
        }
    }
    return last;
}

static void counters_array(const st3m_parser_counters_t *c, uint32_t out[8])
{
    out[0] = c->frames_ok;
    out[1] = c->crc_errors;
    out[2] = c->length_errors;
    out[3] = c->type_errors;
    out[4] = c->version_errors;
    out[5] = c->flag_errors;
    out[6] = c->cobs_errors;
    out[7] = c->oversize_errors;
}

static uint32_t errors_total(const st3m_parser_t *p)
{
    return p->counters.crc_errors + st3m_parser_framing_errors(p);
}

/* ------------------------------------------------------------------ CRC-32 */

static void test_crc32(void)
{
    const uint8_t check[] = "123456789";
    const uint8_t zeros[4] = {0, 0, 0, 0};
    PT_CHECK_EQ("crc", st3m_crc32(check, 9u), 0xCBF43926u);
    PT_CHECK_EQ("crc", st3m_crc32(NULL, 0u), 0u);
    PT_CHECK_EQ("crc", st3m_crc32(zeros, 4u), 0x2144DF1Cu);
    PT_CHECK_EQ("crc", st3m_crc32_update(st3m_crc32(check, 4u), check + 4, 5u), 0xCBF43926u);
}

/* -------------------------------------------------------------------- COBS */

typedef struct {
    const uint8_t *raw;
    size_t raw_len;
    const uint8_t *enc;
    size_t enc_len;
} cobs_case_t;

static void cobs_roundtrip(const char *ctx, const uint8_t *raw, size_t raw_len, const uint8_t *enc,
                           size_t enc_len)
{
    uint8_t out[600], back[600];
    size_t n, m = 12345u, cap;
    n = st3m_cobs_encode(raw, raw_len, out, sizeof out);
    PT_CHECK_EQ(ctx, n, enc_len);
    PT_CHECK(n == enc_len && memcmp(out, enc, enc_len) == 0);
    PT_CHECK(n <= ST3M_COBS_MAX_ENCODED(raw_len));
    PT_CHECK(memchr(out, 0, n) == NULL);
    PT_CHECK(st3m_cobs_decode(enc, enc_len, back, sizeof back, &m));
    PT_CHECK_EQ(ctx, m, raw_len);
    PT_CHECK(m == raw_len && memcmp(back, raw, raw_len) == 0);
    /* every destination too small by at least one byte fails, exact fits */
    for (cap = 0; cap < enc_len; cap++) {
        PT_CHECK_EQ(ctx, st3m_cobs_encode(raw, raw_len, out, cap), 0u);
    }
    PT_CHECK_EQ(ctx, st3m_cobs_encode(raw, raw_len, out, enc_len), enc_len);
    if (raw_len > 0u) {
        PT_CHECK(!st3m_cobs_decode(enc, enc_len, back, raw_len - 1u, &m));
    }
    /* in place */
    memcpy(back, enc, enc_len);
    PT_CHECK(st3m_cobs_decode(back, enc_len, back, sizeof back, &m));
    PT_CHECK(m == raw_len && memcmp(back, raw, raw_len) == 0);
}

static void test_cobs(void)
{
    static const uint8_t r1[] = {0x00}, e1[] = {0x01, 0x01};
    static const uint8_t r2[] = {0x00, 0x00}, e2[] = {0x01, 0x01, 0x01};
    static const uint8_t r3[] = {0x11, 0x22, 0x00, 0x33}, e3[] = {0x03, 0x11, 0x22, 0x02, 0x33};
    static const uint8_t r4[] = {0x11, 0x22, 0x33, 0x44}, e4[] = {0x05, 0x11, 0x22, 0x33, 0x44};
    static const uint8_t r5[] = {0x11, 0x00, 0x00, 0x00}, e5[] = {0x02, 0x11, 0x01, 0x01, 0x01};
    static const uint8_t r0[1] = {0x00}, e0[] = {0x01};
    uint8_t raw[300], enc[310];
    size_t i, m;

    cobs_roundtrip("cobs empty", r0, 0u, e0, sizeof e0);
    cobs_roundtrip("cobs 00", r1, sizeof r1, e1, sizeof e1);
    cobs_roundtrip("cobs 00 00", r2, sizeof r2, e2, sizeof e2);
    cobs_roundtrip("cobs 11 22 00 33", r3, sizeof r3, e3, sizeof e3);
    cobs_roundtrip("cobs 11 22 33 44", r4, sizeof r4, e4, sizeof e4);
    cobs_roundtrip("cobs 11 00 00 00", r5, sizeof r5, e5, sizeof e5);

    /* 254 non-zero bytes: FF + data, no trailing group (canonical) */
    for (i = 0; i < 254u; i++) raw[i] = (uint8_t)(i + 1u);
    enc[0] = 0xFF;
    memcpy(enc + 1, raw, 254u);
    cobs_roundtrip("cobs 254", raw, 254u, enc, 255u);
    /* 255 bytes 01..FF: FF 01..FE 02 FF */
    for (i = 0; i < 255u; i++) raw[i] = (uint8_t)(i + 1u);
    enc[255] = 0x02;
    enc[256] = 0xFF;
    cobs_roundtrip("cobs 255", raw, 255u, enc, 257u);
    /* 254 non-zero bytes then 00: FF data 01 01 */
    for (i = 0; i < 254u; i++) raw[i] = (uint8_t)(i + 1u);
    raw[254] = 0x00;
    enc[255] = 0x01;
    enc[256] = 0x01;
    cobs_roundtrip("cobs 254+00", raw, 255u, enc, 257u);

    /* invalid encodings */
    {
        static const uint8_t bad1[] = {0x05, 0x11, 0x22};       /* code past end */
        static const uint8_t bad2[] = {0x03, 0x11, 0x00, 0x01}; /* 0x00 inside */
        static const uint8_t bad3[] = {0x00};                   /* code 0 */
        static const uint8_t bad4[] = {0x02, 0x11, 0x03, 0x22}; /* last code past end */
        PT_CHECK(!st3m_cobs_decode(bad1, sizeof bad1, raw, sizeof raw, &m));
        PT_CHECK(!st3m_cobs_decode(bad2, sizeof bad2, raw, sizeof raw, &m));
        PT_CHECK(!st3m_cobs_decode(bad3, sizeof bad3, raw, sizeof raw, &m));
        PT_CHECK(!st3m_cobs_decode(bad4, sizeof bad4, raw, sizeof raw, &m));
    }
}

/* ------------------------------------------------------------ good vectors */

static void test_sizes(void)
{
    PT_CHECK_EQ("sizes", ST3M_PROTO_MAX_BODY, 105u);
    PT_CHECK_EQ("sizes", ST3M_PROTO_MAX_ENCODED, 106u);
    PT_CHECK_EQ("sizes", ST3M_PROTO_MAX_FRAME, 107u);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_NAV_UPLINK), ST3M_FRAME_SIZE_NAV_UPLINK);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_NAV_UPLINK), 80u);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_COMMAND), ST3M_FRAME_SIZE_COMMAND);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_ARM), ST3M_FRAME_SIZE_ARM);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_TELEMETRY), ST3M_FRAME_SIZE_TELEMETRY);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_STATUS), ST3M_FRAME_SIZE_STATUS);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_KEY_SET), ST3M_FRAME_SIZE_KEY_SET);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_KEY_CLEAR), ST3M_FRAME_SIZE_KEY_CLEAR);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_KEY_INFO), ST3M_FRAME_SIZE_KEY_INFO);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_ALT_SENSORS), ST3M_FRAME_SIZE_ALT_SENSORS);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_ALT_SENSORS), 17u);
    PT_CHECK_EQ("sizes", st3m_frame_size(0x06u), 0u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_COMMAND), 20u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_ARM), 1u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_TELEMETRY), 48u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_STATUS), 28u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_KEY_SET), 32u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_KEY_CLEAR), 0u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_KEY_INFO), 5u);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_PARAM_GET), ST3M_FRAME_SIZE_PARAM_GET);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_PARAM_SET), ST3M_FRAME_SIZE_PARAM_SET);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_PARAM_SAVE), ST3M_FRAME_SIZE_PARAM_SAVE);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_OUTPUT_TEST), ST3M_FRAME_SIZE_OUTPUT_TEST);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_PARAM_VALUE), ST3M_FRAME_SIZE_PARAM_VALUE);
    PT_CHECK_EQ("sizes", st3m_frame_size(ST3M_MSG_SETUP_ACK), ST3M_FRAME_SIZE_SETUP_ACK);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_PARAM_VALUE), 32u);
    PT_CHECK_EQ("sizes", st3m_payload_size(ST3M_MSG_PARAM_SAVE), 0u);
    PT_CHECK_EQ("sizes", st3m_type_known(ST3M_MSG_KEY_CLEAR), 1u);
    PT_CHECK_EQ("sizes", st3m_type_known(0x06u), 0u);
    PT_CHECK_EQ("sizes", st3m_payload_size(0x00u), 0u);
    PT_CHECK_EQ("sizes", st3m_payload_size(0xFFu), 0u);
}

static void test_good_vectors(void)
{
    size_t v, i;
    for (v = 0; v < ST3M_VEC_N_GOOD; v++) {
        const st3m_vec_good_t *g = &st3m_vec_good[v];
        st3m_parser_t p;
        st3m_msg_t m, want;
        uint32_t w[ST3M_VEC_MAX_WORDS];
        uint8_t buf[ST3M_PROTO_MAX_FRAME + 8];
        size_t n, cap;

        /* decode, byte by byte: only the delimiter completes the frame */
        st3m_parser_init(&p);
        memset(&m, 0xA5, sizeof m);
        for (i = 0; i < g->frame_len; i++) {
            const st3m_parse_result_t r = st3m_parser_feed(&p, g->frame[i], &m);
            PT_CHECK_EQ(g->name, r, i + 1u == g->frame_len ? ST3M_PARSE_MESSAGE : ST3M_PARSE_INCOMPLETE);
        }
        PT_CHECK_EQ(g->name, m.type, g->type);
        PT_CHECK_EQ(g->name, m.seq, g->seq);
        n = msg_words(&m, w);
        PT_CHECK_EQ(g->name, n, g->n_words);
        for (i = 0; i < n && i < g->n_words; i++) {
            PT_CHECK_EQ(g->name, w[i], g->words[i]);
        }
        PT_CHECK_EQ(g->name, p.counters.frames_ok, 1u);
        PT_CHECK_EQ(g->name, errors_total(&p), 0u);
        PT_CHECK_EQ(g->name, g->frame_len, st3m_frame_size(g->type));

        /* encode reproduces the frame exactly, and never writes past it */
        msg_from_vector(g, &want);
        memset(buf, 0xEE, sizeof buf);
        n = st3m_encode(&want, buf, sizeof buf);
        PT_CHECK_EQ(g->name, n, g->frame_len);
        PT_CHECK(memcmp(buf, g->frame, g->frame_len) == 0);
        for (i = g->frame_len; i < sizeof buf; i++) {
            PT_CHECK_EQ(g->name, buf[i], 0xEEu);
        }
        PT_CHECK_EQ(g->name, st3m_encode(&want, buf, g->frame_len), g->frame_len);
        /* every buffer one byte or more too small: 0, untouched */
        for (cap = 0; cap < g->frame_len; cap++) {
            memset(buf, 0xEE, sizeof buf);
            PT_CHECK_EQ(g->name, st3m_encode(&want, buf, cap), 0u);
            for (i = 0; i < sizeof buf; i++) {
                if (buf[i] != 0xEEu) break;
            }
            PT_CHECK_EQ(g->name, i, sizeof buf);
        }
        /* NULL output: still counted */
        st3m_parser_init(&p);
        PT_CHECK_EQ(g->name, feed_all(&p, g->frame, g->frame_len, NULL, NULL), ST3M_PARSE_MESSAGE);
        PT_CHECK_EQ(g->name, p.counters.frames_ok, 1u);
    }
}

static void test_encode_bad_args(void)
{
    st3m_msg_t m;
    uint8_t buf[64];
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    PT_CHECK_EQ("encode", st3m_encode(&m, NULL, 64u), 0u);
    PT_CHECK_EQ("encode", st3m_encode(NULL, buf, sizeof buf), 0u);
    m.type = 0x05u;
    PT_CHECK_EQ("encode", st3m_encode(&m, buf, sizeof buf), 0u);
    m.type = ST3M_MSG_COMMAND;
    m.flags = 0x02u; /* only the AUTH flag may be set */
    PT_CHECK_EQ("encode", st3m_encode(&m, buf, sizeof buf), 0u);
    m.flags = 0u;
    m.type = 0x00u;
    PT_CHECK_EQ("encode", st3m_encode(&m, buf, sizeof buf), 0u);
    m.type = 0x80u;
    PT_CHECK_EQ("encode", st3m_encode(&m, buf, sizeof buf), 0u);
}

/* ----------------------------------------------------------------- streams */

/* Compares ev[0..n) with the stream's expected events first, first + 1, ... */
static void check_events_from(const st3m_vec_stream_t *s, size_t first, const st3m_parse_event_t *ev,
                              size_t n)
{
    size_t i, k;
    PT_CHECK(first + n <= s->n_events);
    for (i = 0; i < n && first + i < s->n_events; i++) {
        const st3m_vec_event_t *e = &s->events[first + i];
        PT_CHECK_EQ(s->name, ev[i].offset, e->at);
        PT_CHECK_EQ(s->name, ev[i].result, e->result);
        if (e->good >= 0 && ev[i].result == ST3M_PARSE_MESSAGE) {
            const st3m_vec_good_t *g = &st3m_vec_good[e->good];
            uint32_t w[ST3M_VEC_MAX_WORDS];
            const size_t nw = msg_words(&ev[i].msg, w);
            PT_CHECK_EQ(s->name, ev[i].msg.type, g->type);
            PT_CHECK_EQ(s->name, ev[i].msg.seq, g->seq);
            PT_CHECK_EQ(s->name, nw, g->n_words);
            for (k = 0; k < nw && k < g->n_words; k++) {
                PT_CHECK_EQ(s->name, w[k], g->words[k]);
            }
        }
    }
}

static void check_stream_events(const st3m_vec_stream_t *s, const st3m_parse_event_t *ev, size_t n)
{
    PT_CHECK_EQ(s->name, n, s->n_events);
    check_events_from(s, 0u, ev, n < s->n_events ? n : s->n_events);
}

static void test_streams(void)
{
    static st3m_parse_event_t ev[64];
    size_t v, i;
    for (v = 0; v < ST3M_VEC_N_STREAMS; v++) {
        const st3m_vec_stream_t *s = &st3m_vec_streams[v];
        st3m_parser_t p;
        uint32_t c[8];
        size_t n = 0, consumed = 0, total = 0;

        /* byte by byte through st3m_parser_feed */
        st3m_parser_init(&p);
        for (i = 0; i < s->len && n < N_ELEMS(ev); i++) {
            const st3m_parse_result_t r = st3m_parser_feed(&p, s->data[i], &ev[n].msg);
            if (r != ST3M_PARSE_INCOMPLETE) {
                ev[n].offset = i;
                ev[n].result = (uint8_t)r;
                n++;
            }
        }
        check_stream_events(s, ev, n);
        counters_array(&p.counters, c);
        for (i = 0; i < 8u; i++) {
            PT_CHECK_EQ(s->name, c[i], s->counters[i]);
        }

        /* st3m_parse_buffer, all at once */
        st3m_parser_init(&p);
        n = st3m_parse_buffer(&p, s->data, s->len, ev, N_ELEMS(ev), &consumed);
        PT_CHECK_EQ(s->name, consumed, s->len);
        check_stream_events(s, ev, n);

        /* st3m_parse_buffer one event at a time, resuming where it stopped */
        st3m_parser_init(&p);
        n = 0;
        while (total < s->len) {
            st3m_parse_event_t one;
            const size_t got = st3m_parse_buffer(&p, s->data + total, s->len - total, &one, 1u, &consumed);
            PT_CHECK(consumed > 0u && got <= 1u);
            if (got == 1u) {
                one.offset += total;
                check_events_from(s, n, &one, 1u);
                n++;
            }
            total += consumed;
            if (got == 0u || consumed == 0u) break;
        }
        PT_CHECK_EQ(s->name, n, s->n_events);
        PT_CHECK_EQ(s->name, total, s->len);

        /* counting only */
        st3m_parser_init(&p);
        PT_CHECK_EQ(s->name, st3m_parse_buffer(&p, s->data, s->len, NULL, 0u, &consumed), s->n_events);
        PT_CHECK_EQ(s->name, consumed, s->len);
        counters_array(&p.counters, c);
        for (i = 0; i < 8u; i++) {
            PT_CHECK_EQ(s->name, c[i], s->counters[i]);
        }
        PT_CHECK_EQ(s->name, st3m_parser_framing_errors(&p),
                    c[2] + c[3] + c[4] + c[5] + c[6] + c[7]);
    }
}

/* -------------------------------------------------------------- bad inputs */

/* After whatever garbage came before (and a 0x00), a good frame decodes. */
static void check_recovers(st3m_parser_t *p, const st3m_vec_good_t *g)
{
    static const uint8_t delim = 0x00;
    st3m_msg_t m;
    (void)feed_all(p, &delim, 1u, &m, NULL);
    PT_CHECK_EQ(g->name, feed_all(p, g->frame, g->frame_len, &m, NULL), ST3M_PARSE_MESSAGE);
    PT_CHECK_EQ(g->name, m.seq, g->seq);
}

static void test_bit_flips(void)
{
    size_t v, a, b;
    for (v = 0; v < ST3M_VEC_N_GOOD; v++) {
        const st3m_vec_good_t *g = &st3m_vec_good[v];
        const size_t bits = g->frame_len * 8u;
        /* exhaustive double flips for the first vector of each type */
        const int doubles = v == 0u || st3m_vec_good[v - 1u].type != g->type;
        for (a = 0; a < bits; a++) {
            for (b = a; b < (doubles ? bits : a + 1u); b++) {
                uint8_t f[ST3M_PROTO_MAX_FRAME];
                st3m_parser_t p;
                size_t msgs = 0;
                memcpy(f, g->frame, g->frame_len);
                f[a / 8u] ^= (uint8_t)(1u << (a % 8u));
                if (b != a) f[b / 8u] ^= (uint8_t)(1u << (b % 8u));
                st3m_parser_init(&p);
                (void)feed_all(&p, f, g->frame_len, NULL, &msgs);
                PT_CHECK_EQ(g->name, msgs, 0u);
                if (b == a) {
                    check_recovers(&p, g);
                }
            }
        }
    }
}

static void test_truncations_and_delimiters(void)
{
    static const uint8_t delim = 0x00;
    size_t v, k;
    for (v = 0; v < ST3M_VEC_N_GOOD; v++) {
        const st3m_vec_good_t *g = &st3m_vec_good[v];
        for (k = 1; k + 1u < g->frame_len; k++) {
            st3m_parser_t p;
            uint8_t f[ST3M_PROTO_MAX_FRAME];
            size_t msgs = 0;
            st3m_msg_t m;

            /* the first k bytes, then a delimiter: exactly one error */
            st3m_parser_init(&p);
            PT_CHECK_EQ(g->name, feed_all(&p, g->frame, k, &m, &msgs), ST3M_PARSE_INCOMPLETE);
            PT_CHECK(feed_all(&p, &delim, 1u, &m, &msgs) > ST3M_PARSE_MESSAGE);
            PT_CHECK_EQ(g->name, msgs, 0u);
            PT_CHECK_EQ(g->name, errors_total(&p), 1u);
            check_recovers(&p, g);

            /* byte k replaced by a delimiter: two bad runs, no message */
            memcpy(f, g->frame, g->frame_len);
            f[k] = 0x00;
            st3m_parser_init(&p);
            (void)feed_all(&p, f, g->frame_len, &m, &msgs);
            PT_CHECK_EQ(g->name, msgs, 0u);
            PT_CHECK(errors_total(&p) >= 1u);
            check_recovers(&p, g);

            /* byte k dropped */
            memcpy(f, g->frame, k);
            memcpy(f + k, g->frame + k + 1u, g->frame_len - k - 1u);
            st3m_parser_init(&p);
            (void)feed_all(&p, f, g->frame_len - 1u, &m, &msgs);
            PT_CHECK_EQ(g->name, msgs, 0u);
            PT_CHECK_EQ(g->name, errors_total(&p), 1u);
        }
    }
}

/* Every frame-length run of one repeated non-zero byte, and longer. */
static void test_oversize_boundary(void)
{
    st3m_parser_t p;
    size_t i;
    st3m_parser_init(&p);
    for (i = 0; i < ST3M_PROTO_MAX_ENCODED; i++) {
        PT_CHECK_EQ("oversize", st3m_parser_feed(&p, 0x01u, NULL), ST3M_PARSE_INCOMPLETE);
    }
    PT_CHECK_EQ("oversize", st3m_parser_feed(&p, 0x01u, NULL), ST3M_PARSE_ERR_OVERSIZE);
    for (i = 0; i < 10000u; i++) {
        PT_CHECK_EQ("oversize", st3m_parser_feed(&p, (uint8_t)(1u + i % 255u), NULL), ST3M_PARSE_INCOMPLETE);
    }
    PT_CHECK_EQ("oversize", st3m_parser_feed(&p, 0x00u, NULL), ST3M_PARSE_INCOMPLETE);
    PT_CHECK_EQ("oversize", p.counters.oversize_errors, 1u);
    PT_CHECK_EQ("oversize", st3m_parser_framing_errors(&p), 1u);
    check_recovers(&p, &st3m_vec_good[0]);
    /* init forgets a partial frame */
    (void)feed_all(&p, st3m_vec_good[0].frame, 10u, NULL, NULL);
    st3m_parser_init(&p);
    PT_CHECK_EQ("init", feed_all(&p, st3m_vec_good[0].frame, st3m_vec_good[0].frame_len, NULL, NULL),
                ST3M_PARSE_MESSAGE);
}

/* Random messages of every type with random bits: encode, parse, same words. */
static void test_random_roundtrip(void)
{
    static const uint8_t types[15] = {ST3M_MSG_COMMAND,     ST3M_MSG_ARM,         ST3M_MSG_TELEMETRY,
                                      ST3M_MSG_STATUS,      ST3M_MSG_KEY_SET,     ST3M_MSG_KEY_CLEAR,
                                      ST3M_MSG_KEY_INFO,    ST3M_MSG_PARAM_GET,   ST3M_MSG_PARAM_SET,
                                      ST3M_MSG_PARAM_SAVE,  ST3M_MSG_OUTPUT_TEST, ST3M_MSG_PARAM_VALUE,
                                      ST3M_MSG_SETUP_ACK,   ST3M_MSG_NAV_UPLINK,  ST3M_MSG_ALT_SENSORS};
    uint32_t x = 0x12345678u;
    size_t it, i;
    st3m_parser_t p;
    st3m_parser_init(&p);
    for (it = 0; it < 20000u; it++) {
        st3m_msg_t m, out;
        uint8_t raw[sizeof m.u];
        uint8_t buf[ST3M_PROTO_MAX_FRAME];
        uint32_t w1[ST3M_VEC_MAX_WORDS], w2[ST3M_VEC_MAX_WORDS];
        size_t n, n1, n2;
        for (i = 0; i < sizeof raw; i++) {
            x = x * 1664525u + 1013904223u;
            raw[i] = (uint8_t)(x >> 24);
        }
        memset(&m, 0, sizeof m);
        memcpy(&m.u, raw, sizeof raw);
        m.type = types[it % 15u];
        m.seq = (uint16_t)(x >> 8);
        if ((it / 15u) % 2u == 1u) { /* every other round authenticated, with random trailer */
            m.flags = ST3M_FLAG_AUTH_TAG;
            memcpy(&m.auth, raw, sizeof m.auth);
        }
        n = st3m_encode(&m, buf, sizeof buf);
        PT_CHECK_EQ("random", n, st3m_frame_size(m.type) + (m.flags ? ST3M_PROTO_AUTH_SIZE : 0u));
        PT_CHECK(memchr(buf, 0, n - 1u) == NULL && buf[n - 1u] == 0u);
        PT_CHECK_EQ("random", feed_all(&p, buf, n, &out, NULL), ST3M_PARSE_MESSAGE);
        PT_CHECK_EQ("random", out.type, m.type);
        PT_CHECK_EQ("random", out.seq, m.seq);
        PT_CHECK_EQ("random", out.flags, m.flags);
        PT_CHECK(memcmp(&out.auth, &m.auth, sizeof m.auth) == 0);
        n1 = msg_words(&m, w1);
        n2 = msg_words(&out, w2);
        PT_CHECK(n1 == n2 && memcmp(w1, w2, n1 * sizeof w1[0]) == 0);
    }
    PT_CHECK_EQ("random", p.counters.frames_ok, 20000u);
    PT_CHECK_EQ("random", errors_total(&p), 0u);
}

/* ------------------------------------------------------------------- auth */

/* Authenticated good vectors: decoded with their trailer, re-encoded exactly by
 * st3m_encode (tag as given) and by st3m_encode_signed (tag computed with the
 * test key), and verified by st3m_auth_check for a device of their session. */
static void test_auth_good_vectors(void)
{
    st3m_hmac_key_t key;
    size_t v, i;
    st3m_hmac_key_init(&key, st3m_vec_auth_key, 32u);
    for (v = 0; v < ST3M_VEC_AUTH_N_GOOD; v++) {
        const st3m_vec_auth_good_t *g = &st3m_vec_auth_good[v];
        st3m_vec_good_t as_v1;
        st3m_parser_t p;
        st3m_msg_t m, want;
        st3m_auth_t a;
        uint32_t w[ST3M_VEC_MAX_WORDS];
        uint8_t buf[ST3M_PROTO_MAX_FRAME + 8];
        const uint8_t *body;
        size_t n, blen;

        st3m_parser_init(&p);
        PT_CHECK_EQ(g->name, feed_all(&p, g->frame, g->frame_len, &m, NULL), ST3M_PARSE_MESSAGE);
        PT_CHECK_EQ(g->name, m.type, g->type);
        PT_CHECK_EQ(g->name, m.flags, ST3M_FLAG_AUTH_TAG);
        PT_CHECK_EQ(g->name, m.seq, g->seq);
        PT_CHECK_EQ(g->name, m.auth.session, g->session);
        PT_CHECK_EQ(g->name, m.auth.counter, g->counter);
        PT_CHECK(memcmp(m.auth.tag, g->tag, 8u) == 0);
        n = msg_words(&m, w);
        PT_CHECK_EQ(g->name, n, g->n_words);
        for (i = 0; i < n && i < g->n_words; i++) {
            PT_CHECK_EQ(g->name, w[i], g->words[i]);
        }
        PT_CHECK_EQ(g->name, g->frame_len, st3m_frame_size(g->type) + ST3M_PROTO_AUTH_SIZE);

        /* the body the parser kept is what the tag covers: it verifies */
        body = st3m_parser_body(&p, &blen);
        PT_CHECK_EQ(g->name, blen, g->frame_len - 2u - ST3M_PROTO_CRC_SIZE); /* COBS byte, 0x00, CRC */
        st3m_auth_init(&a, g->session);
        st3m_auth_set_key(&a, st3m_vec_auth_key);
        a.session = g->session; /* session 0 is a vector of the codec, not a device's */
        if (g->counter > 0u) {
            PT_CHECK_EQ(g->name, st3m_auth_check(&a, body, blen, true), ST3M_AUTH_ACCEPT);
        } else {
            PT_CHECK_EQ(g->name, st3m_auth_check(&a, body, blen, true), ST3M_AUTH_REJECT_REPLAY);
        }

        memset(&as_v1, 0, sizeof as_v1);
        as_v1.type = g->type;
        as_v1.seq = g->seq;
        as_v1.n_words = g->n_words;
        memcpy(as_v1.words, g->words, sizeof as_v1.words);
        msg_from_vector(&as_v1, &want);
        want.flags = ST3M_FLAG_AUTH_TAG;
        want.auth.session = g->session;
        want.auth.counter = g->counter;
        memcpy(want.auth.tag, g->tag, 8u);
        memset(buf, 0xEE, sizeof buf);
        PT_CHECK_EQ(g->name, st3m_encode(&want, buf, sizeof buf), g->frame_len);
        PT_CHECK(memcmp(buf, g->frame, g->frame_len) == 0);
        PT_CHECK_EQ(g->name, st3m_encode(&want, buf, g->frame_len - 1u), 0u);
        memset(want.auth.tag, 0, 8u);
        memset(buf, 0xEE, sizeof buf);
        want.flags = 0u; /* st3m_encode_signed sets the flag itself */
        PT_CHECK_EQ(g->name, st3m_encode_signed(&want, &key, buf, sizeof buf), g->frame_len);
        PT_CHECK(memcmp(buf, g->frame, g->frame_len) == 0);
        PT_CHECK_EQ(g->name, buf[g->frame_len], 0xEEu);
    }
}

/* The device-rule streams: each frame parses, and st3m_auth_check gives the
 * vector's verdict for a device with (or without) the test key. */
static void test_auth_streams(void)
{
    size_t v, i;
    for (v = 0; v < ST3M_VEC_AUTH_N_STREAMS; v++) {
        const st3m_vec_auth_stream_t *s = &st3m_vec_auth_streams[v];
        st3m_auth_t a;
        st3m_parser_t p;
        st3m_auth_init(&a, s->session);
        if (s->key_set) {
            st3m_auth_set_key(&a, st3m_vec_auth_key);
        }
        st3m_parser_init(&p);
        for (i = 0; i < s->n_frames; i++) {
            st3m_msg_t m;
            const uint8_t *body;
            size_t blen;
            PT_CHECK_EQ(s->name, feed_all(&p, s->frames[i].frame, s->frames[i].len, &m, NULL),
                        ST3M_PARSE_MESSAGE);
            body = st3m_parser_body(&p, &blen);
            PT_CHECK_EQ(s->name, st3m_auth_check(&a, body, blen, (m.flags & ST3M_FLAG_AUTH_TAG) != 0u),
                        s->frames[i].verdict);
        }
    }
}

/* Every single bit flip anywhere in an authenticated frame on the wire is
 * refused: by the parser (CRC, COBS, length, ...) or by the tag. */
static void test_auth_bit_flips(void)
{
    size_t v, bit;
    unsigned long refused = 0;
    for (v = 0; v < ST3M_VEC_AUTH_N_GOOD; v++) {
        const st3m_vec_auth_good_t *g = &st3m_vec_auth_good[v];
        for (bit = 0; bit < 8u * g->frame_len; bit++) {
            uint8_t f[ST3M_PROTO_MAX_FRAME + 1];
            st3m_parser_t p;
            st3m_auth_t a;
            size_t i;
            int accepted = 0;
            memcpy(f, g->frame, g->frame_len);
            f[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
            f[g->frame_len] = 0u; /* a delimiter after, in case the flip hid the first */
            st3m_auth_init(&a, g->session);
            st3m_auth_set_key(&a, st3m_vec_auth_key);
            a.session = g->session;
            st3m_parser_init(&p);
            for (i = 0; i <= g->frame_len; i++) {
                st3m_msg_t m;
                if (st3m_parser_feed(&p, f[i], &m) == ST3M_PARSE_MESSAGE) {
                    size_t blen;
                    const uint8_t *body = st3m_parser_body(&p, &blen);
                    if (st3m_auth_check(&a, body, blen, (m.flags & ST3M_FLAG_AUTH_TAG) != 0u) ==
                        ST3M_AUTH_ACCEPT) {
                        accepted = 1;
                    }
                }
            }
            PT_CHECK_EQ(g->name, accepted, 0);
            refused++;
        }
    }
    PT_CHECK(refused > 1000u);
}

int main(void)
{
    test_crc32();
    test_cobs();
    test_sizes();
    test_good_vectors();
    test_encode_bad_args();
    test_streams();
    test_bit_flips();
    test_truncations_and_delimiters();
    test_oversize_boundary();
    test_random_roundtrip();
    test_auth_good_vectors();
    test_auth_streams();
    test_auth_bit_flips();
    return proto_test_result("test_protocol");
}
