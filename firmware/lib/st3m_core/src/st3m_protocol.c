/*
 * st3m_protocol.c - st3m wire protocol (see st3m_protocol.h, protocol/SPEC.md).
 *
 * Little-endian fields are assembled byte by byte, so the code is the same on
 * any host and never reads through unaligned pointers; float bits move
 * through memcpy.
 */
#include "st3m_protocol.h"

#include <string.h>

#include "st3m_cobs.h"
#include "st3m_crc32.h"

/* Compile-time checks (C99 has no static_assert). */
typedef char st3m_check_max_encoded[(ST3M_PROTO_MAX_ENCODED == 106u) ? 1 : -1];
typedef char st3m_check_len_fits[(ST3M_PROTO_MAX_ENCODED <= 255u) ? 1 : -1];
typedef char st3m_check_cobs_bound[(ST3M_COBS_MAX_ENCODED(ST3M_PROTO_MAX_BODY) == ST3M_PROTO_MAX_ENCODED) ? 1 : -1];
typedef char st3m_check_float[(sizeof(float) == 4u) ? 1 : -1];
/* Every setup payload fits the longest (TELEMETRY): the v1 size limits hold. */
typedef char st3m_check_setup_fits[(ST3M_PAYLOAD_PARAM_VALUE <= ST3M_PAYLOAD_TELEMETRY) ? 1 : -1];

#define ST3M_MIN_BODY (ST3M_PROTO_HEADER_SIZE + ST3M_PROTO_CRC_SIZE)

static uint16_t get_u16(const uint8_t *b);
static uint32_t get_u32(const uint8_t *b);
static float get_f32(const uint8_t *b);
static void get_f32s(const uint8_t *b, float *dst, size_t n);
static uint8_t *put_u16(uint8_t *b, uint16_t v);
static uint8_t *put_u32(uint8_t *b, uint32_t v);
static uint8_t *put_f32s(uint8_t *b, const float *src, size_t n);
static size_t encode_signed_part(const st3m_msg_t *msg, uint8_t *body);
static size_t encode_frame(const st3m_msg_t *msg, const st3m_hmac_key_t *key, uint8_t *buf, size_t buf_size);
static void decode_payload(const uint8_t *pl, uint8_t type, st3m_msg_t *m);
static st3m_parse_result_t finish_frame(st3m_parser_t *p, size_t len, st3m_msg_t *out);

/* ------------------------------------------------------------ byte order */

static uint16_t get_u16(const uint8_t *b)
{
    return (uint16_t)((uint16_t)b[0] | (uint16_t)((uint16_t)b[1] << 8));
}

static uint32_t get_u32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static float get_f32(const uint8_t *b)
{
    const uint32_t bits = get_u32(b);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static void get_f32s(const uint8_t *b, float *dst, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        dst[i] = get_f32(b + 4u * i);
    }
}

static uint8_t *put_u16(uint8_t *b, uint16_t v)
{
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)(v >> 8);
    return b + 2;
}

static uint8_t *put_u32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)((v >> 8) & 0xFFu);
    b[2] = (uint8_t)((v >> 16) & 0xFFu);
    b[3] = (uint8_t)(v >> 24);
    return b + 4;
}

static uint8_t *put_f32s(uint8_t *b, const float *src, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        uint32_t bits;
        memcpy(&bits, &src[i], sizeof bits);
        b = put_u32(b, bits);
    }
    return b;
}

/* ---------------------------------------------------------------- sizes */

int st3m_type_known(uint8_t type)
{
    switch (type) {
    case ST3M_MSG_COMMAND:
    case ST3M_MSG_ARM:
    case ST3M_MSG_KEY_SET:
    case ST3M_MSG_KEY_CLEAR:
    case ST3M_MSG_NAV_UPLINK:
    case ST3M_MSG_TELEMETRY:
    case ST3M_MSG_STATUS:
    case ST3M_MSG_KEY_INFO:
    case ST3M_MSG_ALT_SENSORS:
    case ST3M_MSG_PARAM_GET:
    case ST3M_MSG_PARAM_SET:
    case ST3M_MSG_PARAM_SAVE:
    case ST3M_MSG_OUTPUT_TEST:
    case ST3M_MSG_PARAM_VALUE:
    case ST3M_MSG_SETUP_ACK:
        return 1;
    default:
        return 0;
    }
}

size_t st3m_payload_size(uint8_t type)
{
    switch (type) {
    case ST3M_MSG_COMMAND:
        return ST3M_PAYLOAD_COMMAND;
    case ST3M_MSG_ARM:
        return ST3M_PAYLOAD_ARM;
    case ST3M_MSG_KEY_SET:
        return ST3M_PAYLOAD_KEY_SET;
    case ST3M_MSG_NAV_UPLINK:
        return ST3M_PAYLOAD_NAV_UPLINK;
    case ST3M_MSG_TELEMETRY:
        return ST3M_PAYLOAD_TELEMETRY;
    case ST3M_MSG_STATUS:
        return ST3M_PAYLOAD_STATUS;
    case ST3M_MSG_KEY_INFO:
        return ST3M_PAYLOAD_KEY_INFO;
    case ST3M_MSG_ALT_SENSORS:
        return ST3M_PAYLOAD_ALT_SENSORS;
    case ST3M_MSG_PARAM_GET:
        return ST3M_PAYLOAD_PARAM_GET;
    case ST3M_MSG_PARAM_SET:
        return ST3M_PAYLOAD_PARAM_SET;
    case ST3M_MSG_OUTPUT_TEST:
        return ST3M_PAYLOAD_OUTPUT_TEST;
    case ST3M_MSG_PARAM_VALUE:
        return ST3M_PAYLOAD_PARAM_VALUE;
    case ST3M_MSG_SETUP_ACK:
        return ST3M_PAYLOAD_SETUP_ACK;
    default: /* KEY_CLEAR and PARAM_SAVE have no payload; unknown types have none either */
        return 0u;
    }
}

size_t st3m_frame_size(uint8_t type)
{
    /* body + 1 COBS code byte (bodies are < 254 bytes) + 0x00 */
    return st3m_type_known(type) ? ST3M_MIN_BODY + st3m_payload_size(type) + 2u : 0u;
}

/* -------------------------------------------------------------- encoder */

/* Writes header, payload and (when authenticated) session and counter of a
 * known type: every byte the tag covers. Returns their length. */
static size_t encode_signed_part(const st3m_msg_t *msg, uint8_t *body)
{
    uint8_t *b = body;

    *b++ = (uint8_t)ST3M_PROTO_VERSION;
    *b++ = msg->type;
    *b++ = msg->flags;
    b = put_u16(b, msg->seq);
    switch (msg->type) {
    case ST3M_MSG_COMMAND:
        b = put_f32s(b, msg->u.command.throttle, 3u);
        b = put_f32s(b, msg->u.command.tilt, 2u);
        break;
    case ST3M_MSG_ARM:
        *b++ = msg->u.arm.arm;
        break;
    case ST3M_MSG_KEY_SET:
        memcpy(b, msg->u.key_set.key, ST3M_PAYLOAD_KEY_SET);
        b += ST3M_PAYLOAD_KEY_SET;
        break;
    case ST3M_MSG_KEY_CLEAR:
        break;
    case ST3M_MSG_NAV_UPLINK: {
        const st3m_nav_uplink_t *n = &msg->u.nav_uplink;
        b = put_u32(b, n->t_meas_us);
        b = put_u32(b, n->t_ref_us);
        b = put_f32s(b, n->pos, 3u);
        b = put_f32s(b, n->vel, 3u);
        b = put_f32s(b, &n->pos_sigma, 1u);
        b = put_f32s(b, &n->vel_sigma, 1u);
        b = put_f32s(b, n->ref_pos, 3u);
        b = put_f32s(b, n->ref_vel, 3u);
        b = put_f32s(b, n->ref_acc, 3u);
        b = put_f32s(b, &n->ref_yaw, 1u);
        break;
    }
    case ST3M_MSG_KEY_INFO:
        memcpy(b, msg->u.key_info.key_id, 4u);
        b[4] = msg->u.key_info.key_set;
        b += ST3M_PAYLOAD_KEY_INFO;
        break;
    case ST3M_MSG_ALT_SENSORS: {
        const st3m_alt_sensors_t *a = &msg->u.alt_sensors;
        b = put_u32(b, a->baro_t_us);
        b = put_u32(b, a->range_t_us);
        b = put_f32s(b, &a->baro_alt_m, 1u);
        b = put_f32s(b, &a->range_m, 1u);
        *b++ = a->flags;
        break;
    }
    case ST3M_MSG_PARAM_GET:
        b = put_u16(b, msg->u.param_get.index);
        break;
    case ST3M_MSG_PARAM_SET:
        b = put_u16(b, msg->u.param_set.index);
        b = put_f32s(b, &msg->u.param_set.value, 1u);
        break;
    case ST3M_MSG_PARAM_SAVE:
        break;
    case ST3M_MSG_OUTPUT_TEST:
        *b++ = msg->u.output_test.mask;
        b = put_f32s(b, &msg->u.output_test.value, 1u);
        b = put_u16(b, msg->u.output_test.duration_ms);
        break;
    case ST3M_MSG_PARAM_VALUE: {
        const st3m_param_value_t *v = &msg->u.param_value;
        b = put_u16(b, v->index);
        b = put_u16(b, v->count);
        b = put_f32s(b, &v->value, 1u);
        *b++ = v->result;
        *b++ = v->load_status;
        *b++ = v->unsaved;
        *b++ = v->reserved;
        memcpy(b, v->name, ST3M_PARAM_NAME_SIZE);
        b += ST3M_PARAM_NAME_SIZE;
        break;
    }
    case ST3M_MSG_SETUP_ACK:
        *b++ = msg->u.setup_ack.request_type;
        *b++ = msg->u.setup_ack.result;
        b = put_u16(b, msg->u.setup_ack.request_seq);
        *b++ = msg->u.setup_ack.load_status;
        break;
    case ST3M_MSG_TELEMETRY: {
        const st3m_telemetry_t *t = &msg->u.telemetry;
        b = put_u32(b, t->time_us);
        b = put_f32s(b, t->accel, 3u);
        b = put_f32s(b, t->gyro, 3u);
        b = put_f32s(b, t->quat, 4u);
        b = put_u16(b, t->last_cmd_seq);
        *b++ = t->state;
        *b++ = t->flags;
        break;
    }
    default: { /* ST3M_MSG_STATUS: the caller checked the type */
        const st3m_status_t *s = &msg->u.status;
        b = put_u32(b, s->time_us);
        b = put_u32(b, s->frames_ok);
        b = put_u32(b, s->crc_errors);
        b = put_u32(b, s->framing_errors);
        b = put_u32(b, s->rejected_commands);
        b = put_u16(b, s->loop_overruns);
        b = put_u16(b, s->battery_mv);
        b = put_u32(b, s->auth_rejected);
        break;
    }
    }
    if (msg->flags & ST3M_FLAG_AUTH_TAG) {
        b = put_u32(b, msg->auth.session);
        b = put_u32(b, msg->auth.counter);
    }
    return (size_t)(b - body);
}

/* The frame of msg; the tag is computed with key when key is not NULL, else
 * taken from msg->auth. */
static size_t encode_frame(const st3m_msg_t *msg, const st3m_hmac_key_t *key, uint8_t *buf, size_t buf_size)
{
    uint8_t body[ST3M_PROTO_MAX_BODY];
    size_t need, n, enc_len;
    const int auth = (msg->flags & ST3M_FLAG_AUTH_TAG) != 0u;

    if ((msg->flags & (uint8_t)~ST3M_FLAG_AUTH_TAG) != 0u) {
        return 0u;
    }
    need = st3m_frame_size(msg->type);
    if (need == 0u) {
        return 0u;
    }
    need += auth ? ST3M_PROTO_AUTH_SIZE : 0u;
    if (buf_size < need) {
        return 0u;
    }
    n = encode_signed_part(msg, body);
    if (auth) {
        if (key != NULL) {
            uint8_t mac[ST3M_HMAC_SHA256_BYTES];
            st3m_hmac_sha256(key, body, n, mac);
            memcpy(body + n, mac, ST3M_PROTO_TAG_SIZE);
        } else {
            memcpy(body + n, msg->auth.tag, ST3M_PROTO_TAG_SIZE);
        }
        n += ST3M_PROTO_TAG_SIZE;
    }
    (void)put_u32(body + n, st3m_crc32(body, n));
    n += ST3M_PROTO_CRC_SIZE;
    enc_len = st3m_cobs_encode(body, n, buf, need - 1u);
    if (enc_len != need - 1u) {
        return 0u; /* cannot happen: every body encodes to n + 1 */
    }
    buf[enc_len] = 0u;
    return need;
}

size_t st3m_encode(const st3m_msg_t *msg, uint8_t *buf, size_t buf_size)
{
    if (msg == NULL || buf == NULL) {
        return 0u;
    }
    return encode_frame(msg, NULL, buf, buf_size);
}

size_t st3m_encode_signed(const st3m_msg_t *msg, const st3m_hmac_key_t *key, uint8_t *buf, size_t buf_size)
{
    st3m_msg_t m;
    if (msg == NULL || key == NULL || buf == NULL) {
        return 0u;
    }
    m = *msg;
    m.flags = ST3M_FLAG_AUTH_TAG;
    return encode_frame(&m, key, buf, buf_size);
}

/* --------------------------------------------------------------- parser */

void st3m_parser_init(st3m_parser_t *p)
{
    memset(p, 0, sizeof *p);
}

uint32_t st3m_parser_framing_errors(const st3m_parser_t *p)
{
    const st3m_parser_counters_t *c = &p->counters;
    return c->length_errors + c->type_errors + c->version_errors + c->flag_errors + c->cobs_errors +
           c->oversize_errors;
}

/* Decodes a payload whose type and length have been checked. */
static void decode_payload(const uint8_t *pl, uint8_t type, st3m_msg_t *m)
{
    switch (type) {
    case ST3M_MSG_COMMAND:
        get_f32s(pl, m->u.command.throttle, 3u);
        get_f32s(pl + 12, m->u.command.tilt, 2u);
        break;
    case ST3M_MSG_ARM:
        m->u.arm.arm = pl[0];
        break;
    case ST3M_MSG_KEY_SET:
        memcpy(m->u.key_set.key, pl, ST3M_PAYLOAD_KEY_SET);
        break;
    case ST3M_MSG_KEY_CLEAR:
        break;
    case ST3M_MSG_NAV_UPLINK: {
        st3m_nav_uplink_t *n = &m->u.nav_uplink;
        n->t_meas_us = get_u32(pl);
        n->t_ref_us = get_u32(pl + 4);
        get_f32s(pl + 8, n->pos, 3u);
        get_f32s(pl + 20, n->vel, 3u);
        get_f32s(pl + 32, &n->pos_sigma, 1u);
        get_f32s(pl + 36, &n->vel_sigma, 1u);
        get_f32s(pl + 40, n->ref_pos, 3u);
        get_f32s(pl + 52, n->ref_vel, 3u);
        get_f32s(pl + 64, n->ref_acc, 3u);
        get_f32s(pl + 76, &n->ref_yaw, 1u);
        break;
    }
    case ST3M_MSG_KEY_INFO:
        memcpy(m->u.key_info.key_id, pl, 4u);
        m->u.key_info.key_set = pl[4];
        break;
    case ST3M_MSG_ALT_SENSORS: {
        st3m_alt_sensors_t *a = &m->u.alt_sensors;
        a->baro_t_us = get_u32(pl);
        a->range_t_us = get_u32(pl + 4);
        get_f32s(pl + 8, &a->baro_alt_m, 1u);
        get_f32s(pl + 12, &a->range_m, 1u);
        a->flags = pl[16];
        break;
    }
    case ST3M_MSG_PARAM_GET:
        m->u.param_get.index = get_u16(pl);
        break;
    case ST3M_MSG_PARAM_SET:
        m->u.param_set.index = get_u16(pl);
        m->u.param_set.value = get_f32(pl + 2);
        break;
    case ST3M_MSG_PARAM_SAVE:
        break;
    case ST3M_MSG_OUTPUT_TEST:
        m->u.output_test.mask = pl[0];
        m->u.output_test.value = get_f32(pl + 1);
        m->u.output_test.duration_ms = get_u16(pl + 5);
        break;
    case ST3M_MSG_PARAM_VALUE: {
        st3m_param_value_t *v = &m->u.param_value;
        v->index = get_u16(pl);
        v->count = get_u16(pl + 2);
        v->value = get_f32(pl + 4);
        v->result = pl[8];
        v->load_status = pl[9];
        v->unsaved = pl[10];
        v->reserved = pl[11];
        memcpy(v->name, pl + 12, ST3M_PARAM_NAME_SIZE);
        break;
    }
    case ST3M_MSG_SETUP_ACK:
        m->u.setup_ack.request_type = pl[0];
        m->u.setup_ack.result = pl[1];
        m->u.setup_ack.request_seq = get_u16(pl + 2);
        m->u.setup_ack.load_status = pl[4];
        break;
    case ST3M_MSG_TELEMETRY: {
        st3m_telemetry_t *t = &m->u.telemetry;
        t->time_us = get_u32(pl);
        get_f32s(pl + 4, t->accel, 3u);
        get_f32s(pl + 16, t->gyro, 3u);
        get_f32s(pl + 28, t->quat, 4u);
        t->last_cmd_seq = get_u16(pl + 44);
        t->state = pl[46];
        t->flags = pl[47];
        break;
    }
    default: { /* ST3M_MSG_STATUS */
        st3m_status_t *s = &m->u.status;
        s->time_us = get_u32(pl);
        s->frames_ok = get_u32(pl + 4);
        s->crc_errors = get_u32(pl + 8);
        s->framing_errors = get_u32(pl + 12);
        s->rejected_commands = get_u32(pl + 16);
        s->loop_overruns = get_u16(pl + 20);
        s->battery_mv = get_u16(pl + 22);
        s->auth_rejected = get_u32(pl + 24);
        break;
    }
    }
}

/*
 * Judges the run of len (1..ST3M_PROTO_MAX_ENCODED) bytes in p->buf. The
 * order of the checks is part of the spec (SPEC.md, "Receiver rules").
 */
static st3m_parse_result_t finish_frame(st3m_parser_t *p, size_t len, st3m_msg_t *out)
{
    uint8_t *b = p->buf;
    st3m_parser_counters_t *c = &p->counters;
    size_t n = 0, payload, want;

    if (!st3m_cobs_decode(b, len, b, sizeof p->buf, &n)) {
        c->cobs_errors++;
        return ST3M_PARSE_ERR_COBS;
    }
    if (n < ST3M_MIN_BODY) {
        c->length_errors++;
        return ST3M_PARSE_ERR_LENGTH;
    }
    if (st3m_crc32(b, n - ST3M_PROTO_CRC_SIZE) != get_u32(b + n - ST3M_PROTO_CRC_SIZE)) {
        c->crc_errors++;
        return ST3M_PARSE_ERR_CRC;
    }
    if (b[0] != ST3M_PROTO_VERSION) {
        c->version_errors++;
        return ST3M_PARSE_ERR_VERSION;
    }
    if ((b[2] & (uint8_t)~ST3M_FLAG_AUTH_TAG) != 0u) {
        c->flag_errors++;
        return ST3M_PARSE_ERR_FLAGS;
    }
    if (!st3m_type_known(b[1])) {
        c->type_errors++;
        return ST3M_PARSE_ERR_TYPE;
    }
    payload = st3m_payload_size(b[1]);
    want = ST3M_MIN_BODY + payload + (b[2] != 0u ? ST3M_PROTO_AUTH_SIZE : 0u);
    if (n != want) {
        c->length_errors++;
        return ST3M_PARSE_ERR_LENGTH;
    }
    c->frames_ok++;
    p->body_len = (uint8_t)(n - ST3M_PROTO_CRC_SIZE);
    if (out != NULL) {
        memset(out, 0, sizeof *out);
        out->type = b[1];
        out->flags = b[2];
        out->seq = get_u16(b + 3);
        decode_payload(b + ST3M_PROTO_HEADER_SIZE, b[1], out);
        if (b[2] != 0u) {
            const uint8_t *t = b + ST3M_PROTO_HEADER_SIZE + payload;
            out->auth.session = get_u32(t);
            out->auth.counter = get_u32(t + 4);
            memcpy(out->auth.tag, t + 8, ST3M_PROTO_TAG_SIZE);
        }
    }
    return ST3M_PARSE_MESSAGE;
}

const uint8_t *st3m_parser_body(const st3m_parser_t *p, size_t *len)
{
    *len = p->body_len;
    return p->buf;
}

st3m_parse_result_t st3m_parser_feed(st3m_parser_t *p, uint8_t byte, st3m_msg_t *out)
{
    p->body_len = 0u;
    if (byte == 0u) {
        const size_t len = p->len;
        p->len = 0u;
        if (p->discarding) {
            p->discarding = 0u;
            return ST3M_PARSE_INCOMPLETE;
        }
        if (len == 0u) {
            return ST3M_PARSE_INCOMPLETE; /* empty run: not a frame */
        }
        return finish_frame(p, len, out);
    }
    if (p->discarding) {
        return ST3M_PARSE_INCOMPLETE;
    }
    if (p->len >= ST3M_PROTO_MAX_ENCODED) {
        p->len = 0u;
        p->discarding = 1u;
        p->counters.oversize_errors++;
        return ST3M_PARSE_ERR_OVERSIZE;
    }
    p->buf[p->len++] = byte;
    return ST3M_PARSE_INCOMPLETE;
}

/* ------------------------------------------------------- whole buffers */

size_t st3m_parse_buffer(st3m_parser_t *p, const uint8_t *data, size_t len,
                         st3m_parse_event_t *events, size_t max_events, size_t *consumed)
{
    st3m_msg_t scratch;
    size_t i, count = 0;

    if (events != NULL && max_events == 0u) {
        len = 0u;
    }
    for (i = 0; i < len; i++) {
        st3m_msg_t *m = events != NULL ? &events[count].msg : &scratch;
        const st3m_parse_result_t r = st3m_parser_feed(p, data[i], m);
        if (r == ST3M_PARSE_INCOMPLETE) {
            continue;
        }
        if (events != NULL) {
            events[count].offset = i;
            events[count].result = (uint8_t)r;
            if (r != ST3M_PARSE_MESSAGE) {
                memset(&events[count].msg, 0, sizeof events[count].msg);
            }
        }
        count++;
        if (events != NULL && count == max_events) {
            i++;
            break;
        }
    }
    if (consumed != NULL) {
        *consumed = i;
    }
    return count;
}

size_t st3m_sizeof_msg(void)
{
    return sizeof(st3m_msg_t);
}

size_t st3m_sizeof_parser(void)
{
    return sizeof(st3m_parser_t);
}

size_t st3m_sizeof_parse_event(void)
{
    return sizeof(st3m_parse_event_t);
}
