/* st3m_keystore.c - the stored key image (see st3m_keystore.h). */
#include "st3m_keystore.h"

#include <string.h>

#include "st3m_crc32.h"

static uint32_t st3m_ks_get_u32_(const uint8_t *b);
static void st3m_ks_put_u32_(uint8_t *b, uint32_t v);

static uint32_t st3m_ks_get_u32_(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static void st3m_ks_put_u32_(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
    b[2] = (uint8_t)(v >> 16);
    b[3] = (uint8_t)(v >> 24);
}

void st3m_keystore_pack(const uint8_t *key, uint8_t image[ST3M_KEYSTORE_IMAGE_SIZE])
{
    memset(image, 0, ST3M_KEYSTORE_IMAGE_SIZE);
    st3m_ks_put_u32_(image, ST3M_KEYSTORE_MAGIC);
    image[4] = (uint8_t)ST3M_KEYSTORE_VERSION;
    image[5] = 0u;
    image[6] = key != NULL ? 1u : 0u;
    if (key != NULL) {
        memcpy(image + 8, key, ST3M_KEY_SIZE);
    }
    st3m_ks_put_u32_(image + 40, st3m_crc32(image, 40u));
}

st3m_keystore_status_t st3m_keystore_unpack(const uint8_t *image, size_t len, uint8_t key_out[ST3M_KEY_SIZE])
{
    memset(key_out, 0, ST3M_KEY_SIZE);
    if (image == NULL || len < ST3M_KEYSTORE_IMAGE_SIZE || st3m_ks_get_u32_(image) != ST3M_KEYSTORE_MAGIC) {
        return ST3M_KEYSTORE_BLANK;
    }
    if (((uint32_t)image[4] | ((uint32_t)image[5] << 8)) != ST3M_KEYSTORE_VERSION) {
        return ST3M_KEYSTORE_VERSION_MISMATCH;
    }
    if (st3m_crc32(image, 40u) != st3m_ks_get_u32_(image + 40) || image[6] > 1u || image[7] != 0u) {
        return ST3M_KEYSTORE_CORRUPT;
    }
    if (image[6] == 0u) {
        return ST3M_KEYSTORE_CLEARED;
    }
    memcpy(key_out, image + 8, ST3M_KEY_SIZE);
    return ST3M_KEYSTORE_KEY;
}
