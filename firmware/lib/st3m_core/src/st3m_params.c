#include "st3m_params.h"

#include <math.h>
#include <string.h>

#include "st3m_crc32.h"

static uint32_t st3m_params_get_u32_(const uint8_t *b);
static uint16_t st3m_params_get_u16_(const uint8_t *b);
static uint8_t *st3m_params_put_u32_(uint8_t *b, uint32_t v);
static uint8_t *st3m_params_put_f32_(uint8_t *b, float v);
static float st3m_params_get_f32_(const uint8_t *b);
static bool st3m_params_blank_(const uint8_t *buf, size_t len);

static uint32_t st3m_params_get_u32_(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static uint16_t st3m_params_get_u16_(const uint8_t *b) { return (uint16_t)(b[0] | (b[1] << 8)); }

static uint8_t *st3m_params_put_u32_(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)((v >> 8) & 0xFFu);
    b[2] = (uint8_t)((v >> 16) & 0xFFu);
    b[3] = (uint8_t)(v >> 24);
    return b + 4;
}

static uint8_t *st3m_params_put_f32_(uint8_t *b, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    return st3m_params_put_u32_(b, bits);
}

static float st3m_params_get_f32_(const uint8_t *b)
{
    uint32_t bits = st3m_params_get_u32_(b);
    float v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static bool st3m_params_blank_(const uint8_t *buf, size_t len)
{
    size_t i;
    bool ff = true, zero = true;
    for (i = 0; i < len; ++i) {
        ff = ff && buf[i] == 0xFFu;
        zero = zero && buf[i] == 0x00u;
    }
    return ff || zero;
}

void st3m_params_from_config(const st3m_fw_config_t *cfg, st3m_params_t *p)
{
    const int8_t map[3] = ST3M_PARAMS_DEFAULT_AXIS_MAP;
    int k;
    memset(p, 0, sizeof *p);
    p->esc_min_us = cfg->esc_min_us;
    p->esc_max_us = cfg->esc_max_us;
    for (k = 0; k < 2; ++k) {
        p->servo_center_us[k] = cfg->servo_center_us[k];
        p->servo_us_per_rad[k] = cfg->servo_us_per_rad[k];
        p->servo_min_us[k] = cfg->servo_min_us[k];
        p->servo_max_us[k] = cfg->servo_max_us[k];
    }
    p->hover_throttle = cfg->hover_throttle;
    for (k = 0; k < 3; ++k) {
        p->accel_bias_m_s2[k] = 0.0f;
        p->accel_scale[k] = 1.0f;
        p->axis_map[k] = map[k];
    }
}

void st3m_params_apply(const st3m_params_t *p, st3m_fw_config_t *cfg)
{
    int k;
    cfg->esc_min_us = p->esc_min_us;
    cfg->esc_max_us = p->esc_max_us;
    for (k = 0; k < 2; ++k) {
        cfg->servo_center_us[k] = p->servo_center_us[k];
        cfg->servo_us_per_rad[k] = p->servo_us_per_rad[k];
        cfg->servo_min_us[k] = p->servo_min_us[k];
        cfg->servo_max_us[k] = p->servo_max_us[k];
    }
    cfg->hover_throttle = p->hover_throttle;
}

int st3m_params_check(const st3m_params_t *p, const st3m_fw_config_t *base)
{
    st3m_fw_config_t c = *base;
    bool seen[3] = {false, false, false};
    int k;
    for (k = 0; k < 3; ++k) {
        int m = p->axis_map[k];
        int axis = (m < 0 ? -m : m) - 1;
        if (axis < 0 || axis > 2 || seen[axis]) {
            return 101; /* not a signed permutation of the chip axes */
        }
        seen[axis] = true;
    }
    for (k = 0; k < 3; ++k) {
        if (!isfinite(p->accel_bias_m_s2[k]) || fabsf(p->accel_bias_m_s2[k]) > ST3M_PARAMS_ACCEL_BIAS_MAX_M_S2) {
            return 102;
        }
        if (!(p->accel_scale[k] >= ST3M_PARAMS_ACCEL_SCALE_MIN && p->accel_scale[k] <= ST3M_PARAMS_ACCEL_SCALE_MAX)) {
            return 103; /* NaN fails too */
        }
    }
    st3m_params_apply(p, &c);
    return st3m_fw_config_check(&c);
}

size_t st3m_params_encode(const st3m_params_t *p, uint8_t *buf, size_t cap)
{
    uint8_t *b = buf;
    int k;
    if (cap < ST3M_PARAMS_IMAGE_SIZE) {
        return 0u;
    }
    b = st3m_params_put_u32_(b, ST3M_PARAMS_MAGIC);
    *b++ = (uint8_t)(ST3M_PARAMS_VERSION & 0xFFu);
    *b++ = (uint8_t)(ST3M_PARAMS_VERSION >> 8);
    *b++ = (uint8_t)(ST3M_PARAMS_PAYLOAD_SIZE & 0xFFu);
    *b++ = (uint8_t)(ST3M_PARAMS_PAYLOAD_SIZE >> 8);
    b = st3m_params_put_f32_(b, p->esc_min_us);
    b = st3m_params_put_f32_(b, p->esc_max_us);
    for (k = 0; k < 2; ++k) b = st3m_params_put_f32_(b, p->servo_center_us[k]);
    for (k = 0; k < 2; ++k) b = st3m_params_put_f32_(b, p->servo_us_per_rad[k]);
    for (k = 0; k < 2; ++k) b = st3m_params_put_f32_(b, p->servo_min_us[k]);
    for (k = 0; k < 2; ++k) b = st3m_params_put_f32_(b, p->servo_max_us[k]);
    b = st3m_params_put_f32_(b, p->hover_throttle);
    for (k = 0; k < 3; ++k) b = st3m_params_put_f32_(b, p->accel_bias_m_s2[k]);
    for (k = 0; k < 3; ++k) b = st3m_params_put_f32_(b, p->accel_scale[k]);
    for (k = 0; k < 3; ++k) *b++ = (uint8_t)p->axis_map[k];
    *b++ = 0u;
    (void)st3m_params_put_u32_(b, st3m_crc32(buf, (size_t)(b - buf)));
    return ST3M_PARAMS_IMAGE_SIZE;
}

st3m_params_status_t st3m_params_decode(const uint8_t *buf, size_t len, st3m_params_t *p)
{
    st3m_params_t q;
    const uint8_t *b = buf + 8;
    int k;
    if (len >= ST3M_PARAMS_IMAGE_SIZE && st3m_params_blank_(buf, ST3M_PARAMS_IMAGE_SIZE)) {
        return ST3M_PARAMS_BLANK;
    }
    if (len < 8u) {
        return ST3M_PARAMS_BAD_LENGTH;
    }
    if (st3m_params_get_u32_(buf) != ST3M_PARAMS_MAGIC) {
        return ST3M_PARAMS_BAD_MAGIC;
    }
    if (st3m_params_get_u16_(buf + 4) != ST3M_PARAMS_VERSION) {
        return ST3M_PARAMS_OTHER_VERSION;
    }
    if (st3m_params_get_u16_(buf + 6) != ST3M_PARAMS_PAYLOAD_SIZE || len < ST3M_PARAMS_IMAGE_SIZE) {
        return ST3M_PARAMS_BAD_LENGTH;
    }
    if (st3m_crc32(buf, 8u + ST3M_PARAMS_PAYLOAD_SIZE) != st3m_params_get_u32_(buf + 8 + ST3M_PARAMS_PAYLOAD_SIZE)) {
        return ST3M_PARAMS_BAD_CRC;
    }
    q.esc_min_us = st3m_params_get_f32_(b);
    q.esc_max_us = st3m_params_get_f32_(b + 4);
    b += 8;
    for (k = 0; k < 2; ++k, b += 4) q.servo_center_us[k] = st3m_params_get_f32_(b);
    for (k = 0; k < 2; ++k, b += 4) q.servo_us_per_rad[k] = st3m_params_get_f32_(b);
    for (k = 0; k < 2; ++k, b += 4) q.servo_min_us[k] = st3m_params_get_f32_(b);
    for (k = 0; k < 2; ++k, b += 4) q.servo_max_us[k] = st3m_params_get_f32_(b);
    q.hover_throttle = st3m_params_get_f32_(b);
    b += 4;
    for (k = 0; k < 3; ++k, b += 4) q.accel_bias_m_s2[k] = st3m_params_get_f32_(b);
    for (k = 0; k < 3; ++k, b += 4) q.accel_scale[k] = st3m_params_get_f32_(b);
    for (k = 0; k < 3; ++k) q.axis_map[k] = (int8_t)b[k];
    *p = q;
    return ST3M_PARAMS_OK;
}

st3m_params_status_t st3m_params_load(const uint8_t *buf, size_t len, const st3m_fw_config_t *defaults,
                                      st3m_params_t *p, st3m_fw_config_t *cfg)
{
    st3m_params_t q;
    st3m_params_status_t s = st3m_params_decode(buf, len, &q);
    if (s == ST3M_PARAMS_OK && st3m_params_check(&q, defaults) != 0) {
        s = ST3M_PARAMS_BAD_VALUES;
    }
    *cfg = *defaults;
    if (s == ST3M_PARAMS_OK) {
        *p = q;
        st3m_params_apply(p, cfg);
    } else {
        st3m_params_from_config(defaults, p);
    }
    return s;
}

const char *st3m_params_status_name(st3m_params_status_t s)
{
    switch (s) {
    case ST3M_PARAMS_OK:
        return "ok";
    case ST3M_PARAMS_BLANK:
        return "blank";
    case ST3M_PARAMS_BAD_MAGIC:
        return "bad-magic";
    case ST3M_PARAMS_OTHER_VERSION:
        return "other-version";
    case ST3M_PARAMS_BAD_LENGTH:
        return "bad-length";
    case ST3M_PARAMS_BAD_CRC:
        return "bad-crc";
    case ST3M_PARAMS_BAD_VALUES:
        return "bad-values";
    default:
        return "unknown";
    }
}

void st3m_params_map_imu(const st3m_params_t *p, const float accel_chip[3], const float gyro_chip[3],
                         float accel_body[3], float gyro_body[3])
{
    int k;
    for (k = 0; k < 3; ++k) {
        int m = p->axis_map[k];
        int axis = ((m < 0 ? -m : m) - 1) % 3; /* checked on load; kept in range regardless */
        float sign = m < 0 ? -1.0f : 1.0f;
        if (axis < 0) {
            axis = 0;
        }
        accel_body[k] = (sign * accel_chip[axis] - p->accel_bias_m_s2[k]) * p->accel_scale[k];
        gyro_body[k] = sign * gyro_chip[axis];
    }
}
