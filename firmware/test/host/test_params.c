/* test_params.c: the stored parameter image (st3m_params.h): layout known
 * answers, every corruption caught and answered with the compiled defaults,
 * values applied to the config, and the IMU mapping. */
#include <string.h>

#include "fw_test.h"
#include "st3m_crc32.h"
#include "st3m_params.h"

static void recrc(uint8_t *img)
{
    uint32_t c = st3m_crc32(img, 8u + ST3M_PARAMS_PAYLOAD_SIZE);
    uint8_t *b = img + 8 + ST3M_PARAMS_PAYLOAD_SIZE;
    b[0] = (uint8_t)c;
    b[1] = (uint8_t)(c >> 8);
    b[2] = (uint8_t)(c >> 16);
    b[3] = (uint8_t)(c >> 24);
}

static void image_of(const st3m_params_t *p, uint8_t *img)
{
    FW_CHECK_EQ_INT(st3m_params_encode(p, img, ST3M_PARAMS_IMAGE_SIZE), ST3M_PARAMS_IMAGE_SIZE);
}

static bool config_equal(const st3m_fw_config_t *a, const st3m_fw_config_t *b)
{
    return memcmp(a, b, sizeof *a) == 0;
}

static void test_layout_known_answers(void)
{
    st3m_fw_config_t d;
    st3m_params_t p;
    uint8_t img[ST3M_PARAMS_IMAGE_SIZE];
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    image_of(&p, img);
    FW_CHECK_EQ_INT(ST3M_PARAMS_IMAGE_SIZE, 84);
    FW_CHECK(memcmp(img, "S3MP", 4) == 0);
    FW_CHECK_EQ_INT(img[4], 1); /* version 1, little-endian */
    FW_CHECK_EQ_INT(img[5], 0);
    FW_CHECK_EQ_INT(img[6], 72);
    /* esc_min_us = 1000.0f = 0x447A0000 at offset 8 */
    FW_CHECK(img[8] == 0x00 && img[9] == 0x00 && img[10] == 0x7A && img[11] == 0x44);
    /* axis map {1, -2, -3} at offset 8 + 68, then a zero byte */
    FW_CHECK(img[76] == 0x01 && img[77] == 0xFE && img[78] == 0xFD && img[79] == 0x00);
    FW_CHECK_EQ_INT(st3m_params_encode(&p, img, ST3M_PARAMS_IMAGE_SIZE - 1u), 0);
}

static void test_round_trip_and_apply(void)
{
    st3m_fw_config_t d, cfg, want;
    st3m_params_t p, q;
    uint8_t img[ST3M_PARAMS_IMAGE_SIZE];
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    p.esc_min_us = 1050.0f;
    p.esc_max_us = 1950.0f;
    p.servo_center_us[1] = 1520.0f;
    p.servo_us_per_rad[0] = -400.0f;
    p.servo_min_us[0] = 950.0f;
    p.servo_max_us[1] = 2050.0f;
    p.hover_throttle = 0.47f;
    p.accel_bias_m_s2[2] = 0.12f;
    p.accel_scale[0] = 1.01f;
    p.axis_map[0] = 2;
    p.axis_map[1] = 1;
    image_of(&p, img);
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img, &q), ST3M_PARAMS_OK);
    FW_CHECK(memcmp(&p, &q, sizeof p) == 0);
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_OK);
    FW_CHECK_NEAR(cfg.esc_min_us, 1050.0f, 0.0);
    FW_CHECK_NEAR(cfg.esc_max_us, 1950.0f, 0.0);
    FW_CHECK_NEAR(cfg.servo_center_us[1], 1520.0f, 0.0);
    FW_CHECK_NEAR(cfg.servo_us_per_rad[0], -400.0f, 0.0);
    FW_CHECK_NEAR(cfg.hover_throttle, 0.47f, 0.0);
    /* everything else is the default */
    want = d;
    st3m_params_apply(&p, &want);
    FW_CHECK(config_equal(&cfg, &want));
    FW_CHECK_NEAR(cfg.descent_throttle, d.descent_throttle, 0.0);
    FW_CHECK_EQ_INT(cfg.link_timeout_us, d.link_timeout_us);
    FW_CHECK_EQ_INT(st3m_fw_config_check(&cfg), 0);
}

/* Any one bit flipped anywhere in the image: refused, defaults used. */
static void test_every_bit_flip_falls_back(void)
{
    st3m_fw_config_t d, cfg;
    st3m_params_t p, q;
    uint8_t img[ST3M_PARAMS_IMAGE_SIZE];
    size_t i;
    int bit, refused = 0;
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    p.esc_max_us = 1900.0f;
    image_of(&p, img);
    for (i = 0; i < sizeof img; ++i) {
        for (bit = 0; bit < 8; ++bit) {
            st3m_params_status_t s;
            img[i] = (uint8_t)(img[i] ^ (1u << bit));
            s = st3m_params_load(img, sizeof img, &d, &q, &cfg);
            refused += s != ST3M_PARAMS_OK;
            FW_CHECK(s != ST3M_PARAMS_OK);
            FW_CHECK(config_equal(&cfg, &d));
            FW_CHECK_NEAR(q.esc_max_us, d.esc_max_us, 0.0);
            img[i] = (uint8_t)(img[i] ^ (1u << bit));
        }
    }
    FW_CHECK_EQ_INT(refused, 8 * (int)sizeof img);
    img[20] ^= 0x10u;
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img, &q), ST3M_PARAMS_BAD_CRC);
}

static void test_blank_other_version_length(void)
{
    st3m_fw_config_t d, cfg;
    st3m_params_t p, q;
    uint8_t img[ST3M_PARAMS_IMAGE_SIZE];
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);

    memset(img, 0xFF, sizeof img); /* erased EEPROM */
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_BLANK);
    FW_CHECK(config_equal(&cfg, &d));
    memset(img, 0x00, sizeof img);
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_BLANK);

    image_of(&p, img);
    img[0] = 'X';
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img, &q), ST3M_PARAMS_BAD_MAGIC);

    image_of(&p, img);
    img[4] = 2u; /* a newer firmware's image, intact */
    recrc(img);
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_OTHER_VERSION);
    FW_CHECK(config_equal(&cfg, &d));
    img[4] = 0u;
    recrc(img);
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img, &q), ST3M_PARAMS_OTHER_VERSION);

    image_of(&p, img);
    img[6] = 68u; /* a payload length not v1's */
    recrc(img);
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img, &q), ST3M_PARAMS_BAD_LENGTH);
    image_of(&p, img);
    FW_CHECK_EQ_INT(st3m_params_decode(img, sizeof img - 1u, &q), ST3M_PARAMS_BAD_LENGTH);
    FW_CHECK_EQ_INT(st3m_params_decode(img, 3u, &q), ST3M_PARAMS_BAD_LENGTH);
    FW_CHECK_EQ_INT(st3m_params_decode(img, 0u, &q), ST3M_PARAMS_BAD_LENGTH);
    FW_CHECK(strcmp(st3m_params_status_name(ST3M_PARAMS_OTHER_VERSION), "other-version") == 0);
    FW_CHECK(strcmp(st3m_params_status_name(ST3M_PARAMS_BAD_CRC), "bad-crc") == 0);
}

/* Intact images with unusable values: refused as a whole, defaults used. */
static void test_bad_values(void)
{
    st3m_fw_config_t d, cfg;
    st3m_params_t p, q;
    uint8_t img[ST3M_PARAMS_IMAGE_SIZE];
    st3m_fw_default_config(&d);

    st3m_params_from_config(&d, &p);
    p.esc_max_us = 2400.0f; /* no ESC low time at 400 Hz */
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), ST3M_FW_CONFIG_BAD(esc_max_us));
    image_of(&p, img);
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_BAD_VALUES);
    FW_CHECK(config_equal(&cfg, &d));

    st3m_params_from_config(&d, &p);
    p.servo_center_us[0] = 2200.0f; /* outside its travel */
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), ST3M_FW_CONFIG_BAD(servo_center_us));
    st3m_params_from_config(&d, &p);
    p.hover_throttle = 1.0f;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), ST3M_FW_CONFIG_BAD(hover_throttle));
    st3m_params_from_config(&d, &p);
    p.axis_map[1] = 1; /* x twice */
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 101);
    p.axis_map[1] = 4;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 101);
    p.axis_map[1] = 0;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 101);
    st3m_params_from_config(&d, &p);
    p.accel_bias_m_s2[1] = 3.5f;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 102);
    p.accel_bias_m_s2[1] = NAN;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 102);
    st3m_params_from_config(&d, &p);
    p.accel_scale[2] = NAN;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 103);
    p.accel_scale[2] = 0.5f;
    FW_CHECK_EQ_INT(st3m_params_check(&p, &d), 103);
    image_of(&p, img);
    FW_CHECK_EQ_INT(st3m_params_load(img, sizeof img, &d, &q, &cfg), ST3M_PARAMS_BAD_VALUES);
    FW_CHECK_NEAR(q.accel_scale[2], 1.0f, 0.0); /* the defaults, not the stored values */
}

/* The default mapping is the README's table (chip x forward, y left, z up ->
 * FRD); another mounting and the accelerometer calibration. */
static void test_map_imu(void)
{
    st3m_fw_config_t d;
    st3m_params_t p;
    const float a[3] = {1.0f, 2.0f, 3.0f}, g[3] = {0.1f, 0.2f, 0.3f};
    float ab[3], gb[3];
    st3m_fw_default_config(&d);
    st3m_params_from_config(&d, &p);
    st3m_params_map_imu(&p, a, g, ab, gb);
    FW_CHECK_NEAR(ab[0], 1.0f, 0.0);
    FW_CHECK_NEAR(ab[1], -2.0f, 0.0);
    FW_CHECK_NEAR(ab[2], -3.0f, 0.0);
    FW_CHECK_NEAR(gb[0], 0.1f, 0.0);
    FW_CHECK_NEAR(gb[1], -0.2f, 0.0);
    FW_CHECK_NEAR(gb[2], -0.3f, 0.0);
    /* breakout turned 90 deg: chip y to the nose, chip x to the right */
    p.axis_map[0] = 2;
    p.axis_map[1] = 1;
    p.axis_map[2] = -3;
    p.accel_bias_m_s2[2] = -0.5f;
    p.accel_scale[2] = 1.1f;
    st3m_params_map_imu(&p, a, g, ab, gb);
    FW_CHECK_NEAR(ab[0], 2.0f, 0.0);
    FW_CHECK_NEAR(ab[1], 1.0f, 0.0);
    FW_CHECK_NEAR(ab[2], (-3.0f + 0.5f) * 1.1f, 1e-6);
    FW_CHECK_NEAR(gb[0], 0.2f, 0.0);
    FW_CHECK_NEAR(gb[1], 0.1f, 0.0);
    FW_CHECK_NEAR(gb[2], -0.3f, 0.0);
}

int main(void)
{
    test_layout_known_answers();
    test_round_trip_and_apply();
    test_every_bit_flip_falls_back();
    test_blank_other_version_length();
    test_bad_values();
    test_map_imu();
    return fw_test_finish("test_params");
}
