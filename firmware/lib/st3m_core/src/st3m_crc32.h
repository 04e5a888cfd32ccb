/*
 * st3m_crc32.h - CRC-32 (IEEE 802.3) of the st3m wire format.
 *
 * Polynomial 0x04C11DB7 reflected (0xEDB88320), init 0xFFFFFFFF, reflected
 * input and output, final xor 0xFFFFFFFF: the value of Python's zlib.crc32.
 * Check value: st3m_crc32("123456789", 9) == 0xCBF43926.
 */
#ifndef ST3M_CRC32_H
#define ST3M_CRC32_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* CRC-32 of len bytes at data (data may be NULL when len is 0). */
uint32_t st3m_crc32(const uint8_t *data, size_t len);

/*
 * Incremental form: crc = st3m_crc32_update(0, a, na);
 * crc = st3m_crc32_update(crc, b, nb) gives st3m_crc32 of a followed by b.
 */
uint32_t st3m_crc32_update(uint32_t crc, const uint8_t *data, size_t len);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_CRC32_H */
