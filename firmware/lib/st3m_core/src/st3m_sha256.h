/*
 * st3m_sha256.h - SHA-256 (FIPS 180-4), written for the st3m core.
 *
 * Streaming form over caller-owned state: no heap, no globals, no
 * variable-length arrays. One compression per 64 bytes of input plus one or
 * two for the padding; the authenticated frames of the wire format (SPEC.md)
 * use it through st3m_hmac.h.
 */
#ifndef ST3M_SHA256_H
#define ST3M_SHA256_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_SHA256_BLOCK_BYTES 64u
#define ST3M_SHA256_DIGEST_BYTES 32u

typedef struct {
    uint32_t h[8];                           /* chaining value */
    uint64_t total_bytes;                    /* bytes absorbed so far */
    uint8_t block[ST3M_SHA256_BLOCK_BYTES];  /* partial block */
    size_t block_len;                        /* bytes held in block, 0..63 */
} st3m_sha256_t;

/* Start a new hash. */
void st3m_sha256_init(st3m_sha256_t *s);

/* Absorb len bytes at data (data may be NULL when len is 0). */
void st3m_sha256_update(st3m_sha256_t *s, const uint8_t *data, size_t len);

/* Pad, write the 32-byte digest to out and leave s in an unspecified state. */
void st3m_sha256_final(st3m_sha256_t *s, uint8_t out[ST3M_SHA256_DIGEST_BYTES]);

/* One-shot: digest of len bytes at data. */
void st3m_sha256(const uint8_t *data, size_t len, uint8_t out[ST3M_SHA256_DIGEST_BYTES]);

/* The compression function on one 64-byte block (exposed for st3m_hmac's
 * precomputed key state and for the cycle estimate in `st3m bench protocol`). */
void st3m_sha256_compress(uint32_t h[8], const uint8_t block[ST3M_SHA256_BLOCK_BYTES]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_SHA256_H */
