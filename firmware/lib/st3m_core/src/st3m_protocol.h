/*
 * st3m_protocol.h - st3m wire protocol: messages, encoder, byte-fed parser.
 *
 * The contract is protocol/SPEC.md; protocol/vectors.json (compiled into the
 * host test as test/host/protocol_vectors.inc) holds the frames this codec
 * and the Python codec (st3m.protocol) must agree on.
 *
 * Frame body: version u8 (=1) | type u8 | flags u8 | seq u16 | payload |
 * [session u32 | counter u32 | tag 8 bytes, when flags bit 0 (AUTH) is set] |
 * CRC-32 u32 over the bytes before it; all little-endian, floats binary32.
 * On the wire the body is COBS-encoded and followed by one 0x00. The tag is
 * the first 8 bytes of HMAC-SHA256(key, every body byte before the tag); the
 * parser reports the trailer and keeps the body (st3m_parser_body) for the
 * firmware to judge with st3m_auth_check: the codec needs no key.
 *
 * Plain C99, no globals, no heap: the parser state is caller-owned and its
 * buffer is sized by ST3M_PROTO_MAX_ENCODED. Floats are reported as sent
 * (NaN, infinities, out-of-range values): judging them is the firmware's job.
 */
#ifndef ST3M_PROTOCOL_H
#define ST3M_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "st3m_hmac.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------------ sizes */

#define ST3M_PROTO_VERSION 1u

#define ST3M_PROTO_HEADER_SIZE 5u /* version, type, flags, seq */
#define ST3M_PROTO_CRC_SIZE 4u

#define ST3M_PAYLOAD_COMMAND 20u
#define ST3M_PAYLOAD_ARM 1u
#define ST3M_PAYLOAD_KEY_SET 32u
#define ST3M_PAYLOAD_KEY_CLEAR 0u
#define ST3M_PAYLOAD_NAV_UPLINK 80u
#define ST3M_PAYLOAD_TELEMETRY 48u
#define ST3M_PAYLOAD_STATUS 28u
#define ST3M_PAYLOAD_KEY_INFO 5u
#define ST3M_PAYLOAD_ALT_SENSORS 17u
/* Setup over USB (SPEC.md "Setup messages"): parameters and bench outputs. */
#define ST3M_PAYLOAD_PARAM_GET 2u
#define ST3M_PAYLOAD_PARAM_SET 6u
#define ST3M_PAYLOAD_PARAM_SAVE 0u
#define ST3M_PAYLOAD_OUTPUT_TEST 7u
#define ST3M_PAYLOAD_PARAM_VALUE 32u
#define ST3M_PAYLOAD_SETUP_ACK 5u
#define ST3M_PARAM_NAME_SIZE 20u    /* PARAM_VALUE.name: ASCII, NUL-padded */

#define ST3M_FLAG_AUTH_TAG 0x01u    /* flags bit 0: session, counter and tag follow the payload */
#define ST3M_PROTO_AUTH_SIZE 16u    /* session u32, counter u32, tag */
#define ST3M_PROTO_TAG_SIZE 8u

/* Body = header + payload + [auth] + CRC; encoded = body + 1 (COBS, bodies < 254).
 * The longest payload is NAV_UPLINK's (80 bytes). */
#define ST3M_PROTO_MAX_BODY \
    (ST3M_PROTO_HEADER_SIZE + ST3M_PAYLOAD_NAV_UPLINK + ST3M_PROTO_AUTH_SIZE + ST3M_PROTO_CRC_SIZE)
#define ST3M_PROTO_MAX_ENCODED (ST3M_PROTO_MAX_BODY + 1u) /* 106: longest valid run */
#define ST3M_PROTO_MAX_FRAME (ST3M_PROTO_MAX_ENCODED + 1u) /* 107: with the 0x00 */

/* Whole unauthenticated frames on the wire, delimiter included; an
 * authenticated frame is ST3M_PROTO_AUTH_SIZE (16) bytes longer. */
#define ST3M_FRAME_SIZE_COMMAND 31u
#define ST3M_FRAME_SIZE_ARM 12u
#define ST3M_FRAME_SIZE_KEY_SET 43u
#define ST3M_FRAME_SIZE_KEY_CLEAR 11u
#define ST3M_FRAME_SIZE_NAV_UPLINK 91u
#define ST3M_FRAME_SIZE_TELEMETRY 59u
#define ST3M_FRAME_SIZE_STATUS 39u
#define ST3M_FRAME_SIZE_KEY_INFO 16u
#define ST3M_FRAME_SIZE_ALT_SENSORS 28u
#define ST3M_FRAME_SIZE_PARAM_GET 13u
#define ST3M_FRAME_SIZE_PARAM_SET 17u
#define ST3M_FRAME_SIZE_PARAM_SAVE 11u
#define ST3M_FRAME_SIZE_OUTPUT_TEST 18u
#define ST3M_FRAME_SIZE_PARAM_VALUE 43u
#define ST3M_FRAME_SIZE_SETUP_ACK 16u

/* TELEMETRY.state and TELEMETRY.flags values. */
enum {
    ST3M_STATE_DISARMED = 0,
    ST3M_STATE_ARMED = 1,
    ST3M_STATE_FAILSAFE_HOLD = 2,
    ST3M_STATE_FAILSAFE_DESCEND = 3
};
#define ST3M_TLM_FLAG_CMD_REJECTED 0x01u
#define ST3M_TLM_FLAG_IMU_FAULT 0x02u
/* TELEMETRY flags bits 2..4: why the last ARM was refused (ST3M_ARM_REFUSED_*;
 * 0 until one is, and again once an ARM or DISARM is accepted). */
#define ST3M_TLM_ARM_REFUSAL_SHIFT 2u
#define ST3M_TLM_ARM_REFUSAL_MASK 0x1Cu
enum {
    ST3M_ARM_REFUSED_NONE = 0,
    ST3M_ARM_REFUSED_LINK_STALE = 1,        /* no valid COMMAND within the link timeout */
    ST3M_ARM_REFUSED_THROTTLE_NOT_IDLE = 2, /* commanded throttles above arm_max_throttle */
    ST3M_ARM_REFUSED_IMU_FAULT = 3,         /* IMU silent, stale or not initialised */
    ST3M_ARM_REFUSED_IN_FAILSAFE = 4,       /* recovery is by COMMANDs, not ARM */
    ST3M_ARM_REFUSED_BAD_VALUE = 5          /* ARM value other than 0 / 1 */
};

/* --------------------------------------------------------------- messages */

enum {
    ST3M_MSG_COMMAND = 0x01,
    ST3M_MSG_ARM = 0x02,
    ST3M_MSG_KEY_SET = 0x03,
    ST3M_MSG_KEY_CLEAR = 0x04,
    ST3M_MSG_NAV_UPLINK = 0x05,
    ST3M_MSG_PARAM_GET = 0x10,
    ST3M_MSG_PARAM_SET = 0x11,
    ST3M_MSG_PARAM_SAVE = 0x12,
    ST3M_MSG_OUTPUT_TEST = 0x13,
    ST3M_MSG_TELEMETRY = 0x81,
    ST3M_MSG_STATUS = 0x82,
    ST3M_MSG_KEY_INFO = 0x83,
    ST3M_MSG_ALT_SENSORS = 0x84,
    ST3M_MSG_PARAM_VALUE = 0x90,
    ST3M_MSG_SETUP_ACK = 0x91
};

/* PARAM_VALUE.result and SETUP_ACK.result. */
enum {
    ST3M_SETUP_OK = 0,
    ST3M_SETUP_REFUSED_ARMED = 1,   /* the vehicle is not DISARMED */
    ST3M_SETUP_UNKNOWN_PARAM = 2,   /* no parameter with that index */
    ST3M_SETUP_OUT_OF_RANGE = 3,    /* the value fails the parameter / config check: nothing changed */
    ST3M_SETUP_STORE_FAILED = 4,    /* the storage did not take the image */
    ST3M_SETUP_BAD_REQUEST = 5,     /* OUTPUT_TEST: bad mask, value or duration */
    ST3M_SETUP_NO_STORE = 6         /* PARAM_SAVE on a device without storage */
};
/* OUTPUT_TEST.mask bits: ESCs 1..3, tilt servos 1..2. */
#define ST3M_OUTPUT_TEST_ESC_MASK 0x07u
#define ST3M_OUTPUT_TEST_SERVO_MASK 0x18u
#define ST3M_OUTPUT_TEST_MAX_MS 5000u

typedef struct {
    float throttle[3]; /* rotors 1..3, fraction of full throttle, nominally 0..1 */
    float tilt[2];     /* rotors 1..2, tilt mu from vertical, rad */
} st3m_command_t;

typedef struct {
    uint8_t arm; /* 1 arm, 0 disarm (others decoded as sent) */
} st3m_arm_t;

/* NAV_UPLINK (on-board mode, SPEC.md): the position source's estimate and the reference. */
typedef struct {
    uint32_t t_meas_us; /* vehicle clock when pos / vel were measured, us */
    uint32_t t_ref_us;  /* vehicle clock the reference is for, us */
    float pos[3];       /* NED, m */
    float vel[3];       /* NED, m/s */
    float pos_sigma;    /* 1-sigma per axis, m */
    float vel_sigma;    /* 1-sigma per axis, m/s */
    float ref_pos[3];   /* target at t_ref_us, NED m */
    float ref_vel[3];   /* its velocity, NED m/s */
    float ref_acc[3];   /* its acceleration, NED m/s^2 */
    float ref_yaw;      /* heading frame the policy sees, rad */
} st3m_nav_uplink_t;

/* ALT_SENSORS (SPEC.md): the newest barometer and range-finder readings. */
#define ST3M_ALT_FLAG_BARO_PRESENT 0x01u  /* a barometer answered at boot */
#define ST3M_ALT_FLAG_BARO_VALID 0x02u    /* baro_alt_m is a good reading */
#define ST3M_ALT_FLAG_RANGE_PRESENT 0x04u /* a range finder answered at boot */
#define ST3M_ALT_FLAG_RANGE_VALID 0x08u   /* range_m is in range (a ranging status of 0) */
typedef struct {
    uint32_t baro_t_us;  /* vehicle clock when the baro was read, us */
    uint32_t range_t_us; /* vehicle clock when the range was read, us */
    float baro_alt_m;    /* altitude up above the baro's reference, m */
    float range_m;       /* slant range along body +z, m */
    uint8_t flags;       /* ST3M_ALT_FLAG_* */
} st3m_alt_sensors_t;

typedef struct {
    uint32_t time_us;      /* vehicle clock, us */
    float accel[3];        /* specific force, body FRD, m/s^2 */
    float gyro[3];         /* angular rate, body, rad/s */
    float quat[4];         /* attitude w, x, y, z, body to NED */
    uint16_t last_cmd_seq; /* seq of the last COMMAND applied */
    uint8_t state;         /* ST3M_STATE_* */
    uint8_t flags;         /* ST3M_TLM_FLAG_* */
} st3m_telemetry_t;

typedef struct {
    uint32_t time_us, frames_ok, crc_errors, framing_errors, rejected_commands;
    uint16_t loop_overruns, battery_mv; /* count; mV */
    uint32_t auth_rejected;             /* count: frames refused by the auth / provisioning rules */
} st3m_status_t;

typedef struct {
    uint8_t key[32]; /* the link key */
} st3m_key_set_t;

typedef struct {
    uint8_t key_id[4]; /* SHA-256(key)[0..3], zeros without a key */
    uint8_t key_set;   /* 1 a key is set, 0 none */
} st3m_key_info_t;

typedef struct {
    uint16_t index;    /* parameter index, 0-based */
} st3m_param_get_t;

typedef struct {
    uint16_t index;
    float value;       /* in the parameter's unit (integers as floats) */
} st3m_param_set_t;

typedef struct {
    uint8_t mask;          /* ST3M_OUTPUT_TEST_*_MASK bits, 0 = stop */
    float value;           /* ESCs: throttle 0..1; servos: pulse us 500..2500 */
    uint16_t duration_ms;  /* 1..ST3M_OUTPUT_TEST_MAX_MS, then the outputs return to idle */
} st3m_output_test_t;

typedef struct {
    uint16_t index;
    uint16_t count;        /* parameters the vehicle has */
    float value;           /* its value now */
    uint8_t result;        /* ST3M_SETUP_* */
    uint8_t load_status;   /* st3m_params_status_t of the stored image (0 ok) */
    uint8_t unsaved;       /* 1: the parameters differ from the stored image */
    uint8_t reserved;      /* 0 */
    char name[ST3M_PARAM_NAME_SIZE];
} st3m_param_value_t;

typedef struct {
    uint8_t request_type;  /* the type answered (PARAM_SAVE, OUTPUT_TEST) */
    uint8_t result;        /* ST3M_SETUP_* */
    uint16_t request_seq;  /* its seq */
    uint8_t load_status;   /* as in PARAM_VALUE */
} st3m_setup_ack_t;

/* The authenticated part of a frame (valid when flags has ST3M_FLAG_AUTH_TAG). */
typedef struct {
    uint32_t session;                 /* the device's boot session S */
    uint32_t counter;                 /* the sender's counter in S */
    uint8_t tag[ST3M_PROTO_TAG_SIZE]; /* HMAC-SHA256(key, body before the tag)[0..7] */
} st3m_auth_trailer_t;

typedef struct {
    uint8_t type;  /* ST3M_MSG_* */
    uint8_t flags; /* 0, or ST3M_FLAG_AUTH_TAG */
    uint16_t seq;  /* sender's sequence number, wraps */
    union {
        st3m_command_t command;
        st3m_arm_t arm;
        st3m_nav_uplink_t nav_uplink;
        st3m_telemetry_t telemetry;
        st3m_status_t status;
        st3m_key_set_t key_set;
        st3m_key_info_t key_info;
        st3m_alt_sensors_t alt_sensors;
        st3m_param_get_t param_get;
        st3m_param_set_t param_set;
        st3m_output_test_t output_test;
        st3m_param_value_t param_value;
        st3m_setup_ack_t setup_ack;
    } u;
    st3m_auth_trailer_t auth; /* zeros unless flags has ST3M_FLAG_AUTH_TAG */
} st3m_msg_t;

/* ----------------------------------------------------------------- parser */

typedef enum {
    ST3M_PARSE_INCOMPLETE = 0, /* byte consumed, nothing to report */
    ST3M_PARSE_MESSAGE = 1,    /* *out holds a message */
    ST3M_PARSE_ERR_CRC,        /* CRC mismatch */
    ST3M_PARSE_ERR_LENGTH,     /* body shorter than 9 bytes or not the size of its type (and auth) */
    ST3M_PARSE_ERR_TYPE,       /* unknown message type */
    ST3M_PARSE_ERR_VERSION,    /* version != 1 */
    ST3M_PARSE_ERR_FLAGS,      /* a flag bit other than AUTH set */
    ST3M_PARSE_ERR_COBS,       /* invalid COBS encoding */
    ST3M_PARSE_ERR_OVERSIZE    /* run longer than ST3M_PROTO_MAX_ENCODED: discarded to the next 0x00 */
} st3m_parse_result_t;

/* One counter per result other than INCOMPLETE; all wrap modulo 2^32. */
typedef struct {
    uint32_t frames_ok, crc_errors, length_errors, type_errors, version_errors, flag_errors,
        cobs_errors, oversize_errors;
} st3m_parser_counters_t;

typedef struct {
    st3m_parser_counters_t counters;
    uint8_t buf[ST3M_PROTO_MAX_ENCODED]; /* encoded bytes of the current run */
    uint8_t len;                         /* bytes in buf */
    uint8_t discarding;                  /* 1 while skipping an oversize run */
    uint8_t body_len;                    /* after a MESSAGE: its decoded body is buf[0..body_len) */
} st3m_parser_t;

/* Zero the counters and forget any partial frame. */
void st3m_parser_init(st3m_parser_t *p);

/*
 * Feed one received byte. Returns ST3M_PARSE_MESSAGE with *out filled when the
 * byte is the 0x00 that completes a good frame; an ST3M_PARSE_ERR_* when it
 * completes a bad one (or, for OVERSIZE, is the first byte past the longest
 * valid run); else ST3M_PARSE_INCOMPLETE. *out is written only for MESSAGE
 * (out may be NULL to only count). Empty runs (0x00 0x00) are ignored.
 * A good frame never depends on earlier bytes beyond its preceding 0x00.
 */
st3m_parse_result_t st3m_parser_feed(st3m_parser_t *p, uint8_t byte, st3m_msg_t *out);

/*
 * STATUS.framing_errors: frames dropped for any reason other than CRC, i.e.
 * length + type + version + flag + cobs + oversize errors (mod 2^32).
 */
uint32_t st3m_parser_framing_errors(const st3m_parser_t *p);

/*
 * Right after st3m_parser_feed returned ST3M_PARSE_MESSAGE: the decoded body
 * of that frame without its CRC (what st3m_auth_check judges); *len is its
 * length. Invalid once another byte is fed.
 */
const uint8_t *st3m_parser_body(const st3m_parser_t *p, size_t *len);

/* ---------------------------------------------------------------- encoder */

/*
 * Write msg as one frame (COBS body + 0x00) into buf. With ST3M_FLAG_AUTH_TAG
 * in msg->flags the trailer msg->auth is written as given (tag included).
 * Returns the frame's length (st3m_frame_size, +16 when authenticated), or 0
 * if buf is NULL, buf_size is too small, msg->type is unknown or msg->flags
 * has another bit; buf is left untouched then.
 */
size_t st3m_encode(const st3m_msg_t *msg, uint8_t *buf, size_t buf_size);

/*
 * Write msg as an authenticated frame: flags = AUTH, session and counter from
 * msg->auth, the tag computed with key over every body byte before it.
 * Returns the length as st3m_encode does.
 */
size_t st3m_encode_signed(const st3m_msg_t *msg, const st3m_hmac_key_t *key, uint8_t *buf, size_t buf_size);

/* 1 if type is a message type of the protocol, else 0. */
int st3m_type_known(uint8_t type);

/* Payload bytes of a message type (0 for KEY_CLEAR, and for unknown types). */
size_t st3m_payload_size(uint8_t type);

/* Unauthenticated frame bytes on the wire (delimiter included) of a message type, 0 if unknown. */
size_t st3m_frame_size(uint8_t type);

/* ------------------------------------------------- whole buffers (host use) */

/* One non-INCOMPLETE result of st3m_parse_buffer. */
typedef struct {
    size_t offset; /* index in data of the byte that produced the result */
    uint8_t result; /* st3m_parse_result_t */
    st3m_msg_t msg; /* valid when result == ST3M_PARSE_MESSAGE */
} st3m_parse_event_t;

/*
 * Feed len bytes to the parser in order. Each non-INCOMPLETE result is an
 * event. If events is not NULL, stores events and stops right after the byte
 * that produced the max_events-th one; if events is NULL, feeds every byte
 * and only counts. Returns the number of events; *consumed (if not NULL) is
 * the number of bytes fed. For tests, benchmarks and the host tools: the
 * firmware feeds bytes one at a time.
 */
size_t st3m_parse_buffer(st3m_parser_t *p, const uint8_t *data, size_t len,
                         st3m_parse_event_t *events, size_t max_events, size_t *consumed);

/* sizeof of the public structs, so ctypes mirrors can check their layout. */
size_t st3m_sizeof_msg(void);
size_t st3m_sizeof_parser(void);
size_t st3m_sizeof_parse_event(void);

#ifdef __cplusplus
}
#endif

#endif /* ST3M_PROTOCOL_H */
