/*
 * st3m_hmac.c - HMAC-SHA256 with a precomputed key state (see st3m_hmac.h).
 */
#include "st3m_hmac.h"

#include <string.h>

static void st3m_hmac_pad_state(uint32_t h[8], const uint8_t key_block[ST3M_SHA256_BLOCK_BYTES], uint8_t pad);

/* h = SHA-256 chaining value after compressing (key_block ^ pad). */
static void st3m_hmac_pad_state(uint32_t h[8], const uint8_t key_block[ST3M_SHA256_BLOCK_BYTES], uint8_t pad)
{
    uint8_t blk[ST3M_SHA256_BLOCK_BYTES];
    st3m_sha256_t s;
    unsigned i;
    for (i = 0; i < ST3M_SHA256_BLOCK_BYTES; ++i) {
        blk[i] = (uint8_t)(key_block[i] ^ pad);
    }
    st3m_sha256_init(&s);
    st3m_sha256_compress(s.h, blk);
    memcpy(h, s.h, sizeof s.h);
    {
        volatile uint8_t *v = blk;
        for (i = 0; i < ST3M_SHA256_BLOCK_BYTES; ++i) {
            v[i] = 0u;
        }
    }
}

void st3m_hmac_key_init(st3m_hmac_key_t *k, const uint8_t *key, size_t key_len)
{
    uint8_t kb[ST3M_SHA256_BLOCK_BYTES];
    unsigned i;
    memset(kb, 0, sizeof kb);
    if (key_len > ST3M_SHA256_BLOCK_BYTES) {
        st3m_sha256(key, key_len, kb);
    } else if (key_len > 0u) {
        memcpy(kb, key, key_len);
    }
    st3m_hmac_pad_state(k->inner, kb, 0x36u);
    st3m_hmac_pad_state(k->outer, kb, 0x5cu);
    {
        volatile uint8_t *v = kb;
        for (i = 0; i < ST3M_SHA256_BLOCK_BYTES; ++i) {
            v[i] = 0u;
        }
    }
}

void st3m_hmac_key_clear(st3m_hmac_key_t *k)
{
    volatile uint32_t *v = k->inner;
    unsigned i;
    for (i = 0; i < 8u; ++i) {
        v[i] = 0u;
    }
    v = k->outer;
    for (i = 0; i < 8u; ++i) {
        v[i] = 0u;
    }
}

void st3m_hmac_sha256(const st3m_hmac_key_t *k, const uint8_t *msg, size_t len,
                      uint8_t out[ST3M_HMAC_SHA256_BYTES])
{
    uint8_t inner_digest[ST3M_SHA256_DIGEST_BYTES];
    st3m_sha256_t s;
    /* Inner: resume after the key^ipad block. */
    st3m_sha256_init(&s);
    memcpy(s.h, k->inner, sizeof s.h);
    s.total_bytes = ST3M_SHA256_BLOCK_BYTES;
    st3m_sha256_update(&s, msg, len);
    st3m_sha256_final(&s, inner_digest);
    /* Outer: resume after the key^opad block. */
    st3m_sha256_init(&s);
    memcpy(s.h, k->outer, sizeof s.h);
    s.total_bytes = ST3M_SHA256_BLOCK_BYTES;
    st3m_sha256_update(&s, inner_digest, sizeof inner_digest);
    st3m_sha256_final(&s, out);
}

void st3m_hmac_sha256_raw(const uint8_t *key, size_t key_len, const uint8_t *msg, size_t len,
                          uint8_t out[ST3M_HMAC_SHA256_BYTES])
{
    st3m_hmac_key_t k;
    st3m_hmac_key_init(&k, key, key_len);
    st3m_hmac_sha256(&k, msg, len, out);
    st3m_hmac_key_clear(&k);
}

bool st3m_ct_equal(const uint8_t *a, const uint8_t *b, size_t n)
{
    /* Accumulate every difference; no early exit, no data-dependent branch. */
    volatile uint8_t diff = 0u;
    size_t i;
    for (i = 0; i < n; ++i) {
        diff = (uint8_t)(diff | (uint8_t)(a[i] ^ b[i]));
    }
    return diff == 0u;
}

bool st3m_hmac_verify(const st3m_hmac_key_t *k, const uint8_t *msg, size_t len, const uint8_t *tag,
                      size_t tag_len)
{
    uint8_t mac[ST3M_HMAC_SHA256_BYTES];
    if (tag_len == 0u || tag_len > ST3M_HMAC_SHA256_BYTES) {
        return false;
    }
    st3m_hmac_sha256(k, msg, len, mac);
    return st3m_ct_equal(mac, tag, tag_len);
}
