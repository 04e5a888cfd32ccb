/* test_auth.c: the authenticated-frame rules of st3m_auth.h on hand-built
 * bodies (the codec's own tests use protocol/vectors.json): accept, bad tag
 * (every bit of the signed bytes and the tag), wrong session, replays and
 * old counters, unauthenticated with a key, authenticated without one. */
#include <string.h>

#include "fw_test.h"
#include "st3m_auth.h"
#include "st3m_hmac.h"

#define S 0x1234ABCDu

static const uint8_t kKey[32] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13, 14, 15,
                                 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31};

static void put_u32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
    b[2] = (uint8_t)(v >> 16);
    b[3] = (uint8_t)(v >> 24);
}

/* An ARM body (5 header + 1 payload) with trailer; returns its length (no CRC). */
static size_t arm_body(uint8_t *b, uint32_t session, uint32_t counter, const uint8_t *key)
{
    uint8_t mac[32];
    b[0] = 1u;
    b[1] = 0x02u;
    b[2] = 0x01u;
    b[3] = 7u;
    b[4] = 0u;
    b[5] = 1u;
    put_u32(b + 6, session);
    put_u32(b + 10, counter);
    st3m_hmac_sha256_raw(key, 32u, b, 14u, mac);
    memcpy(b + 14, mac, 8u);
    return 22u;
}

static void test_accept_and_replay(void)
{
    st3m_auth_t a;
    uint8_t b[32];
    size_t n;
    st3m_auth_init(&a, S);
    st3m_auth_set_key(&a, kKey);
    FW_CHECK(a.key_id[0] == 0x63u && a.key_id[1] == 0x0du && a.key_id[2] == 0xcdu && a.key_id[3] == 0x29u);
    n = arm_body(b, S, 1u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_ACCEPT);
    FW_CHECK_EQ_INT(a.rx_counter, 1u);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_REPLAY);
    n = arm_body(b, S, 5u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_ACCEPT);
    n = arm_body(b, S, 4u, kKey); /* older, never seen: still a replay window violation */
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_REPLAY);
    n = arm_body(b, S, 6u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_ACCEPT);
    FW_CHECK_EQ_INT(a.rx_counter, 6u);
}

static void test_session_and_keys(void)
{
    st3m_auth_t a;
    uint8_t b[32], other[32];
    size_t n;
    memcpy(other, kKey, 32u);
    other[31] ^= 1u;
    st3m_auth_init(&a, S);
    /* No key: v1 accepted, authenticated refused as unverifiable. */
    n = arm_body(b, S, 1u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, 6u, false), ST3M_AUTH_ACCEPT);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_NO_KEY);
    st3m_auth_set_key(&a, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, 6u, false), ST3M_AUTH_REJECT_UNAUTHENTICATED);
    n = arm_body(b, S + 1u, 1u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_SESSION);
    n = arm_body(b, S, 1u, other);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_BAD_TAG);
    FW_CHECK_EQ_INT(a.rx_counter, 0u); /* rejections change nothing */
    st3m_auth_clear_key(&a);
    FW_CHECK(!a.key_set && a.key_id[0] == 0u);
    n = arm_body(b, S, 1u, kKey);
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_NO_KEY);
    st3m_auth_init(&a, 0u);
    FW_CHECK_EQ_INT(a.session, 1u);
}

/* Any single bit flipped in the signed bytes or the tag fails (session and
 * counter flips included: they are signed). */
static void test_every_bit_flip(void)
{
    st3m_auth_t a;
    uint8_t b[32];
    size_t n, bit;
    st3m_auth_init(&a, S);
    st3m_auth_set_key(&a, kKey);
    n = arm_body(b, S, 9u, kKey);
    for (bit = 0; bit < 8u * n; ++bit) {
        b[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_REJECT_BAD_TAG);
        b[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
    }
    FW_CHECK_EQ_INT(st3m_auth_check(&a, b, n, true), ST3M_AUTH_ACCEPT);
}

static void test_tx_counter(void)
{
    st3m_auth_t a;
    uint8_t b[32], tag[8];
    st3m_auth_init(&a, S);
    st3m_auth_set_key(&a, kKey);
    FW_CHECK_EQ_INT(st3m_auth_next_tx(&a), 1u);
    FW_CHECK_EQ_INT(st3m_auth_next_tx(&a), 2u);
    a.tx_counter = 0xFFFFFFFEu;
    FW_CHECK(st3m_auth_next_tx(&a) == 0xFFFFFFFFu);
    FW_CHECK(st3m_auth_next_tx(&a) == 0xFFFFFFFFu);
    (void)arm_body(b, S, 3u, kKey);
    st3m_auth_tag(&a, b, 14u, tag);
    FW_CHECK(memcmp(tag, b + 14, 8u) == 0);
}

int main(void)
{
    test_accept_and_replay();
    test_session_and_keys();
    test_every_bit_flip();
    test_tx_counter();
    return fw_test_finish("test_auth");
}
