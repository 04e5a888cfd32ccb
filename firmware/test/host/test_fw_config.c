/* test_fw_config.c: st3m_fw_config_check's ESC pulse ceiling. The 400 Hz
 * frame is 2500 us; a pulse that long leaves the ESC no low time, so the
 * ceiling is ST3M_FW_ESC_MAX_PULSE_US (2250 us). */
#include "fw_test.h"
#include "st3m_fw.h"

int main(void)
{
    st3m_fw_config_t c;
    st3m_fw_t fw;
    st3m_fw_default_config(&c);
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    c.esc_max_us = 2250.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    c.esc_max_us = 2251.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(esc_max_us));
    c.esc_max_us = 2500.0f; /* the whole frame: refused */
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), ST3M_FW_CONFIG_BAD(esc_max_us));
    FW_CHECK(!st3m_fw_init(&fw, &c, 0u));
    FW_CHECK_NEAR(fw.cfg.esc_max_us, 2000.0f, 0.0); /* the defaults kept */
    c.esc_protocol = 1u; /* OneShot125: 2250 / 8 = 281 us of a 500 us frame */
    c.esc_max_us = 2250.0f;
    FW_CHECK_EQ_INT(st3m_fw_config_check(&c), 0);
    return fw_test_finish("test_fw_config");
}
