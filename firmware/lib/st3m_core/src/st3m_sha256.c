/*
 * st3m_sha256.c - SHA-256 per FIPS 180-4 sections 4.1.2, 4.2.2, 5.1.1, 6.2.
 */
#include "st3m_sha256.h"

#include <string.h>

static uint32_t st3m_sha256_rotr(uint32_t x, unsigned n);
static uint32_t st3m_sha256_load_be(const uint8_t *p);
static void st3m_sha256_store_be(uint8_t *p, uint32_t v);

/* FIPS 180-4 4.2.2: the first 32 bits of the fractional parts of the cube
 * roots of the first 64 primes. */
static const uint32_t st3m_sha256_k[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
    0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
    0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
    0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
    0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u,
};

static uint32_t st3m_sha256_rotr(uint32_t x, unsigned n)
{
    return (x >> n) | (x << (32u - n));
}

static uint32_t st3m_sha256_load_be(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | (uint32_t)p[3];
}

static void st3m_sha256_store_be(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

/* One round with the working variables named in place (no shuffling): the
 * caller rotates the names, eight rounds per loop iteration. */
#define ST3M_SHA256_ROUND(a, b, c, d, e, f, g, h, i)                                                 \
    do {                                                                                             \
        const uint32_t t1_ = (h) + (st3m_sha256_rotr((e), 6) ^ st3m_sha256_rotr((e), 11) ^           \
                                    st3m_sha256_rotr((e), 25)) +                                     \
                             (((e) & (f)) ^ (~(e) & (g))) + st3m_sha256_k[(i)] + w[(i)];             \
        const uint32_t t2_ = (st3m_sha256_rotr((a), 2) ^ st3m_sha256_rotr((a), 13) ^                 \
                              st3m_sha256_rotr((a), 22)) +                                           \
                             (((a) & (b)) ^ ((a) & (c)) ^ ((b) & (c)));                              \
        (d) += t1_;                                                                                  \
        (h) = t1_ + t2_;                                                                             \
    } while (0)

void st3m_sha256_compress(uint32_t h[8], const uint8_t block[ST3M_SHA256_BLOCK_BYTES])
{
    uint32_t w[64];
    uint32_t a, b, c, d, e, f, g, hh;
    unsigned t;
    for (t = 0; t < 16u; ++t) {
        w[t] = st3m_sha256_load_be(block + 4u * t);
    }
    for (t = 16; t < 64u; ++t) {
        const uint32_t s0 = st3m_sha256_rotr(w[t - 15u], 7) ^ st3m_sha256_rotr(w[t - 15u], 18) ^ (w[t - 15u] >> 3);
        const uint32_t s1 = st3m_sha256_rotr(w[t - 2u], 17) ^ st3m_sha256_rotr(w[t - 2u], 19) ^ (w[t - 2u] >> 10);
        w[t] = w[t - 16u] + s0 + w[t - 7u] + s1;
    }
    a = h[0];
    b = h[1];
    c = h[2];
    d = h[3];
    e = h[4];
    f = h[5];
    g = h[6];
    hh = h[7];
    for (t = 0; t < 64u; t += 8u) {
        ST3M_SHA256_ROUND(a, b, c, d, e, f, g, hh, t);
        ST3M_SHA256_ROUND(hh, a, b, c, d, e, f, g, t + 1u);
        ST3M_SHA256_ROUND(g, hh, a, b, c, d, e, f, t + 2u);
        ST3M_SHA256_ROUND(f, g, hh, a, b, c, d, e, t + 3u);
        ST3M_SHA256_ROUND(e, f, g, hh, a, b, c, d, t + 4u);
        ST3M_SHA256_ROUND(d, e, f, g, hh, a, b, c, t + 5u);
        ST3M_SHA256_ROUND(c, d, e, f, g, hh, a, b, t + 6u);
        ST3M_SHA256_ROUND(b, c, d, e, f, g, hh, a, t + 7u);
    }
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += hh;
}

void st3m_sha256_init(st3m_sha256_t *s)
{
    /* FIPS 180-4 5.3.3: fractional parts of the square roots of the first 8 primes. */
    s->h[0] = 0x6a09e667u;
    s->h[1] = 0xbb67ae85u;
    s->h[2] = 0x3c6ef372u;
    s->h[3] = 0xa54ff53au;
    s->h[4] = 0x510e527fu;
    s->h[5] = 0x9b05688cu;
    s->h[6] = 0x1f83d9abu;
    s->h[7] = 0x5be0cd19u;
    s->total_bytes = 0u;
    s->block_len = 0u;
}

void st3m_sha256_update(st3m_sha256_t *s, const uint8_t *data, size_t len)
{
    s->total_bytes += (uint64_t)len;
    while (len > 0u) {
        if (s->block_len == 0u && len >= ST3M_SHA256_BLOCK_BYTES) {
            st3m_sha256_compress(s->h, data);
            data += ST3M_SHA256_BLOCK_BYTES;
            len -= ST3M_SHA256_BLOCK_BYTES;
        } else {
            size_t take = ST3M_SHA256_BLOCK_BYTES - s->block_len;
            if (take > len) {
                take = len;
            }
            memcpy(s->block + s->block_len, data, take);
            s->block_len += take;
            data += take;
            len -= take;
            if (s->block_len == ST3M_SHA256_BLOCK_BYTES) {
                st3m_sha256_compress(s->h, s->block);
                s->block_len = 0u;
            }
        }
    }
}

void st3m_sha256_final(st3m_sha256_t *s, uint8_t out[ST3M_SHA256_DIGEST_BYTES])
{
    const uint64_t bits = s->total_bytes * 8u;
    unsigned i;
    s->block[s->block_len++] = 0x80u;
    if (s->block_len > ST3M_SHA256_BLOCK_BYTES - 8u) {
        memset(s->block + s->block_len, 0, ST3M_SHA256_BLOCK_BYTES - s->block_len);
        st3m_sha256_compress(s->h, s->block);
        s->block_len = 0u;
    }
    memset(s->block + s->block_len, 0, ST3M_SHA256_BLOCK_BYTES - 8u - s->block_len);
    for (i = 0; i < 8u; ++i) {
        s->block[ST3M_SHA256_BLOCK_BYTES - 1u - i] = (uint8_t)(bits >> (8u * i));
    }
    st3m_sha256_compress(s->h, s->block);
    for (i = 0; i < 8u; ++i) {
        st3m_sha256_store_be(out + 4u * i, s->h[i]);
    }
}

void st3m_sha256(const uint8_t *data, size_t len, uint8_t out[ST3M_SHA256_DIGEST_BYTES])
{
    st3m_sha256_t s;
    st3m_sha256_init(&s);
    st3m_sha256_update(&s, data, len);
    st3m_sha256_final(&s, out);
}
