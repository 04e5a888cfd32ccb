/*
 * st3m_hmac.h - HMAC-SHA256 (RFC 2104, FIPS 198-1) over st3m_sha256, and a
 * constant-time tag comparison.
 *
 * The key is absorbed once into st3m_hmac_key_t (the SHA-256 chaining values
 * after the key^ipad and key^opad blocks), so each message then costs
 * ceil((len + 9) / 64) inner compressions plus one outer compression: two for
 * every authenticated frame of the wire format (bodies up to 55 bytes before
 * the tag). The key state holds key-derived secrets: clear it with
 * st3m_hmac_key_clear when the key is removed.
 */
#ifndef ST3M_HMAC_H
#define ST3M_HMAC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "st3m_sha256.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_HMAC_SHA256_BYTES 32u

typedef struct {
    uint32_t inner[8]; /* SHA-256 state after compressing key ^ ipad */
    uint32_t outer[8]; /* SHA-256 state after compressing key ^ opad */
} st3m_hmac_key_t;

/* Absorb a key of any length (longer than 64 bytes: hashed first, as RFC 2104). */
void st3m_hmac_key_init(st3m_hmac_key_t *k, const uint8_t *key, size_t key_len);

/* Overwrite the key state with zeros (volatile stores, not optimised away). */
void st3m_hmac_key_clear(st3m_hmac_key_t *k);

/* HMAC-SHA256(key, msg) into out (32 bytes). */
void st3m_hmac_sha256(const st3m_hmac_key_t *k, const uint8_t *msg, size_t len,
                      uint8_t out[ST3M_HMAC_SHA256_BYTES]);

/* One-shot form with the raw key. */
void st3m_hmac_sha256_raw(const uint8_t *key, size_t key_len, const uint8_t *msg, size_t len,
                          uint8_t out[ST3M_HMAC_SHA256_BYTES]);

/* true when the n bytes at a and b are equal; the time taken depends on n only. */
bool st3m_ct_equal(const uint8_t *a, const uint8_t *b, size_t n);

/* true when tag (tag_len bytes, 1..32) equals the first tag_len bytes of
 * HMAC-SHA256(key, msg), compared in constant time. */
bool st3m_hmac_verify(const st3m_hmac_key_t *k, const uint8_t *msg, size_t len, const uint8_t *tag,
                      size_t tag_len);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_HMAC_H */
