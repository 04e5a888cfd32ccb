/*
 * st3m_cobs.c - COBS encoder and decoder (see st3m_cobs.h).
 */
#include "st3m_cobs.h"

size_t st3m_cobs_encode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_size)
{
    size_t i;
    size_t code_pos = 0; /* where the current group's code byte goes */
    size_t out = 1;      /* next free position */
    uint8_t code = 1;    /* 1 + data bytes in the current group */

    if (dst_size == 0u) {
        return 0u;
    }
    for (i = 0; i < len; i++) {
        if (src[i] == 0u) {
            dst[code_pos] = code;
            if (out >= dst_size) {
                return 0u;
            }
            code_pos = out++;
            code = 1u;
            continue;
        }
        if (out >= dst_size) {
            return 0u;
        }
        dst[out++] = src[i];
        code++;
        if (code == 0xFFu) {
            dst[code_pos] = code;
            if (i + 1u == len) {
                return out; /* canonical: no empty group after a full one at the end */
            }
            if (out >= dst_size) {
                return 0u;
            }
            code_pos = out++;
            code = 1u;
        }
    }
    dst[code_pos] = code;
    return out;
}

bool st3m_cobs_decode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_size,
                      size_t *out_len)
{
    size_t i = 0;
    size_t out = 0;

    while (i < len) {
        const size_t code = src[i];
        const size_t end = i + code;
        size_t k;

        if (code == 0u || end > len) {
            return false;
        }
        for (k = i + 1u; k < end; k++) {
            if (src[k] == 0u || out >= dst_size) {
                return false;
            }
            dst[out++] = src[k];
        }
        if (code != 0xFFu && end < len) {
            if (out >= dst_size) {
                return false;
            }
            dst[out++] = 0u;
        }
        i = end;
    }
    *out_len = out;
    return true;
}
