/* Refused ARMs on the wire: TELEMETRY flags bits 2..4 name why the last ARM was
 * refused, STATUS.rejected_commands counts refused ARM frames. Clock stepped by
 * hand, 1 ms ticks; the frames read back through the real parser. */
#include <string.h>

#include "fw_link.h"
#include "fw_test.h"
#include "st3m_fw.h"

#define MS 1000u

static st3m_fw_t fw;
static st3m_fw_outputs_t out;
static uint32_t now;
static uint16_t seq;

static void send_cmd(float t) { fw_link_command(&fw, &seq, t, now); }

static void send_arm(uint8_t a) { fw_link_arm(&fw, &seq, a, now); }

static st3m_parser_t rx;       /* the ground station's parser */
static st3m_telemetry_t last_tel;
static st3m_status_t last_status;

/* read what the device sent, as a ground station does every tick */
static void drain(void)
{
    uint8_t buf[256];
    st3m_msg_t m;
    size_t n, i;
    while ((n = st3m_fw_tx(&fw, buf, sizeof buf)) > 0u) {
        for (i = 0; i < n; ++i) {
            if (st3m_parser_feed(&rx, buf[i], &m) == ST3M_PARSE_MESSAGE) {
                if (m.type == ST3M_MSG_TELEMETRY) {
                    last_tel = m.u.telemetry;
                } else if (m.type == ST3M_MSG_STATUS) {
                    last_status = m.u.status;
                }
            }
        }
    }
}

static void run(uint32_t ms, int cmd, float thr, int imu)
{
    float f[3] = {0.0f, 0.0f, -ST3M_GRAVITY}, w[3] = {0.0f, 0.0f, 0.0f};
    uint32_t i;
    for (i = 0; i < ms; ++i) {
        now += MS;
        if (imu) {
            st3m_fw_imu_sample(&fw, f, w, now);
        }
        if (cmd && now % (10u * MS) == 0u) {
            send_cmd(thr);
        }
        st3m_fw_update(&fw, now, &out);
        drain();
    }
}

static uint8_t reason(void) { return (uint8_t)((out.flags & ST3M_TLM_ARM_REFUSAL_MASK) >> ST3M_TLM_ARM_REFUSAL_SHIFT); }

static void test_each_reason(void)
{
    now = 1000000u;
    seq = 0;
    FW_CHECK(st3m_fw_init(&fw, NULL, now));
    st3m_parser_init(&rx);
    run(50, 0, 0.0f, 1);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_NONE);
    /* no COMMAND yet */
    send_arm(1);
    run(20, 0, 0.0f, 1);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_LINK_STALE);
    /* throttles up */
    run(50, 1, 0.3f, 1);
    send_arm(1);
    run(20, 1, 0.3f, 1);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_THROTTLE_NOT_IDLE);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    /* IMU silent */
    run(50, 1, 0.0f, 0);
    send_arm(1);
    run(1, 1, 0.0f, 0);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_IMU_FAULT);
    FW_CHECK(out.flags & ST3M_TLM_FLAG_IMU_FAULT); /* the other flags are untouched */
    /* a bad value */
    run(50, 1, 0.0f, 1);
    send_arm(9);
    run(20, 1, 0.0f, 1);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_BAD_VALUE);
    /* accepted: cleared */
    send_arm(1);
    run(20, 1, 0.0f, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_ARMED);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_NONE);
    /* in failsafe: ARM does not recover */
    run(200, 0, 0.0f, 1);
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_FAILSAFE_HOLD);
    send_arm(1);
    run(10, 0, 0.0f, 1);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_IN_FAILSAFE);
    /* DISARM is always accepted: cleared */
    send_arm(0);
    run(1100, 0, 0.0f, 1); /* past a STATUS (1 Hz) */
    FW_CHECK_EQ_INT(out.state, ST3M_STATE_DISARMED);
    FW_CHECK_EQ_INT(reason(), ST3M_ARM_REFUSED_NONE);
    /* on the wire: the 4 refused ARMs and the bad value in STATUS, the reason in TELEMETRY */
    send_arm(1);
    run(1000, 0, 0.0f, 1);
    FW_CHECK_EQ_INT((last_tel.flags & ST3M_TLM_ARM_REFUSAL_MASK) >> ST3M_TLM_ARM_REFUSAL_SHIFT,
                    ST3M_ARM_REFUSED_LINK_STALE);
    FW_CHECK_EQ_INT(last_status.rejected_commands, 6); /* link, throttle, IMU, failsafe, link again + the bad value */
    FW_CHECK_EQ_INT(fw.counters.arms_refused, 5);
}

int main(void)
{
    test_each_reason();
    return fw_test_finish("test_fw_arm_refusal");
}
