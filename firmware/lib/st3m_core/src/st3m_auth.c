/* st3m_auth.c - authenticated-frame rules (see st3m_auth.h). */
#include "st3m_auth.h"

#include <string.h>

#include "st3m_sha256.h"

static uint32_t st3m_auth_get_u32_(const uint8_t *b);

static uint32_t st3m_auth_get_u32_(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

void st3m_auth_init(st3m_auth_t *a, uint32_t session)
{
    memset(a, 0, sizeof *a);
    a->session = session != 0u ? session : 1u;
}

void st3m_auth_set_key(st3m_auth_t *a, const uint8_t key[ST3M_AUTH_KEY_SIZE])
{
    uint8_t digest[ST3M_SHA256_DIGEST_BYTES];
    st3m_hmac_key_init(&a->key, key, ST3M_AUTH_KEY_SIZE);
    st3m_sha256(key, ST3M_AUTH_KEY_SIZE, digest);
    memcpy(a->key_id, digest, ST3M_AUTH_KEY_ID_SIZE);
    a->key_set = 1u;
    a->rx_counter = 0u;
}

void st3m_auth_clear_key(st3m_auth_t *a)
{
    st3m_hmac_key_clear(&a->key);
    memset(a->key_id, 0, sizeof a->key_id);
    a->key_set = 0u;
    a->rx_counter = 0u;
}

uint32_t st3m_auth_next_tx(st3m_auth_t *a)
{
    if (a->tx_counter != 0xFFFFFFFFu) {
        a->tx_counter++;
    }
    return a->tx_counter;
}

void st3m_auth_tag(const st3m_auth_t *a, const uint8_t *signed_bytes, size_t n,
                   uint8_t tag[ST3M_AUTH_TAG_SIZE])
{
    uint8_t mac[ST3M_HMAC_SHA256_BYTES];
    st3m_hmac_sha256(&a->key, signed_bytes, n, mac);
    memcpy(tag, mac, ST3M_AUTH_TAG_SIZE);
}

st3m_auth_verdict_t st3m_auth_check(st3m_auth_t *a, const uint8_t *body, size_t len, bool authenticated)
{
    const uint8_t *trailer;
    uint32_t session, counter;
    if (!a->key_set) {
        return authenticated ? ST3M_AUTH_REJECT_NO_KEY : ST3M_AUTH_ACCEPT;
    }
    if (!authenticated || len < ST3M_AUTH_TRAILER_SIZE) {
        return ST3M_AUTH_REJECT_UNAUTHENTICATED;
    }
    trailer = body + len - ST3M_AUTH_TRAILER_SIZE;
    if (!st3m_hmac_verify(&a->key, body, len - ST3M_AUTH_TAG_SIZE, trailer + 8, ST3M_AUTH_TAG_SIZE)) {
        return ST3M_AUTH_REJECT_BAD_TAG;
    }
    session = st3m_auth_get_u32_(trailer);
    counter = st3m_auth_get_u32_(trailer + 4);
    if (session != a->session) {
        return ST3M_AUTH_REJECT_SESSION;
    }
    if (counter <= a->rx_counter) {
        return ST3M_AUTH_REJECT_REPLAY;
    }
    a->rx_counter = counter;
    return ST3M_AUTH_ACCEPT;
}
