/* st3m_auth: the rules of authenticated frames (protocol/SPEC.md, section
 * "Authenticated frames"), independent of the message layouts.
 *
 * An authenticated body ends, before its CRC, in a 16-byte trailer:
 * session u32 LE | counter u32 LE | tag (8 bytes) = the first 8 bytes of
 * HMAC-SHA256(key, every body byte before the tag).
 *
 * st3m_auth_t is one end's state: the key (absorbed into the HMAC state; the
 * raw key is not kept), its id, the session, the last counter this end sent
 * and the last counter it accepted. The device calls st3m_auth_init with the
 * session it drew at boot (the Teensy's TRNG, the host's random source, or a
 * seed in tests): the core never draws randomness itself.
 */
#ifndef ST3M_AUTH_H
#define ST3M_AUTH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "st3m_hmac.h"

#ifdef __cplusplus
extern "C" {
#endif

#define ST3M_AUTH_KEY_SIZE 32u
#define ST3M_AUTH_KEY_ID_SIZE 4u
#define ST3M_AUTH_TAG_SIZE 8u
#define ST3M_AUTH_TRAILER_SIZE 16u /* session, counter, tag */

/* Why a frame was accepted or not (one counter per reason in st3m_fw). */
typedef enum {
    ST3M_AUTH_ACCEPT = 0,
    ST3M_AUTH_REJECT_UNAUTHENTICATED = 1, /* a key is set and the frame carries no tag */
    ST3M_AUTH_REJECT_NO_KEY = 2,          /* the frame carries a tag and no key is set */
    ST3M_AUTH_REJECT_BAD_TAG = 3,         /* the tag does not verify */
    ST3M_AUTH_REJECT_SESSION = 4,         /* verifies, but another session */
    ST3M_AUTH_REJECT_REPLAY = 5           /* verifies, this session, counter not above the last accepted */
} st3m_auth_verdict_t;

typedef struct {
    st3m_hmac_key_t key;                 /* valid when key_set */
    uint8_t key_id[ST3M_AUTH_KEY_ID_SIZE]; /* SHA-256(key)[0..3]; zeros without a key */
    uint8_t key_set;                     /* 1: a key is set */
    uint8_t reserved[3];
    uint32_t session;                    /* S: this boot's session (device) */
    uint32_t tx_counter;                 /* last counter this end sent (0: none yet) */
    uint32_t rx_counter;                 /* last counter this end accepted (0: none yet) */
} st3m_auth_t;

/* No key; session S (0 is not a session: it becomes 1); counters 0. */
void st3m_auth_init(st3m_auth_t *a, uint32_t session);

/* Set the 32-byte key (computes its id); the receive counter restarts (the
 * session does not). */
void st3m_auth_set_key(st3m_auth_t *a, const uint8_t key[ST3M_AUTH_KEY_SIZE]);

/* Forget the key (its HMAC state is overwritten). */
void st3m_auth_clear_key(st3m_auth_t *a);

/* The next counter to send: 1, 2, ...; stays at 0xFFFFFFFF once reached
 * (490 days of 100 Hz frames; a receiver then refuses them as replays). */
uint32_t st3m_auth_next_tx(st3m_auth_t *a);

/* tag = first 8 bytes of HMAC-SHA256(key, signed_bytes[0..n)). Requires a key. */
void st3m_auth_tag(const st3m_auth_t *a, const uint8_t *signed_bytes, size_t n,
                   uint8_t tag[ST3M_AUTH_TAG_SIZE]);

/*
 * Judge a received frame as the device does for COMMAND and ARM. body is the
 * frame body without its CRC, len its length; authenticated says whether the
 * AUTH flag is set (then len >= 16 and the trailer is the last 16 bytes).
 * Without a key: an unauthenticated frame is accepted (v1), an authenticated
 * one is REJECT_NO_KEY. With a key: ACCEPT only if the tag verifies (compared
 * in constant time), session == a->session and counter > a->rx_counter; then
 * rx_counter = counter. Nothing else changes the state.
 */
st3m_auth_verdict_t st3m_auth_check(st3m_auth_t *a, const uint8_t *body, size_t len, bool authenticated);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_AUTH_H */
