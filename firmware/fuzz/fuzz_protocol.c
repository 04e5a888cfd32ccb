/*
 * fuzz_protocol.c - libFuzzer target for the st3m protocol parser and encoder.
 *
 * Feeds arbitrary bytes to st3m_parser_feed and checks, after every byte:
 *   - the result is a known st3m_parse_result_t;
 *   - the counters never decrease, and exactly the counter of the result
 *     (none for INCOMPLETE) goes up by exactly one;
 *   - OVERSIZE comes only at the first byte past ST3M_PROTO_MAX_ENCODED of a
 *     run, every other result only at a 0x00;
 *   - a MESSAGE has a known type and re-encodes to exactly the bytes since
 *     the previous 0x00 (plus the 0x00);
 * and at the end that st3m_parse_buffer on a second parser saw the same
 * number of events and counters. The input is also used as the raw bytes of
 * a message of each type, which must survive encode -> parse bit for bit,
 * unauthenticated and signed (the signed frame verifies, one flipped tag bit
 * does not).
 *
 * The authenticated path: every parsed frame is judged by st3m_auth_check for
 * a device with the test key (bytes 0x00..0x1f, the vectors' session) and one
 * without; ACCEPT must mean exactly "tag = HMAC-SHA256(key, body before the
 * tag)[0..7] computed here, session S, counter above the last accepted" (with
 * a key) and "unauthenticated" (without). The same bytes drive a whole device
 * (st3m_fw) with that key on both ports: it may apply only frames that
 * verified, and never takes KEY_SET / KEY_CLEAR from the radio port.
 * Out-of-bounds accesses are ASan's to find (make fuzz-smoke).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "st3m_auth.h"
#include "st3m_fw.h"
#include "st3m_protocol.h"

#define FUZZ_SESSION 0x5e5510a7u /* protocol/vectors.json auth.session: its seeds verify */

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define CHECK(cond)        \
    do {                   \
        if (!(cond)) {     \
            abort();       \
        }                  \
    } while (0)

static uint32_t *counter_of(st3m_parser_counters_t *c, st3m_parse_result_t r)
{
    switch (r) {
    case ST3M_PARSE_MESSAGE:
        return &c->frames_ok;
    case ST3M_PARSE_ERR_CRC:
        return &c->crc_errors;
    case ST3M_PARSE_ERR_LENGTH:
        return &c->length_errors;
    case ST3M_PARSE_ERR_TYPE:
        return &c->type_errors;
    case ST3M_PARSE_ERR_VERSION:
        return &c->version_errors;
    case ST3M_PARSE_ERR_FLAGS:
        return &c->flag_errors;
    case ST3M_PARSE_ERR_COBS:
        return &c->cobs_errors;
    case ST3M_PARSE_ERR_OVERSIZE:
        return &c->oversize_errors;
    default:
        return NULL;
    }
}

static void check_counters(const st3m_parser_counters_t *before, const st3m_parser_counters_t *after,
                           st3m_parse_result_t r)
{
    st3m_parser_counters_t expect = *before;
    uint32_t *slot = counter_of(&expect, r);
    if (slot != NULL) {
        (*slot)++;
    } else {
        CHECK(r == ST3M_PARSE_INCOMPLETE);
    }
    CHECK(memcmp(&expect, after, sizeof expect) == 0);
}

static void fuzz_parser(const uint8_t *data, size_t size)
{
    st3m_parser_t p, q;
    uint8_t run[ST3M_PROTO_MAX_FRAME];
    size_t run_len = 0; /* bytes since the last 0x00 (saturating past the max) */
    size_t i, events = 0, consumed = 0;

    st3m_parser_init(&p);
    for (i = 0; i < size; i++) {
        const uint8_t byte = data[i];
        const st3m_parser_counters_t before = p.counters;
        st3m_msg_t msg;
        st3m_parse_result_t r;

        memset(&msg, 0xA5, sizeof msg);
        r = st3m_parser_feed(&p, byte, &msg);
        CHECK(r >= ST3M_PARSE_INCOMPLETE && r <= ST3M_PARSE_ERR_OVERSIZE);
        check_counters(&before, &p.counters, r);
        if (r != ST3M_PARSE_INCOMPLETE) {
            events++;
        }
        if (r == ST3M_PARSE_ERR_OVERSIZE) {
            CHECK(byte != 0u && run_len == ST3M_PROTO_MAX_ENCODED);
        } else if (r != ST3M_PARSE_INCOMPLETE) {
            CHECK(byte == 0u && run_len >= 1u && run_len <= ST3M_PROTO_MAX_ENCODED);
        }
        if (r == ST3M_PARSE_MESSAGE) {
            uint8_t enc[ST3M_PROTO_MAX_FRAME + 4];
            size_t n;
            CHECK(st3m_type_known(msg.type));
            CHECK(msg.flags == 0u || msg.flags == ST3M_FLAG_AUTH_TAG);
            n = st3m_encode(&msg, enc, sizeof enc);
            CHECK(n == run_len + 1u && n == st3m_frame_size(msg.type) + (msg.flags ? ST3M_PROTO_AUTH_SIZE : 0u));
            CHECK(memcmp(enc, run, run_len) == 0 && enc[run_len] == 0u);
        }
        if (byte == 0u) {
            run_len = 0;
        } else if (run_len <= ST3M_PROTO_MAX_ENCODED) {
            if (run_len < sizeof run) {
                run[run_len] = byte;
            }
            run_len++;
        }
        /* an oversize run stays oversize (run_len saturates at MAX+1) until a 0x00 */
    }
    CHECK(st3m_parser_framing_errors(&p) ==
          p.counters.length_errors + p.counters.type_errors + p.counters.version_errors +
              p.counters.flag_errors + p.counters.cobs_errors + p.counters.oversize_errors);

    st3m_parser_init(&q);
    CHECK(st3m_parse_buffer(&q, data, size, NULL, 0u, &consumed) == events);
    CHECK(consumed == size);
    CHECK(memcmp(&p.counters, &q.counters, sizeof p.counters) == 0);
}

/* The input as the raw union bytes of a message of each type: encode, parse, compare. */
static const uint8_t fuzz_key[32] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13, 14, 15,
                                     16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31};

static uint32_t get_u32_le(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

/* The device rule on every parsed frame, against an independent statement of
 * it; then a whole device with the key. */
static void fuzz_auth(const uint8_t *data, size_t size)
{
    st3m_auth_t with, without;
    st3m_hmac_key_t hk;
    st3m_parser_t p;
    uint32_t last = 0;
    size_t i, verified = 0;
    st3m_auth_init(&with, FUZZ_SESSION);
    st3m_auth_set_key(&with, fuzz_key);
    st3m_auth_init(&without, FUZZ_SESSION);
    st3m_hmac_key_init(&hk, fuzz_key, sizeof fuzz_key);
    st3m_parser_init(&p);
    for (i = 0; i < size; i++) {
        st3m_msg_t m;
        size_t len;
        const uint8_t *body;
        int authed, expect;
        st3m_auth_verdict_t v;
        if (st3m_parser_feed(&p, data[i], &m) != ST3M_PARSE_MESSAGE) {
            continue;
        }
        body = st3m_parser_body(&p, &len);
        authed = (m.flags & ST3M_FLAG_AUTH_TAG) != 0u;
        CHECK(!authed || len >= ST3M_AUTH_TRAILER_SIZE);
        v = st3m_auth_check(&without, body, len, authed != 0);
        CHECK(authed ? v == ST3M_AUTH_REJECT_NO_KEY : v == ST3M_AUTH_ACCEPT);
        expect = 0;
        if (authed) {
            uint8_t mac[32];
            const uint8_t *t = body + len - ST3M_AUTH_TRAILER_SIZE;
            st3m_hmac_sha256(&hk, body, len - ST3M_AUTH_TAG_SIZE, mac);
            CHECK(get_u32_le(t) == m.auth.session && get_u32_le(t + 4) == m.auth.counter);
            CHECK(memcmp(t + 8, m.auth.tag, 8u) == 0);
            expect = memcmp(mac, t + 8, 8u) == 0 && m.auth.session == FUZZ_SESSION && m.auth.counter > last;
        }
        v = st3m_auth_check(&with, body, len, authed != 0);
        CHECK((v == ST3M_AUTH_ACCEPT) == (expect != 0));
        if (expect) {
            last = m.auth.counter;
            verified++;
        }
    }
    {
        /* a device with the key, the same bytes on each port in turn */
        static st3m_fw_t fw;
        st3m_fw_counters_t c;
        st3m_fw_outputs_t out;
        int port;
        for (port = 0; port < ST3M_FW_N_PORTS; port++) {
            uint8_t id[4];
            uint32_t s;
            CHECK(st3m_fw_init(&fw, NULL, 0u));
            st3m_fw_auth_begin(&fw, FUZZ_SESSION, fuzz_key);
            st3m_fw_rx_port(&fw, port, data, size, 1000u);
            (void)st3m_fw_update(&fw, 2000u, &out);
            st3m_fw_get_counters(&fw, &c);
            if (port == ST3M_FW_PORT_RADIO) {
                /* the key cannot change here: COMMANDs and ARM decisions only from verified frames */
                CHECK(c.commands_ok + c.rejected_commands + c.arms_refused <= verified);
                if (verified == 0u) {
                    CHECK(out.state == ST3M_STATE_DISARMED && c.commands_ok == 0u);
                }
                CHECK(c.keys_changed == 0u);
                CHECK(st3m_fw_key_info(&fw, id, &s) && s == FUZZ_SESSION);
            } else {
                /* on USB a KEY_SET / KEY_CLEAR may change the key: the session never changes */
                (void)st3m_fw_key_info(&fw, id, &s);
                CHECK(s == FUZZ_SESSION);
            }
        }
    }
}

static void fuzz_encoder(const uint8_t *data, size_t size)
{
    static const uint8_t types[7] = {ST3M_MSG_COMMAND, ST3M_MSG_ARM,       ST3M_MSG_TELEMETRY, ST3M_MSG_STATUS,
                                     ST3M_MSG_KEY_SET, ST3M_MSG_KEY_CLEAR, ST3M_MSG_KEY_INFO};
    size_t t;
    for (t = 0; t < 7u; t++) {
        st3m_msg_t m, out;
        st3m_parser_t p;
        uint8_t enc[ST3M_PROTO_MAX_FRAME];
        size_t n, i;
        st3m_parse_result_t r;

        memset(&m, 0, sizeof m);
        memcpy(&m.u, data, size < sizeof m.u ? size : sizeof m.u);
        m.type = types[t];
        m.seq = size >= 2u ? (uint16_t)(data[0] | (data[1] << 8)) : 0u;
        n = st3m_encode(&m, enc, size % (sizeof enc + 1u)); /* buffer size from the input too */
        if (n == 0u) {
            CHECK(size % (sizeof enc + 1u) < st3m_frame_size(m.type));
            continue;
        }
        CHECK(n == st3m_frame_size(m.type));
        st3m_parser_init(&p);
        for (i = 0; i < n; i++) {
            r = st3m_parser_feed(&p, enc[i], &out);
            CHECK(i + 1u == n ? r == ST3M_PARSE_MESSAGE : r == ST3M_PARSE_INCOMPLETE);
        }
        CHECK(out.type == m.type && out.seq == m.seq);
        switch (m.type) { /* compare the active member field by field (padding aside) */
        case ST3M_MSG_COMMAND:
            CHECK(memcmp(&out.u.command, &m.u.command, sizeof m.u.command) == 0);
            break;
        case ST3M_MSG_ARM:
            CHECK(out.u.arm.arm == m.u.arm.arm);
            break;
        case ST3M_MSG_TELEMETRY:
            CHECK(out.u.telemetry.time_us == m.u.telemetry.time_us);
            CHECK(memcmp(out.u.telemetry.accel, m.u.telemetry.accel, sizeof m.u.telemetry.accel) == 0);
            CHECK(memcmp(out.u.telemetry.gyro, m.u.telemetry.gyro, sizeof m.u.telemetry.gyro) == 0);
            CHECK(memcmp(out.u.telemetry.quat, m.u.telemetry.quat, sizeof m.u.telemetry.quat) == 0);
            CHECK(out.u.telemetry.last_cmd_seq == m.u.telemetry.last_cmd_seq);
            CHECK(out.u.telemetry.state == m.u.telemetry.state);
            CHECK(out.u.telemetry.flags == m.u.telemetry.flags);
            break;
        case ST3M_MSG_STATUS:
            CHECK(memcmp(&out.u.status, &m.u.status, sizeof m.u.status) == 0); /* no padding */
            break;
        case ST3M_MSG_KEY_SET:
            CHECK(memcmp(out.u.key_set.key, m.u.key_set.key, 32u) == 0);
            break;
        case ST3M_MSG_KEY_INFO:
            CHECK(memcmp(out.u.key_info.key_id, m.u.key_info.key_id, 4u) == 0);
            CHECK(out.u.key_info.key_set == m.u.key_info.key_set);
            break;
        default:
            break;
        }
        /* signed with the input's session and counter: parses, verifies; one tag bit flipped does not */
        {
            st3m_hmac_key_t hk;
            st3m_auth_t a;
            size_t len;
            const uint8_t *body;
            st3m_hmac_key_init(&hk, fuzz_key, sizeof fuzz_key);
            m.auth.session = size >= 6u ? get_u32_le(data + 2) | 1u : 1u;
            m.auth.counter = size >= 10u ? get_u32_le(data + 6) | 1u : 1u;
            n = st3m_encode_signed(&m, &hk, enc, sizeof enc);
            CHECK(n == st3m_frame_size(m.type) + ST3M_PROTO_AUTH_SIZE);
            st3m_parser_init(&p);
            for (i = 0; i < n; i++) {
                r = st3m_parser_feed(&p, enc[i], &out);
            }
            CHECK(r == ST3M_PARSE_MESSAGE && out.flags == ST3M_FLAG_AUTH_TAG);
            CHECK(out.auth.session == m.auth.session && out.auth.counter == m.auth.counter);
            st3m_auth_init(&a, m.auth.session);
            st3m_auth_set_key(&a, fuzz_key);
            body = st3m_parser_body(&p, &len);
            {
                uint8_t flipped[ST3M_PROTO_MAX_BODY];
                memcpy(flipped, body, len);
                flipped[len - 1u - (size % 8u)] ^= (uint8_t)(1u << (size % 7u));
                CHECK(st3m_auth_check(&a, flipped, len, true) == ST3M_AUTH_REJECT_BAD_TAG);
            }
            CHECK(st3m_auth_check(&a, body, len, true) == ST3M_AUTH_ACCEPT);
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_parser(data, size);
    fuzz_encoder(data, size);
    fuzz_auth(data, size);
    return 0;
}
