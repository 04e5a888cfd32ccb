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
 * a message of each type, which must survive encode -> parse bit for bit.
 * Out-of-bounds accesses are ASan's to find (make fuzz-smoke).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "st3m_protocol.h"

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
            CHECK(st3m_payload_size(msg.type) != 0u);
            n = st3m_encode(&msg, enc, sizeof enc);
            CHECK(n == run_len + 1u && n == st3m_frame_size(msg.type));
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
static void fuzz_encoder(const uint8_t *data, size_t size)
{
    static const uint8_t types[4] = {ST3M_MSG_COMMAND, ST3M_MSG_ARM, ST3M_MSG_TELEMETRY, ST3M_MSG_STATUS};
    size_t t;
    for (t = 0; t < 4u; t++) {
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
        default:
            CHECK(memcmp(&out.u.status, &m.u.status, sizeof m.u.status) == 0); /* no padding */
            break;
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_parser(data, size);
    fuzz_encoder(data, size);
    return 0;
}
