/* fw_link.h - host-test helpers: COMMAND and ARM frames to a device, encoded with
 * the core's own encoder and fed through st3m_fw_rx (the radio port) at time now. */
#ifndef FW_LINK_H
#define FW_LINK_H

#include <string.h>

#include "st3m_fw.h"

static inline void fw_link_send(st3m_fw_t *fw, const st3m_msg_t *m, uint32_t now)
{
    uint8_t frame[ST3M_PROTO_MAX_FRAME];
    size_t n = st3m_encode(m, frame, sizeof frame);
    st3m_fw_rx(fw, frame, n, now);
}

/* A COMMAND with all three throttles at t (tilts 0), sequence number (*seq)++. */
static inline void fw_link_command(st3m_fw_t *fw, uint16_t *seq, float t, uint32_t now)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_COMMAND;
    m.seq = (*seq)++;
    m.u.command.throttle[0] = m.u.command.throttle[1] = m.u.command.throttle[2] = t;
    fw_link_send(fw, &m, now);
}

/* An ARM with value a, sequence number (*seq)++. */
static inline void fw_link_arm(st3m_fw_t *fw, uint16_t *seq, uint8_t a, uint32_t now)
{
    st3m_msg_t m;
    memset(&m, 0, sizeof m);
    m.type = ST3M_MSG_ARM;
    m.seq = (*seq)++;
    m.u.arm.arm = a;
    fw_link_send(fw, &m, now);
}

#endif
