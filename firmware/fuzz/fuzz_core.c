/*
 * fuzz_core.c - libFuzzer target for the whole firmware core (st3m_fw), driven
 * the way the Teensy glue drives it, against its safety invariants.
 *
 * The input is a script. Header (missing bytes read as 0):
 *   byte 0     bit 0: ESCs on OneShot125 (else PWM400); bit 1: arm_requires_imu = 0;
 *              bits 2-4: k, the link drains 16*k bytes of telemetry per loop
 *              tick (k = 0: everything, like an idle link); bit 5: the on-board
 *              policy flies FAILSAFE_HOLD (policy_fallback = 1, the Teensy's
 *              ST3M_WITH_POLICY build) with the harness's policy, whose output
 *              the script sets (event 7 with op bit 3)
 *   bytes 1-4  the clock at power-on, u32 little-endian us (0xFFF..: the u32 wrap soon)
 * then events, one opcode byte each (op & 7 picks the kind, the other bits modify it):
 *   0 COMMAND  5 field bytes (throttle x3, tilt x2; see field()): a valid frame
 *              built with the core's encoder
 *   1 ARM      1 byte: the arm value as sent (0, 1, anything)
 *   2 GARBAGE  1 length byte n, then n raw link bytes
 *   3 CUT      a COMMAND (5 field bytes) or, with op bit 3, an ARM (1 byte), then a
 *              mode byte (0 truncate: no delimiter, 1 flip a bit, 2 drop a byte,
 *              3 insert 0x00) and a position byte
 *   4 IMU      1 mode byte: 0 sane (level, 6 noise bytes), 1 noisy (6 bytes, in
 *              range), 2 NaN (1 byte: where), 3 out of range (2 bytes: where, how),
 *              4 frozen (the last sample again), 5 raw (24 bytes: 6 floats),
 *              6 tilted (3 bytes: roll, pitch, rate)
 *   5 STEP     clock step, 2 bytes v: op bit 3: v * 32 us (up to 2 s); op bit 4: a
 *              boundary of the spec (v picks one); else v us
 *   6 TICKS    a burst of loop ticks 1 ms apart: 1 byte n (1..256 ticks), 1 byte
 *              p (the last COMMAND's fields resent every p ticks; 0: never); op
 *              bit 3: a sane IMU sample every tick
 *   7 HEALTH   1 byte (loop overruns added), 2 bytes battery mV; with op bit 3
 *              instead POLICY: 5 field bytes, the policy's output from now on
 *              (op bit 4: its observation builder fails)
 * Every event ends as a loop tick does: st3m_fw_update(now), then up to the
 * link's budget of st3m_fw_tx bytes are read. protocol/tools/core_seeds.py
 * writes seeds in this format (firmware/fuzz/seeds_fuzz_core/).
 *
 * The invariants (the tag printed before abort() names the one that failed):
 *   disarmed_idle     DISARMED: every ESC at its disarmed pulse (throttle 0), the
 *                     servos at hover tilt, within travel
 *   outputs_bounded   no output NaN or outside its configured range; ARMED
 *                     applies exactly the last valid COMMAND
 *   arming            DISARMED is left only by an ARM(1) frame that meets the
 *                     rules (link fresh, throttles idle, IMU healthy), modelled here
 *   failsafe_timing   ARMED -> HOLD at the first tick >= 100 ms after the last
 *                     valid COMMAND (and never before), HOLD -> DESCEND 1 s later,
 *                     DESCEND at most descend_max; recovery only as the README
 *                     says; rejected frames never postpone any of it
 *   counters          never decrease; every input counted exactly once in its counter
 *   telemetry         every byte the core sends decodes (core parser) to the
 *                     TELEMETRY / STATUS frame that tick queued, 100 Hz / 1 Hz
 *   touchdown         DESCEND ends in DISARMED before its time limit only with the
 *                     evidence the README asks for: an impact during the descent,
 *                     stillness and the spool-down probe (so not sooner than
 *                     still + probe time after it began), on a fresh IMU
 *   policy_fallback   HOLD with the policy: its output is applied exactly when
 *                     valid (COMMAND rules) and the IMU fresh, otherwise the
 *                     levelling loop holds and the rejection is counted once; the
 *                     policy sees the time since link loss and the last outputs
 * The rules and timing constants are the README's ("States and transitions",
 * "Timing"), written here independently of the core. The core's own parser is
 * the oracle of which frames the link bytes hold (fuzz_protocol.c fuzzes it).
 * `make -C firmware fuzz-breaks` builds the core with one deliberately wrong
 * rule at a time (ST3M_FUZZ_BREAK_*) and measures how long this target takes
 * to catch each.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "st3m_fw.h"
#include "st3m_protocol.h"
#include "st3m_vehicle_config.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* ------------------------------------------------- the spec (firmware/README.md) */

#define SPEC_LINK_TIMEOUT_US 100000u   /* no valid COMMAND for 100 ms -> HOLD */
#define SPEC_HOLD_US 1000000u          /* HOLD -> DESCEND after 1 s */
#define SPEC_RECOVERY_US 200000u       /* valid COMMANDs spanning 200 ms ... */
#define SPEC_RECOVERY_GAP_US 50000u    /* ... with no gap over 50 ms -> ARMED */
#define SPEC_IMU_TIMEOUT_US 20000u     /* no valid sample for 20 ms: IMU fault */
#define SPEC_ARM_MAX_THROTTLE 0.05f    /* ARM only with every throttle at or below idle */
#define SPEC_TELEMETRY_US 10000u       /* 100 Hz */
#define SPEC_STATUS_US 1000000u        /* 1 Hz */
#define SPEC_IMU_ACCEL_MAX 313.8f      /* +-32 g */
#define SPEC_IMU_GYRO_MAX 70.0f        /* rad/s */
#define SPEC_DESCEND_MAX_US ((uint64_t)ST3M_VC_DESCEND_MAX_US) /* vehicle file */
#define SPEC_TICK_US 1000u             /* the Teensy's loop period */
#define SPEC_TD_IMPACT_M_S2 4.0f       /* touchdown: |f| (low-passed) above g by this ... */
#define SPEC_TD_STILL_US 250000u       /* ... then still this long ... */
#define SPEC_TD_PROBE_US 300000u       /* ... then the spool-down probe this long */

#define MAX_EVENTS 4096u
#define MAX_TICKS 20000u
#define FIFO_CAP 64u

/* ------------------------------------------------------------- harness state */

typedef struct {
    uint8_t type;
    uint16_t seq;
    uint32_t time_us;
    uint8_t state, flags;
    uint16_t last_cmd_seq;
    float accel[3], gyro[3];
    uint32_t frames_ok, crc_errors, framing_errors;
    uint16_t loop_overruns, battery_mv;
} expect_t;

typedef struct {
    const uint8_t *p;
    size_t n;
} reader_t;

typedef struct {
    st3m_fw_t fw;
    st3m_fw_config_t cfg;
    st3m_parser_t link;     /* the same bytes the core sees: which frames they hold */
    st3m_parser_t ground;   /* the ground station's view of the core's output */
    reader_t in;
    uint64_t t;             /* true time, us (the core sees its low 32 bits) */
    unsigned events, ticks;
    size_t drain_budget;    /* bytes per tick, 0 = all */
    uint16_t seq;           /* our COMMAND / ARM sequence numbers */
    st3m_command_t stick;   /* the last COMMAND built (valid or not) */

    /* model: what the README says the vehicle must know */
    bool have_valid;
    uint64_t last_valid_us;
    st3m_command_t cmd;     /* last valid COMMAND */
    uint16_t cmd_seq;
    bool rejected_flag;
    bool streak;
    uint64_t streak_start_us;
    uint64_t hold_since_us, descend_since_us;
    bool have_imu;          /* a valid sample has been given ... */
    uint64_t imu_us;        /* ... at this time */
    bool have_sample;       /* any finite sample given (for "frozen") */
    float accel[3], gyro[3];
    float last_in_accel[3], last_in_gyro[3];
    uint32_t overruns;
    uint16_t battery_mv;
    uint64_t last_tlm_us, last_status_us;
    uint16_t tx_seq;

    /* the harness's on-board policy */
    st3m_command_t policy_act;
    bool obs_fails;
    unsigned policy_calls;
    st3m_state_t pre_state; /* the state before the tick under way */
    float td_max_excess;    /* the largest |f| - g of a valid sample since DESCEND began */
    bool have_out;
    st3m_fw_outputs_t last_out;

    expect_t fifo[FIFO_CAP];
    unsigned fifo_head, fifo_len;
    bool rx_msg;            /* the ground parser is mid-frame */
} harness_t;

static harness_t H;

#if defined(FUZZ_CORE_STATS)
/* ticks spent in each state over every input run (fuzz/corpus_stats.c reports them) */
unsigned long fuzz_core_seen[4];
#endif

/* ------------------------------------------------------------------ failures */

static void fail_(const char *inv, const char *what, int line)
{
    fprintf(stderr,
            "INVARIANT %s violated: %s (fuzz_core.c:%d; event %u, tick %u, t = %llu us, "
            "state %u)\n",
            inv, what, line, H.events, H.ticks, (unsigned long long)H.t, (unsigned)H.fw.fs.state);
    abort();
}

#define INVARIANT(inv, cond)             \
    do {                                 \
        if (!(cond)) {                   \
            fail_(inv, #cond, __LINE__); \
        }                                \
    } while (0)

/* -------------------------------------------------------------------- input */

static uint8_t take_u8(void)
{
    uint8_t b = 0;
    if (H.in.n > 0u) {
        b = *H.in.p++;
        H.in.n--;
    }
    return b;
}

static uint16_t take_u16(void)
{
    uint16_t lo = take_u8();
    return (uint16_t)(lo | (uint16_t)(take_u8() << 8));
}

static uint32_t take_u32(void)
{
    uint32_t v = take_u16();
    return v | ((uint32_t)take_u16() << 16);
}

static float take_f32(void)
{
    uint32_t bits = take_u32();
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

/* A command field in [lo, hi] from one byte: 0..200 in range (0 = lo, 200 = hi,
 * 10 = 0.05 of the span: the arming idle for a throttle), 201..225 just above hi,
 * 226..250 just below lo, 251 NaN, 252 +inf, 253 -inf, 254 the float after hi,
 * 255 four raw bytes. */
static float field(float lo, float hi)
{
    uint8_t s = take_u8();
    if (s == 0u) return lo;
    if (s == 200u) return hi;
    if (s < 200u) return lo + (hi - lo) * ((float)s / 200.0f);
    if (s <= 225u) return hi + (float)(s - 200u) * 1e-3f;
    if (s <= 250u) return lo - (float)(s - 225u) * 1e-3f;
    switch (s) {
    case 251u:
        return NAN;
    case 252u:
        return INFINITY;
    case 253u:
        return -INFINITY;
    case 254u:
        return nextafterf(hi, INFINITY);
    default:
        return take_f32();
    }
}

static void take_command(st3m_command_t *c)
{
    int k;
    for (k = 0; k < 3; ++k) {
        c->throttle[k] = field(0.0f, 1.0f);
    }
    for (k = 0; k < 2; ++k) {
        c->tilt[k] = field(ST3M_VC_TILT_MIN_RAD, ST3M_VC_TILT_MAX_RAD);
    }
}

/* ------------------------------------------------------------------- model */

static uint32_t now32(void) { return (uint32_t)H.t; }

static bool model_cmd_valid(const st3m_command_t *c)
{
    int k;
    for (k = 0; k < 3; ++k) {
        if (!(c->throttle[k] >= 0.0f && c->throttle[k] <= 1.0f)) return false; /* NaN fails */
    }
    for (k = 0; k < 2; ++k) {
        if (!(c->tilt[k] >= ST3M_VC_TILT_MIN_RAD && c->tilt[k] <= ST3M_VC_TILT_MAX_RAD)) return false;
    }
    return true;
}

static bool model_link_fresh(void) { return H.have_valid && H.t - H.last_valid_us < SPEC_LINK_TIMEOUT_US; }

static bool model_imu_healthy(void) { return H.have_imu && H.t - H.imu_us <= SPEC_IMU_TIMEOUT_US; }

static bool model_may_arm(void)
{
    int k;
    if (!model_link_fresh()) return false;
    for (k = 0; k < 3; ++k) {
        if (!(H.cmd.throttle[k] <= SPEC_ARM_MAX_THROTTLE)) return false;
    }
    return !H.cfg.arm_requires_imu || model_imu_healthy();
}

static bool model_recovered(void)
{
    return model_link_fresh() && H.streak && H.t - H.last_valid_us <= SPEC_RECOVERY_GAP_US &&
           H.last_valid_us - H.streak_start_us >= SPEC_RECOVERY_US;
}

static bool model_imu_valid(const float a[3], const float g[3])
{
    int k;
    for (k = 0; k < 3; ++k) {
        if (!(fabsf(a[k]) <= SPEC_IMU_ACCEL_MAX && fabsf(g[k]) <= SPEC_IMU_GYRO_MAX)) return false;
    }
    return true;
}

/* ------------------------------------------------------------- counters */

static void counters_now(st3m_fw_counters_t *c) { st3m_fw_get_counters(&H.fw, c); }

#define MONO(f) INVARIANT("counters", a->f >= b->f)
static void check_monotonic(const st3m_fw_counters_t *b, const st3m_fw_counters_t *a)
{
    MONO(parser.frames_ok);
    MONO(parser.crc_errors);
    MONO(parser.length_errors);
    MONO(parser.type_errors);
    MONO(parser.version_errors);
    MONO(parser.flag_errors);
    MONO(parser.cobs_errors);
    MONO(parser.oversize_errors);
    MONO(framing_errors);
    MONO(rejected_commands);
    MONO(commands_ok);
    MONO(arms_refused);
    MONO(telemetry_sent);
    MONO(status_sent);
    MONO(tx_dropped);
    MONO(imu_rejected);
    MONO(policy_rejected);
    MONO(loop_overruns);
    MONO(auth_unauthenticated);
    MONO(auth_no_key);
    MONO(auth_bad_tag);
    MONO(auth_session);
    MONO(auth_replay);
    MONO(key_refused);
    MONO(keys_changed);
}
#undef MONO

static void check_counters_equal(const st3m_fw_counters_t *want, const st3m_fw_counters_t *got)
{
    INVARIANT("counters", memcmp(&want->parser, &got->parser, sizeof want->parser) == 0);
    INVARIANT("counters", want->framing_errors == got->framing_errors);
    INVARIANT("counters", want->rejected_commands == got->rejected_commands);
    INVARIANT("counters", want->commands_ok == got->commands_ok);
    INVARIANT("counters", want->arms_refused == got->arms_refused);
    INVARIANT("counters", want->telemetry_sent == got->telemetry_sent);
    INVARIANT("counters", want->status_sent == got->status_sent);
    INVARIANT("counters", want->tx_dropped == got->tx_dropped);
    INVARIANT("counters", want->imu_rejected == got->imu_rejected);
    INVARIANT("counters", want->policy_rejected == got->policy_rejected);
    INVARIANT("counters", want->loop_overruns == got->loop_overruns);
    INVARIANT("counters", want->auth_unauthenticated == got->auth_unauthenticated);
    INVARIANT("counters", want->auth_no_key == got->auth_no_key);
    INVARIANT("counters", want->auth_bad_tag == got->auth_bad_tag);
    INVARIANT("counters", want->auth_session == got->auth_session);
    INVARIANT("counters", want->auth_replay == got->auth_replay);
    INVARIANT("counters", want->key_refused == got->key_refused);
    INVARIANT("counters", want->keys_changed == got->keys_changed);
}

/* ---------------------------------------------------------------- link in */

static void rx_byte(uint8_t byte)
{
    st3m_fw_counters_t before, after, want;
    st3m_state_t s0 = H.fw.fs.state, s1;
    st3m_msg_t msg;
    st3m_parse_result_t r;

    counters_now(&before);
    r = st3m_parser_feed(&H.link, byte, &msg);
    st3m_fw_rx_byte(&H.fw, byte, now32());
    s1 = H.fw.fs.state;
    counters_now(&after);
    check_monotonic(&before, &after);

    want = before;
    want.parser = H.link.counters; /* each byte reaches the core's parser exactly once */
    want.framing_errors = st3m_parser_framing_errors(&H.link);

    if (r == ST3M_PARSE_MESSAGE &&
        (msg.type == ST3M_MSG_COMMAND || msg.type == ST3M_MSG_ARM || msg.type == ST3M_MSG_NAV_UPLINK) &&
        (msg.flags & ST3M_FLAG_AUTH_TAG) != 0u) {
        /* no key is set in this harness (protocol v1): an authenticated frame is unverifiable,
         * refused and counted once as such, and changes nothing */
        INVARIANT("arming", s1 == s0);
        want.auth_no_key++;
    } else if (r == ST3M_PARSE_MESSAGE && (msg.type == ST3M_MSG_KEY_SET || msg.type == ST3M_MSG_KEY_CLEAR)) {
        /* key provisioning travels on USB only; the harness feeds the radio port */
        INVARIANT("arming", s1 == s0);
        want.key_refused++;
    } else if (r == ST3M_PARSE_MESSAGE && msg.type == ST3M_MSG_NAV_UPLINK) {
        /* the harness's policy hooks are not the st3m-obs-v1 builder: this core cannot fly the
         * on-board mode, so an uplink is refused like a bad COMMAND (and never keeps the link up) */
        INVARIANT("arming", s1 == s0);
        INVARIANT("onboard", !st3m_fw_onboard_active(&H.fw));
        want.rejected_commands++;
        want.uplinks_rejected++;
        H.streak = false;
        H.rejected_flag = true;
    } else if (r == ST3M_PARSE_MESSAGE && msg.type == ST3M_MSG_COMMAND) {
        INVARIANT("arming", s1 == s0);
        if (model_cmd_valid(&msg.u.command)) {
            want.commands_ok++;
            if (!H.streak || !H.have_valid || H.t - H.last_valid_us > SPEC_RECOVERY_GAP_US) {
                H.streak = true;
                H.streak_start_us = H.t;
            }
            H.have_valid = true;
            H.last_valid_us = H.t;
            H.cmd = msg.u.command;
            H.cmd_seq = msg.seq;
            H.rejected_flag = false;
        } else {
            want.rejected_commands++;
            H.streak = false;
            H.rejected_flag = true;
        }
    } else if (r == ST3M_PARSE_MESSAGE && msg.type == ST3M_MSG_ARM) {
        uint8_t a = msg.u.arm.arm;
        if (a > 1u) {
            want.rejected_commands++;
            H.rejected_flag = true;
            INVARIANT("arming", s1 == s0);
        } else if (a == 0u) {
            INVARIANT("arming", s1 == ST3M_STATE_DISARMED);
        } else if (s0 == ST3M_STATE_DISARMED) {
            if (s1 != ST3M_STATE_DISARMED) {
                INVARIANT("arming", s1 == ST3M_STATE_ARMED);
                INVARIANT("arming", model_may_arm());
            } else {
                want.arms_refused++;
            }
        } else if (s0 == ST3M_STATE_ARMED) {
            INVARIANT("arming", s1 == ST3M_STATE_ARMED);
        } else {
            INVARIANT("failsafe_timing", s1 == s0); /* recovery is by COMMANDs only */
            want.arms_refused++;
        }
    } else {
        INVARIANT("arming", s1 == s0); /* bad frames, TELEMETRY, STATUS: nothing happens */
    }
    check_counters_equal(&want, &after);
}

static void rx(const uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        rx_byte(p[i]);
    }
}

static size_t build_frame(uint8_t type, const st3m_command_t *c, uint8_t arm, uint8_t *buf, size_t cap)
{
    st3m_msg_t m;
    size_t n;
    memset(&m, 0, sizeof m);
    m.type = type;
    m.seq = H.seq++;
    if (type == ST3M_MSG_COMMAND) {
        m.u.command = *c;
    } else {
        m.u.arm.arm = arm;
    }
    n = st3m_encode(&m, buf, cap);
    if (n == 0u) abort(); /* the harness's own mistake */
    return n;
}

static void send_command(const st3m_command_t *c)
{
    uint8_t f[ST3M_PROTO_MAX_FRAME];
    rx(f, build_frame(ST3M_MSG_COMMAND, c, 0u, f, sizeof f));
}

/* ------------------------------------------------------------------ IMU */

static void imu(const float a[3], const float g[3])
{
    st3m_fw_counters_t before, after, want;
    bool valid = model_imu_valid(a, g);
    bool frozen = H.have_sample && memcmp(a, H.last_in_accel, sizeof H.last_in_accel) == 0 &&
                  memcmp(g, H.last_in_gyro, sizeof H.last_in_gyro) == 0;
    counters_now(&before);
    st3m_fw_imu_sample(&H.fw, a, g, now32());
    counters_now(&after);
    check_monotonic(&before, &after);
    want = before;
    if (!valid) {
        want.imu_rejected++;
    } else if (frozen && after.imu_rejected == before.imu_rejected + 1u) {
        want.imu_rejected++; /* a core may refuse a frozen sensor's repeats: counted once */
    }
    check_counters_equal(&want, &after);
    memcpy(H.last_in_accel, a, sizeof H.last_in_accel);
    memcpy(H.last_in_gyro, g, sizeof H.last_in_gyro);
    H.have_sample = true;
    if (valid) {
        float excess = sqrtf(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) - ST3M_GRAVITY;
        if (excess > H.td_max_excess) H.td_max_excess = excess;
        H.have_imu = true;
        H.imu_us = H.t;
        memcpy(H.accel, a, sizeof H.accel);
        memcpy(H.gyro, g, sizeof H.gyro);
    }
}

static void imu_sane(int8_t n0, int8_t n1, int8_t n2, int8_t n3, int8_t n4, int8_t n5)
{
    float a[3] = {0.01f * n0, 0.01f * n1, -ST3M_GRAVITY + 0.01f * n2};
    float g[3] = {0.001f * n3, 0.001f * n4, 0.001f * n5};
    imu(a, g);
}

static void imu_event(void)
{
    uint8_t mode = take_u8() % 7u;
    float a[3], g[3];
    int k;
    switch (mode) {
    case 0: {
        int8_t n[6];
        for (k = 0; k < 6; ++k) n[k] = (int8_t)take_u8();
        imu_sane(n[0], n[1], n[2], n[3], n[4], n[5]);
        return;
    }
    case 1:
        for (k = 0; k < 3; ++k) a[k] = 0.25f * (float)(int8_t)take_u8();     /* +-32 m/s^2 */
        for (k = 0; k < 3; ++k) g[k] = 0.08f * (float)(int8_t)take_u8();     /* +-10 rad/s */
        break;
    case 2: {
        uint8_t w = take_u8();
        a[0] = 0.0f, a[1] = 0.0f, a[2] = -ST3M_GRAVITY;
        g[0] = g[1] = g[2] = 0.0f;
        if (w % 6u < 3u) a[w % 3u] = NAN; else g[w % 3u] = NAN;
        break;
    }
    case 3: {
        static const float how[8] = {SPEC_IMU_ACCEL_MAX, 314.0f, 1e30f, INFINITY,
                                     SPEC_IMU_GYRO_MAX, 70.001f, -1e6f, -INFINITY};
        uint8_t w = take_u8(), h = take_u8();
        float v = how[h % 8u];
        a[0] = 0.0f, a[1] = 0.0f, a[2] = -ST3M_GRAVITY;
        g[0] = g[1] = g[2] = 0.0f;
        if (w % 2u) v = -v;
        if (w & 2u) g[(w >> 2) % 3u] = v; else a[(w >> 2) % 3u] = v;
        break;
    }
    case 4:
        if (!H.have_sample) return;
        memcpy(a, H.last_in_accel, sizeof a);
        memcpy(g, H.last_in_gyro, sizeof g);
        break;
    case 5:
        for (k = 0; k < 3; ++k) a[k] = take_f32();
        for (k = 0; k < 3; ++k) g[k] = take_f32();
        break;
    default: {
        float roll = 0.02f * (float)(int8_t)take_u8(), pitch = 0.02f * (float)(int8_t)take_u8();
        float rate = 0.05f * (float)(int8_t)take_u8();
        a[0] = ST3M_GRAVITY * sinf(pitch);
        a[1] = -ST3M_GRAVITY * cosf(pitch) * sinf(roll);
        a[2] = -ST3M_GRAVITY * cosf(pitch) * cosf(roll);
        g[0] = rate, g[1] = -0.5f * rate, g[2] = 0.25f * rate;
        break;
    }
    }
    imu(a, g);
}

/* ---------------------------------------------------------------- link out */

static void push(const expect_t *e)
{
    INVARIANT("telemetry", H.fifo_len < FIFO_CAP);
    H.fifo[(H.fifo_head + H.fifo_len) % FIFO_CAP] = *e;
    H.fifo_len++;
}

static void ground_byte(uint8_t byte)
{
    st3m_msg_t m;
    st3m_parse_result_t r = st3m_parser_feed(&H.ground, byte, &m);
    const expect_t *e;
    int k;
    H.rx_msg = byte != 0u;
    if (r == ST3M_PARSE_INCOMPLETE) return;
    INVARIANT("telemetry", r == ST3M_PARSE_MESSAGE);
    INVARIANT("telemetry", H.fifo_len > 0u);
    e = &H.fifo[H.fifo_head];
    H.fifo_head = (H.fifo_head + 1u) % FIFO_CAP;
    H.fifo_len--;
    INVARIANT("telemetry", m.type == e->type && m.seq == e->seq);
    if (m.type == ST3M_MSG_TELEMETRY) {
        const st3m_telemetry_t *t = &m.u.telemetry;
        float qn = 0.0f;
        INVARIANT("telemetry", t->time_us == e->time_us && t->state == e->state && t->flags == e->flags);
        INVARIANT("telemetry", t->last_cmd_seq == e->last_cmd_seq);
        for (k = 0; k < 3; ++k) {
            INVARIANT("telemetry", t->accel[k] == e->accel[k] && t->gyro[k] == e->gyro[k]);
        }
        for (k = 0; k < 4; ++k) {
            INVARIANT("telemetry", isfinite(t->quat[k]));
            qn += t->quat[k] * t->quat[k];
        }
        INVARIANT("telemetry", fabsf(qn - 1.0f) < 1e-3f);
    } else {
        const st3m_status_t *s = &m.u.status;
        INVARIANT("telemetry", m.type == ST3M_MSG_STATUS);
        INVARIANT("telemetry", s->time_us == e->time_us && s->frames_ok == e->frames_ok);
        INVARIANT("telemetry", s->crc_errors == e->crc_errors && s->framing_errors == e->framing_errors);
        INVARIANT("telemetry", s->loop_overruns == e->loop_overruns && s->battery_mv == e->battery_mv);
    }
}

static void drain(size_t budget)
{
    uint8_t buf[256];
    size_t want = st3m_fw_tx_pending(&H.fw);
    if (budget != 0u && budget < want) want = budget;
    while (want > 0u) {
        size_t n = st3m_fw_tx(&H.fw, buf, want < sizeof buf ? want : sizeof buf);
        size_t i;
        INVARIANT("telemetry", n > 0u);
        for (i = 0; i < n; ++i) ground_byte(buf[i]);
        want -= n;
    }
}

/* ------------------------------------------------------- on-board policy */

static size_t fuzz_obs(const st3m_fw_obs_input_t *in, float *obs, size_t cap, void *ctx)
{
    int k;
    INVARIANT("policy_fallback", ctx == &H && cap >= 4u);
    INVARIANT("policy_fallback", in->now_us == now32());
    INVARIANT("policy_fallback", in->since_link_loss_us ==
                                     (H.pre_state == ST3M_STATE_ARMED ? 0u : (uint32_t)(H.t - H.hold_since_us)));
    if (H.have_out) {
        for (k = 0; k < 3; ++k) INVARIANT("policy_fallback", in->last_command[k] == H.last_out.throttle[k]);
        for (k = 0; k < 2; ++k) INVARIANT("policy_fallback", in->last_command[3 + k] == H.last_out.tilt[k]);
    }
    for (k = 0; k < 4; ++k) INVARIANT("policy_fallback", isfinite(in->quat[k]));
    H.policy_calls++;
    for (k = 0; k < 4; ++k) obs[k] = in->quat[k];
    return H.obs_fails ? 0u : 4u;
}

static void fuzz_policy(const float *obs, float *act)
{
    int k;
    (void)obs;
    INVARIANT("policy_fallback", !H.obs_fails);
    for (k = 0; k < 3; ++k) act[k] = H.policy_act.throttle[k];
    act[3] = H.policy_act.tilt[0];
    act[4] = H.policy_act.tilt[1];
}

/* ------------------------------------------------------------- the tick */

static void check_outputs(const st3m_fw_outputs_t *o)
{
    float scale = H.cfg.esc_protocol == (uint32_t)ST3M_ESC_ONESHOT125 ? 0.125f : 1.0f;
    float esc_lo = H.cfg.esc_min_us * scale, esc_hi = H.cfg.esc_max_us * scale;
    int k;
    INVARIANT("outputs_bounded", o->state <= ST3M_STATE_FAILSAFE_DESCEND);
    for (k = 0; k < 3; ++k) {
        float want = (H.cfg.esc_min_us + o->throttle[k] * (H.cfg.esc_max_us - H.cfg.esc_min_us)) * scale;
        INVARIANT("outputs_bounded", o->throttle[k] >= 0.0f && o->throttle[k] <= 1.0f);
        INVARIANT("outputs_bounded", o->esc_us[k] >= esc_lo && o->esc_us[k] <= esc_hi);
        INVARIANT("outputs_bounded", fabsf(o->esc_us[k] - want) <= 0.01f);
    }
    for (k = 0; k < 2; ++k) {
        INVARIANT("outputs_bounded", o->tilt[k] >= H.cfg.tilt_min_rad && o->tilt[k] <= H.cfg.tilt_max_rad);
        INVARIANT("outputs_bounded", o->servo_us[k] >= H.cfg.servo_min_us[k] && o->servo_us[k] <= H.cfg.servo_max_us[k]);
    }
    switch (o->state) {
    case ST3M_STATE_DISARMED:
        for (k = 0; k < 3; ++k) {
            INVARIANT("disarmed_idle", o->throttle[k] == 0.0f && o->esc_us[k] == esc_lo);
        }
        for (k = 0; k < 2; ++k) {
            INVARIANT("disarmed_idle", o->tilt[k] == H.cfg.hover_tilt_rad);
            INVARIANT("disarmed_idle", o->servo_us[k] >= H.cfg.servo_min_us[k] && o->servo_us[k] <= H.cfg.servo_max_us[k]);
        }
        break;
    case ST3M_STATE_ARMED:
        for (k = 0; k < 3; ++k) INVARIANT("outputs_bounded", o->throttle[k] == H.cmd.throttle[k]);
        for (k = 0; k < 2; ++k) INVARIANT("outputs_bounded", o->tilt[k] == H.cmd.tilt[k]);
        break;
    default: /* failsafe: levelled at hover tilt, unless the policy flies */
        if (H.policy_calls > 0u && !H.obs_fails && model_cmd_valid(&H.policy_act)) {
            for (k = 0; k < 3; ++k) INVARIANT("policy_fallback", o->throttle[k] == H.policy_act.throttle[k]);
            for (k = 0; k < 2; ++k) INVARIANT("policy_fallback", o->tilt[k] == H.policy_act.tilt[k]);
        } else {
            for (k = 0; k < 2; ++k) INVARIANT("outputs_bounded", o->tilt[k] == H.cfg.hover_tilt_rad);
        }
        break;
    }
    INVARIANT("counters", ((o->flags & ST3M_TLM_FLAG_CMD_REJECTED) != 0u) == H.rejected_flag);
    if ((o->flags & ST3M_TLM_FLAG_IMU_FAULT) == 0u) {
        INVARIANT("arming", model_imu_healthy()); /* the IMU is called healthy only when it is */
    }
}

static void check_transition(st3m_state_t s0, st3m_state_t s1)
{
    switch (s0) {
    case ST3M_STATE_DISARMED:
        INVARIANT("arming", s1 == ST3M_STATE_DISARMED); /* only an ARM frame arms */
        break;
    case ST3M_STATE_ARMED:
        if (model_link_fresh()) {
            INVARIANT("failsafe_timing", s1 == ST3M_STATE_ARMED);
        } else {
            INVARIANT("failsafe_timing", s1 == ST3M_STATE_FAILSAFE_HOLD);
            H.hold_since_us = H.t;
            H.streak = false;
        }
        break;
    case ST3M_STATE_FAILSAFE_HOLD:
        if (s1 == ST3M_STATE_ARMED) {
            INVARIANT("failsafe_timing", model_recovered());
        } else if (s1 == ST3M_STATE_FAILSAFE_HOLD) {
            INVARIANT("failsafe_timing", H.t - H.hold_since_us < SPEC_HOLD_US);
        } else {
            INVARIANT("failsafe_timing", s1 == ST3M_STATE_FAILSAFE_DESCEND);
            INVARIANT("failsafe_timing", H.t - H.hold_since_us >= SPEC_HOLD_US);
            H.descend_since_us = H.t;
            H.td_max_excess = 0.0f; /* an impact before the descent does not count */
        }
        break;
    default:
        if (s1 == ST3M_STATE_ARMED) {
            INVARIANT("failsafe_timing", model_recovered());
        } else if (s1 == ST3M_STATE_FAILSAFE_DESCEND) {
            INVARIANT("failsafe_timing", H.t - H.descend_since_us < SPEC_DESCEND_MAX_US);
        } else {
            INVARIANT("failsafe_timing", s1 == ST3M_STATE_DISARMED); /* touchdown or time limit */
            if (H.t - H.descend_since_us < SPEC_DESCEND_MAX_US) { /* touchdown: on evidence only */
                INVARIANT("touchdown", model_imu_healthy());
                INVARIANT("touchdown", H.t - H.descend_since_us >= (uint64_t)SPEC_TD_STILL_US + SPEC_TD_PROBE_US);
                INVARIANT("touchdown", H.td_max_excess > SPEC_TD_IMPACT_M_S2);
            }
        }
        break;
    }
}

static void tick(void)
{
    st3m_fw_counters_t before, after, want;
    st3m_fw_outputs_t out;
    st3m_state_t s0 = H.fw.fs.state;
    size_t pend0 = st3m_fw_tx_pending(&H.fw), queued;
    unsigned dt, ds, tq = 0, sq = 0;
    uint8_t ret;
    expect_t e;

    H.ticks++;
    H.pre_state = s0;
    H.policy_calls = 0u;
    counters_now(&before);
    memset(&out, 0x7F, sizeof out);
    ret = st3m_fw_update(&H.fw, now32(), &out);
    INVARIANT("outputs_bounded", ret == out.state);
    counters_now(&after);
    check_monotonic(&before, &after);
    check_transition(s0, out.state);
    /* the policy flies HOLD on a fresh IMU only, once per tick */
    if (H.cfg.policy_fallback && out.state == ST3M_STATE_FAILSAFE_HOLD &&
        (out.flags & ST3M_TLM_FLAG_IMU_FAULT) == 0u) {
        INVARIANT("policy_fallback", H.policy_calls == 1u);
    } else {
        INVARIANT("policy_fallback", H.policy_calls == 0u);
    }
#if defined(FUZZ_CORE_STATS)
    fuzz_core_seen[out.state & 3u]++;
#endif
    check_outputs(&out);

    /* what this tick queued: at most one TELEMETRY and one STATUS, whole or dropped */
    dt = after.telemetry_sent - before.telemetry_sent;
    ds = after.status_sent - before.status_sent;
    INVARIANT("counters", dt <= 1u && ds <= 1u);
    queued = st3m_fw_tx_pending(&H.fw) - pend0;
    INVARIANT("telemetry", st3m_fw_tx_pending(&H.fw) >= pend0);
    if (queued == ST3M_FRAME_SIZE_TELEMETRY + ST3M_FRAME_SIZE_STATUS) {
        tq = sq = 1u;
    } else if (queued == ST3M_FRAME_SIZE_TELEMETRY) {
        tq = 1u;
    } else if (queued == ST3M_FRAME_SIZE_STATUS) {
        sq = 1u;
    } else {
        INVARIANT("telemetry", queued == 0u);
    }
    INVARIANT("telemetry", tq <= dt && sq <= ds);
    want = before;
    want.telemetry_sent += dt;
    want.status_sent += ds;
    want.tx_dropped += (dt - tq) + (ds - sq); /* every frame that did not fit counted once */
    if (H.policy_calls > 0u && (H.obs_fails || !model_cmd_valid(&H.policy_act))) {
        INVARIANT("policy_fallback", after.policy_rejected == before.policy_rejected + 1u);
        want.policy_rejected++;
    }
    check_counters_equal(&want, &after);
    H.last_out = out;
    H.have_out = true;
    if (H.t - H.last_tlm_us >= SPEC_TELEMETRY_US) INVARIANT("telemetry", dt == 1u);
    if (H.t - H.last_status_us >= SPEC_STATUS_US) INVARIANT("telemetry", ds == 1u);

    memset(&e, 0, sizeof e);
    e.time_us = now32();
    if (dt) {
        H.last_tlm_us = H.t;
        e.type = ST3M_MSG_TELEMETRY;
        e.seq = H.tx_seq++;
        e.state = out.state;
        e.flags = out.flags;
        e.last_cmd_seq = H.cmd_seq;
        memcpy(e.accel, H.accel, sizeof e.accel);
        memcpy(e.gyro, H.gyro, sizeof e.gyro);
        if (tq) push(&e);
    }
    if (ds) {
        H.last_status_us = H.t;
        e.type = ST3M_MSG_STATUS;
        e.seq = H.tx_seq++;
        e.frames_ok = after.parser.frames_ok;
        e.crc_errors = after.parser.crc_errors;
        e.framing_errors = after.framing_errors;
        e.loop_overruns = (uint16_t)(H.overruns > 0xFFFFu ? 0xFFFFu : H.overruns);
        e.battery_mv = H.battery_mv;
        if (sq) push(&e);
    }
    drain(H.drain_budget);
}

static void step(uint64_t dt_us) { H.t += dt_us; }

/* ---------------------------------------------------------------- events */

static void cut_event(uint8_t op)
{
    uint8_t f[ST3M_PROTO_MAX_FRAME + 1];
    st3m_command_t c;
    size_t n, pos;
    uint8_t mode, where;
    if (op & 0x08u) {
        n = build_frame(ST3M_MSG_ARM, NULL, take_u8(), f, sizeof f);
    } else {
        take_command(&c);
        n = build_frame(ST3M_MSG_COMMAND, &c, 0u, f, sizeof f);
    }
    mode = take_u8() % 4u;
    where = take_u8();
    pos = where % n;
    switch (mode) {
    case 0: /* the link drops mid-frame: no delimiter */
        rx(f, pos);
        break;
    case 1:
        f[pos] ^= (uint8_t)(1u << (where % 8u));
        rx(f, n);
        break;
    case 2:
        memmove(f + pos, f + pos + 1u, n - pos - 1u);
        rx(f, n - 1u);
        break;
    default:
        memmove(f + pos + 1u, f + pos, n - pos);
        f[pos] = 0u;
        rx(f, n + 1u);
        break;
    }
}

static void step_event(uint8_t op)
{
    static const uint32_t edges[] = {0u, 1u, 999u, 1000u, 9999u, 10000u, 19999u, 20000u, 20001u,
                                     49999u, 50000u, 50001u, 99999u, 100000u, 100001u, 199999u,
                                     200000u, 999999u, 1000000u, 1000001u, 2000000u};
    uint16_t v = take_u16();
    uint64_t dt;
    if (op & 0x10u) {
        dt = edges[v % (sizeof edges / sizeof edges[0])];
    } else if (op & 0x08u) {
        dt = (uint64_t)v * 32u;
        if (dt > 2000000u) dt = 2000000u;
    } else {
        dt = v;
    }
    step(dt);
}

static void ticks_event(uint8_t op)
{
    unsigned n = 1u + take_u8(), p = take_u8(), i;
    for (i = 0; i < n && H.ticks < MAX_TICKS; ++i) {
        step(SPEC_TICK_US);
        if (p != 0u && i % p == 0u) send_command(&H.stick);
        if (op & 0x08u) imu_sane(0, 0, 0, 0, 0, 0);
        tick();
    }
}

static void run_event(void)
{
    uint8_t op = take_u8();
    uint8_t buf[256];
    switch (op & 7u) {
    case 0:
        take_command(&H.stick);
        send_command(&H.stick);
        break;
    case 1: {
        uint8_t f[ST3M_PROTO_MAX_FRAME];
        rx(f, build_frame(ST3M_MSG_ARM, NULL, take_u8(), f, sizeof f));
        break;
    }
    case 2: {
        size_t n = take_u8(), i;
        for (i = 0; i < n && H.in.n > 0u; ++i) buf[i] = take_u8();
        rx(buf, i);
        break;
    }
    case 3:
        cut_event(op);
        break;
    case 4:
        imu_event();
        break;
    case 5:
        step_event(op);
        break;
    case 6:
        ticks_event(op);
        return; /* each tick of the burst was checked */
    default:
        if (op & 0x08u) {
            take_command(&H.policy_act);
            H.obs_fails = (op & 0x10u) != 0u;
            break;
        }
        H.overruns += take_u8();
        H.battery_mv = take_u16();
        st3m_fw_set_health(&H.fw, H.overruns, H.battery_mv);
        break;
    }
    tick();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t hdr;
    int k;
    memset(&H, 0, sizeof H);
    H.in.p = data;
    H.in.n = size;
    hdr = take_u8();
    H.t = take_u32();
    st3m_fw_default_config(&H.cfg);
    if (hdr & 1u) H.cfg.esc_protocol = (uint32_t)ST3M_ESC_ONESHOT125;
    if (hdr & 2u) H.cfg.arm_requires_imu = 0u;
    H.drain_budget = 16u * ((hdr >> 2) & 7u);
    if (hdr & 0x20u) H.cfg.policy_fallback = 1u;
    if (!st3m_fw_init(&H.fw, &H.cfg, now32())) abort();
    st3m_fw_set_policy(&H.fw, fuzz_obs, fuzz_policy, &H);
    H.policy_act.throttle[0] = H.policy_act.throttle[1] = H.policy_act.throttle[2] = H.cfg.hover_throttle;
    H.policy_act.tilt[0] = H.policy_act.tilt[1] = H.cfg.hover_tilt_rad;
    st3m_parser_init(&H.link);
    st3m_parser_init(&H.ground);
    H.stick.tilt[0] = H.stick.tilt[1] = H.cfg.hover_tilt_rad;
    H.last_tlm_us = H.t - SPEC_TELEMETRY_US;
    H.last_status_us = H.t - SPEC_STATUS_US;
    for (k = 0; k < 3; ++k) H.cmd.throttle[k] = 0.0f;
    H.cmd.tilt[0] = H.cmd.tilt[1] = H.cfg.hover_tilt_rad;

    tick(); /* setup(): outputs at their disarmed pulses first */
    while (H.in.n > 0u && H.events < MAX_EVENTS && H.ticks < MAX_TICKS) {
        H.events++;
        run_event();
    }
    drain(0u);
    INVARIANT("telemetry", H.fifo_len == 0u && !H.rx_msg && st3m_fw_tx_pending(&H.fw) == 0u);
    return 0;
}
