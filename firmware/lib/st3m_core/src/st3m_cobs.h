/*
 * st3m_cobs.h - Consistent Overhead Byte Stuffing for the st3m wire format.
 *
 * COBS rewrites a byte string so that it contains no 0x00; one 0x00 then ends
 * each frame on the wire. The encoding of n bytes takes at most
 * ST3M_COBS_MAX_ENCODED(n) bytes, exactly n + 1 when n < 254 (every st3m
 * body). Canonical form: a final group of 254 data bytes is not followed by a
 * 0x01 code (the same as st3m.protocol.cobs.encode in Python).
 */
#ifndef ST3M_COBS_H
#define ST3M_COBS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_COBS_MAX_ENCODED(n) ((n) + 1u + (n) / 254u)

/*
 * Encode len bytes from src into dst (dst_size bytes), no delimiter.
 * Returns the encoded length, or 0 if dst is too small. src and dst must not
 * overlap.
 */
size_t st3m_cobs_encode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_size);

/*
 * Decode one frame (without its delimiter) of len bytes from src into dst.
 * Returns false (and leaves *out_len unchanged) if src contains a 0x00, a
 * code byte points past the end of src, or dst_size is too small. dst may
 * equal src (in-place decoding: the output never overtakes the input).
 */
bool st3m_cobs_decode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_size,
                      size_t *out_len);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_COBS_H */
