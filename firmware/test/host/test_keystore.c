/* test_keystore.c: the stored key image: round trip, cleared, blank (erased
 * 0xFF and zeros), other version, and every single-bit flip refused. */
#include <string.h>

#include "fw_test.h"
#include "st3m_keystore.h"

static void test_round_trip_and_cleared(void)
{
    uint8_t key[ST3M_KEY_SIZE], out[ST3M_KEY_SIZE], img[ST3M_KEYSTORE_IMAGE_SIZE];
    unsigned i;
    for (i = 0; i < ST3M_KEY_SIZE; ++i) {
        key[i] = (uint8_t)i;
    }
    st3m_keystore_pack(key, img);
    FW_CHECK(img[0] == 'S' && img[1] == '3' && img[2] == 'M' && img[3] == 'K');
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_KEY);
    FW_CHECK(memcmp(key, out, sizeof key) == 0);
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img - 1u, out), ST3M_KEYSTORE_BLANK);

    st3m_keystore_pack(NULL, img);
    memset(out, 0xAA, sizeof out);
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_CLEARED);
    FW_CHECK(out[0] == 0u && out[31] == 0u);
}

static void test_blank_version_corrupt(void)
{
    uint8_t key[ST3M_KEY_SIZE], out[ST3M_KEY_SIZE], img[ST3M_KEYSTORE_IMAGE_SIZE];
    unsigned bit;
    memset(key, 0x5A, sizeof key);
    memset(img, 0xFF, sizeof img);
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_BLANK);
    memset(img, 0x00, sizeof img);
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_BLANK);
    st3m_keystore_pack(key, img);
    img[4] = 2u;
    FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_VERSION_MISMATCH);
    /* Every single flip past the magic and version is CORRUPT and yields no key. */
    for (bit = 6u * 8u; bit < 8u * ST3M_KEYSTORE_IMAGE_SIZE; ++bit) {
        st3m_keystore_pack(key, img);
        img[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        memset(out, 0xAA, sizeof out);
        FW_CHECK_EQ_INT(st3m_keystore_unpack(img, sizeof img, out), ST3M_KEYSTORE_CORRUPT);
        FW_CHECK(out[0] == 0u);
    }
}

int main(void)
{
    test_round_trip_and_cleared();
    test_blank_version_corrupt();
    return fw_test_finish("test_keystore");
}
