/* test_sha256_hmac.c: SHA-256 against the FIPS 180-4 examples (abc, the
 * 448-bit message, one million 'a') and HMAC-SHA256 against every test case
 * of RFC 4231 (case 5 truncated to 128 bits as the RFC does), plus streaming
 * splits, the precomputed key state and the constant-time comparison. */
#include <string.h>

#include "fw_test.h"
#include "st3m_hmac.h"
#include "st3m_sha256.h"

static int hexval(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

/* true when the n bytes at got equal the 2n lowercase hex digits in hex. */
static bool eq_hex(const uint8_t *got, const char *hex, size_t n)
{
    size_t i;
    if (strlen(hex) != 2u * n) {
        return false;
    }
    for (i = 0; i < n; ++i) {
        const int hi = hexval(hex[2u * i]), lo = hexval(hex[2u * i + 1u]);
        if (hi < 0 || lo < 0 || got[i] != (uint8_t)(hi * 16 + lo)) {
            return false;
        }
    }
    return true;
}

static void test_sha256_fips(void)
{
    uint8_t d[32];
    const char *m448 = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
    st3m_sha256_t s;
    uint8_t chunk[1000];
    int i;

    st3m_sha256((const uint8_t *)"abc", 3u, d);
    FW_CHECK(eq_hex(d, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad", 32u));

    st3m_sha256((const uint8_t *)m448, strlen(m448), d);
    FW_CHECK(eq_hex(d, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1", 32u));

    st3m_sha256(NULL, 0u, d);
    FW_CHECK(eq_hex(d, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855", 32u));

    memset(chunk, 'a', sizeof chunk);
    st3m_sha256_init(&s);
    for (i = 0; i < 1000; ++i) {
        st3m_sha256_update(&s, chunk, sizeof chunk);
    }
    st3m_sha256_final(&s, d);
    FW_CHECK(eq_hex(d, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0", 32u));

    /* A wrong expectation must fail (the checker can fail). */
    st3m_sha256((const uint8_t *)"abd", 3u, d);
    FW_CHECK(!eq_hex(d, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad", 32u));
}

/* Every split of the 448-bit message into two updates gives the same digest,
 * and so do byte-by-byte updates (padding across the 55/56/64 boundaries). */
static void test_sha256_splits(void)
{
    const char *m = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
    const size_t n = strlen(m);
    uint8_t ref[32], d[32];
    size_t cut, i;
    st3m_sha256((const uint8_t *)m, n, ref);
    for (cut = 0; cut <= n; ++cut) {
        st3m_sha256_t s;
        st3m_sha256_init(&s);
        st3m_sha256_update(&s, (const uint8_t *)m, cut);
        st3m_sha256_update(&s, (const uint8_t *)m + cut, n - cut);
        st3m_sha256_final(&s, d);
        FW_CHECK(memcmp(d, ref, 32u) == 0);
    }
    {
        st3m_sha256_t s;
        st3m_sha256_init(&s);
        for (i = 0; i < n; ++i) {
            st3m_sha256_update(&s, (const uint8_t *)m + i, 1u);
        }
        st3m_sha256_final(&s, d);
        FW_CHECK(memcmp(d, ref, 32u) == 0);
    }
}

typedef struct {
    uint8_t key[131];
    size_t key_len;
    const char *data;
    size_t data_len;
    const char *mac_hex; /* full or, for case 5, the 128-bit truncation */
} rfc4231_case_t;

static void test_hmac_rfc4231(void)
{
    static rfc4231_case_t c[7];
    uint8_t dd[50], cd[50], mac[32];
    size_t i;
    const char *c6 = "Test Using Larger Than Block-Size Key - Hash Key First";
    const char *c7 =
        "This is a test using a larger than block-size key and a larger than block-size data. The key "
        "needs to be hashed before being used by the HMAC algorithm.";
    memset(dd, 0xdd, sizeof dd);
    memset(cd, 0xcd, sizeof cd);
    memset(c, 0, sizeof c);

    memset(c[0].key, 0x0b, 20u);
    c[0].key_len = 20u;
    c[0].data = "Hi There";
    c[0].data_len = 8u;
    c[0].mac_hex = "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7";

    memcpy(c[1].key, "Jefe", 4u);
    c[1].key_len = 4u;
    c[1].data = "what do ya want for nothing?";
    c[1].data_len = 28u;
    c[1].mac_hex = "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843";

    memset(c[2].key, 0xaa, 20u);
    c[2].key_len = 20u;
    c[2].data = (const char *)dd;
    c[2].data_len = 50u;
    c[2].mac_hex = "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe";

    for (i = 0; i < 25u; ++i) {
        c[3].key[i] = (uint8_t)(i + 1u);
    }
    c[3].key_len = 25u;
    c[3].data = (const char *)cd;
    c[3].data_len = 50u;
    c[3].mac_hex = "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b";

    memset(c[4].key, 0x0c, 20u);
    c[4].key_len = 20u;
    c[4].data = "Test With Truncation";
    c[4].data_len = 20u;
    c[4].mac_hex = "a3b6167473100ee06e0c796c2955552b"; /* RFC 4231 4.6: first 128 bits only */

    memset(c[5].key, 0xaa, 131u);
    c[5].key_len = 131u;
    c[5].data = c6;
    c[5].data_len = strlen(c6);
    c[5].mac_hex = "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54";

    memset(c[6].key, 0xaa, 131u);
    c[6].key_len = 131u;
    c[6].data = c7;
    c[6].data_len = strlen(c7);
    c[6].mac_hex = "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2";

    for (i = 0; i < 7u; ++i) {
        const size_t n = strlen(c[i].mac_hex) / 2u;
        st3m_hmac_key_t k;
        uint8_t tag[32];
        st3m_hmac_sha256_raw(c[i].key, c[i].key_len, (const uint8_t *)c[i].data, c[i].data_len, mac);
        FW_CHECK(eq_hex(mac, c[i].mac_hex, n));
        /* The precomputed key state gives the same answer, and verifies the
         * (possibly truncated) tag; one flipped bit anywhere fails. */
        st3m_hmac_key_init(&k, c[i].key, c[i].key_len);
        memcpy(tag, mac, n);
        FW_CHECK(st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len, tag, n));
        FW_CHECK(st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len, tag, 8u));
        {
            size_t bit;
            for (bit = 0; bit < 8u * n; ++bit) {
                tag[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
                FW_CHECK(!st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len, tag, n));
                tag[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
            }
        }
        FW_CHECK(!st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len - 1u, tag, n));
        FW_CHECK(!st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len, tag, 0u));
        FW_CHECK(!st3m_hmac_verify(&k, (const uint8_t *)c[i].data, c[i].data_len, tag, 33u));
        st3m_hmac_key_clear(&k);
        FW_CHECK(k.inner[0] == 0u && k.outer[7] == 0u);
    }
}

static void test_ct_equal(void)
{
    uint8_t a[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    uint8_t b[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    int i;
    FW_CHECK(st3m_ct_equal(a, b, 8u));
    FW_CHECK(st3m_ct_equal(a, b, 0u));
    for (i = 0; i < 8; ++i) {
        b[i] ^= 0x80u;
        FW_CHECK(!st3m_ct_equal(a, b, 8u));
        b[i] ^= 0x80u;
    }
}

int main(void)
{
    test_sha256_fips();
    test_sha256_splits();
    test_hmac_rfc4231();
    test_ct_equal();
    return fw_test_finish("test_sha256_hmac");
}
