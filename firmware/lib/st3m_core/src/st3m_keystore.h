/* st3m_keystore: the link key as a stored image (EEPROM), with a CRC.
 *
 * Image, little-endian, ST3M_KEYSTORE_IMAGE_SIZE (44) bytes:
 *     0  u32  magic ST3M_KEYSTORE_MAGIC ("S3MK")
 *     4  u16  version ST3M_KEYSTORE_VERSION (1)
 *     6  u8   set: 1 = a key is stored, 0 = cleared
 *     7  u8   0
 *     8  32   key (zeros when cleared)
 *     40 u32  CRC-32 (st3m_crc32) of bytes 0..39
 *
 * A blank (erased EEPROM reads 0xFF), corrupt or other-version image loads
 * as "no key": the vehicle then speaks unauthenticated v1, which the ground
 * station with a key refuses to fly (it sees no verifying telemetry).
 */
#ifndef ST3M_KEYSTORE_H
#define ST3M_KEYSTORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_KEY_SIZE 32u
#define ST3M_KEYSTORE_MAGIC 0x4B4D3353u /* bytes 'S' '3' 'M' 'K' */
#define ST3M_KEYSTORE_VERSION 1u
#define ST3M_KEYSTORE_IMAGE_SIZE 44u

typedef enum {
    ST3M_KEYSTORE_KEY = 0,      /* a key was loaded */
    ST3M_KEYSTORE_CLEARED = 1,  /* a valid image that says "no key" */
    ST3M_KEYSTORE_BLANK = 2,    /* wrong magic (never written, or erased) */
    ST3M_KEYSTORE_VERSION_MISMATCH = 3,
    ST3M_KEYSTORE_CORRUPT = 4   /* CRC mismatch or bad set byte */
} st3m_keystore_status_t;

/* Write the image of key (NULL = cleared) into image[0..43]. */
void st3m_keystore_pack(const uint8_t *key, uint8_t image[ST3M_KEYSTORE_IMAGE_SIZE]);

/* Read an image of len bytes; on ST3M_KEYSTORE_KEY copies the key to key_out,
 * otherwise zeroes key_out. */
st3m_keystore_status_t st3m_keystore_unpack(const uint8_t *image, size_t len, uint8_t key_out[ST3M_KEY_SIZE]);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_KEYSTORE_H */
