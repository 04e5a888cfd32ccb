// altsensors.cpp: BMP388 / BMP280 barometer and VL53L1X range finder on Wire (see altsensors.h).
#include "altsensors.h"
#include "i2c.h"

#include <Arduino.h>
#include <VL53L1X.h>
#include <Wire.h>
#include <math.h>

namespace {

enum class Baro : uint8_t { none, bmp388, bmp280 };

constexpr uint32_t kBaroPeriodUs = 40000;  // 25 Hz: BMP388 ODR 25 Hz at x8 oversampling
constexpr uint32_t kRangePeriodUs = 33000; // the VL53L1X's 33 ms timing budget
constexpr uint8_t kRangeAddr = 0x29;

Baro g_baro = Baro::none;
uint8_t g_baro_addr = 0;
double g_c[11];            // compensation coefficients, scaled (BMP388: p1..p11; BMP280: P1..P9)
double g_t[3];             // temperature coefficients (T1..T3), scaled
double g_p_ref = 0.0;      // Pa, the first good reading: altitude 0
uint32_t g_baro_due = 0;
bool g_range = false;
VL53L1X g_tof;
uint32_t g_range_due = 0;
bool g_turn_range = false; // alternate when both are due

uint16_t u16le(const uint8_t *p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
int16_t s16le(const uint8_t *p) { return static_cast<int16_t>(u16le(p)); }

// BMP388: NVM_PAR_T1..P11 at 0x31 (21 bytes), scaled as datasheet section 9.1.
bool bmp388_setup(uint8_t addr)
{
    uint8_t b[21];
    if (!i2c_read_regs(addr, 0x31, b, sizeof b)) {
        return false;
    }
    g_t[0] = u16le(&b[0]) * 256.0;                                  // T1 / 2^-8
    g_t[1] = u16le(&b[2]) / 1073741824.0;                           // T2 / 2^30
    g_t[2] = static_cast<int8_t>(b[4]) / 281474976710656.0;         // T3 / 2^48
    g_c[0] = (s16le(&b[5]) - 16384.0) / 1048576.0;                  // P1
    g_c[1] = (s16le(&b[7]) - 16384.0) / 536870912.0;                // P2
    g_c[2] = static_cast<int8_t>(b[9]) / 4294967296.0;              // P3
    g_c[3] = static_cast<int8_t>(b[10]) / 137438953472.0;           // P4
    g_c[4] = u16le(&b[11]) * 8.0;                                   // P5
    g_c[5] = u16le(&b[13]) / 64.0;                                  // P6
    g_c[6] = static_cast<int8_t>(b[15]) / 256.0;                    // P7
    g_c[7] = static_cast<int8_t>(b[16]) / 32768.0;                  // P8
    g_c[8] = s16le(&b[17]) / 281474976710656.0;                     // P9
    g_c[9] = static_cast<int8_t>(b[19]) / 281474976710656.0;        // P10
    g_c[10] = static_cast<int8_t>(b[20]) / 36893488147419103232.0;  // P11 / 2^65
    return i2c_write_reg(addr, 0x1C, 0x03)     // OSR: pressure x8, temperature x1
           && i2c_write_reg(addr, 0x1D, 0x03)  // ODR 25 Hz
           && i2c_write_reg(addr, 0x1F, 0x04)  // IIR coefficient 3
           && i2c_write_reg(addr, 0x1B, 0x33); // pressure and temperature on, normal mode
}

bool bmp388_read(double *pa)
{
    uint8_t b[6];
    if (!i2c_read_regs(g_baro_addr, 0x04, b, sizeof b)) { // pressure then temperature, 24 bit LE
        return false;
    }
    const double up = static_cast<double>(b[0] | (b[1] << 8) | (static_cast<uint32_t>(b[2]) << 16));
    const double ut = static_cast<double>(b[3] | (b[4] << 8) | (static_cast<uint32_t>(b[5]) << 16));
    const double d = ut - g_t[0];
    const double t = d * g_t[1] + d * d * g_t[2];
    const double o1 = g_c[4] + g_c[5] * t + g_c[6] * t * t + g_c[7] * t * t * t;
    const double o2 = up * (g_c[0] + g_c[1] * t + g_c[2] * t * t + g_c[3] * t * t * t);
    const double o3 = up * up * (g_c[8] + g_c[9] * t) + up * up * up * g_c[10];
    *pa = o1 + o2 + o3;
    return true;
}

// BMP280: dig_T1..dig_P9 at 0x88 (24 bytes, LE), compensation of datasheet section 8.1.
bool bmp280_setup(uint8_t addr)
{
    uint8_t b[24];
    if (!i2c_read_regs(addr, 0x88, b, sizeof b)) {
        return false;
    }
    g_t[0] = u16le(&b[0]);
    g_t[1] = s16le(&b[2]);
    g_t[2] = s16le(&b[4]);
    g_c[0] = u16le(&b[6]);
    for (int i = 1; i < 9; ++i) {
        g_c[i] = s16le(&b[6 + 2 * i]);
    }
    return i2c_write_reg(addr, 0xF5, 0x08)     // standby 0.5 ms, IIR filter 4
           && i2c_write_reg(addr, 0xF4, 0x33); // temperature x1, pressure x8, normal mode
}

bool bmp280_read(double *pa)
{
    uint8_t b[6];
    if (!i2c_read_regs(g_baro_addr, 0xF7, b, sizeof b)) { // pressure then temperature, 20 bit BE
        return false;
    }
    const double adc_p = static_cast<double>((static_cast<uint32_t>(b[0]) << 12) | (b[1] << 4) | (b[2] >> 4));
    const double adc_t = static_cast<double>((static_cast<uint32_t>(b[3]) << 12) | (b[4] << 4) | (b[5] >> 4));
    const double v1 = (adc_t / 16384.0 - g_t[0] / 1024.0) * g_t[1];
    const double x = adc_t / 131072.0 - g_t[0] / 8192.0;
    const double t_fine = v1 + x * x * g_t[2];
    double a = t_fine / 2.0 - 64000.0;
    double c = a * a * g_c[5] / 32768.0 + a * g_c[4] * 2.0;
    c = c / 4.0 + g_c[3] * 65536.0;
    a = (g_c[2] * a * a / 524288.0 + g_c[1] * a) / 524288.0;
    a = (1.0 + a / 32768.0) * g_c[0];
    if (a == 0.0) {
        return false;
    }
    double p = 1048576.0 - adc_p;
    p = (p - c / 4096.0) * 6250.0 / a;
    *pa = p + (g_c[8] * p * p / 2147483648.0 + p * g_c[7] / 32768.0 + g_c[6]) / 16.0;
    return true;
}

void baro_probe()
{
    const uint8_t addrs[2] = {0x76, 0x77};
    for (uint8_t addr : addrs) {
        uint8_t id = 0;
        if (i2c_read_regs(addr, 0x00, &id, 1) && (id == 0x50 || id == 0x60) && bmp388_setup(addr)) {
            g_baro = Baro::bmp388; // BMP388 (0x50) or BMP390 (0x60): chip id at 0x00
            g_baro_addr = addr;
            return;
        }
        if (i2c_read_regs(addr, 0xD0, &id, 1) && id == 0x58 && bmp280_setup(addr)) {
            g_baro = Baro::bmp280;
            g_baro_addr = addr;
            return;
        }
    }
}

void baro_tick(st3m_fw_t *fw, uint32_t now_us)
{
    double pa = 0.0;
    const bool ok = g_baro == Baro::bmp388 ? bmp388_read(&pa) : bmp280_read(&pa);
    const bool sane = ok && pa > 30000.0 && pa < 110000.0; // 9 km up to below the Dead Sea
    if (sane && g_p_ref <= 0.0) {
        g_p_ref = pa;
    }
    // international barometric formula (ICAO standard atmosphere) above the first reading
    const float alt = sane ? static_cast<float>(44330.0 * (1.0 - pow(pa / g_p_ref, 0.190295))) : 0.0f;
    st3m_fw_baro_sample(fw, alt, sane, now_us);
}

void range_tick(st3m_fw_t *fw, uint32_t now_us)
{
    if ((g_tof.readReg(VL53L1X::GPIO__TIO_HV_STATUS) & 0x01) != 0) {
        return; // no new result yet (interrupt active low)
    }
    const uint16_t mm = g_tof.read(false); // data-ready was checked above: never block the 1 kHz loop
    const bool valid = !g_tof.timeoutOccurred() && g_tof.ranging_data.range_status == VL53L1X::RangeValid;
    st3m_fw_range_sample(fw, static_cast<float>(mm) * 0.001f, valid, now_us);
}

} // namespace

void altsensors_begin(st3m_fw_t *fw)
{
    baro_probe();
    g_tof.setTimeout(20);
    Wire.beginTransmission(kRangeAddr);
    if (Wire.endTransmission() == 0 && g_tof.init()) { // ACK at 0x29, then the library's own bring-up
        g_range = g_tof.setDistanceMode(VL53L1X::Long) && g_tof.setMeasurementTimingBudget(33000);
        if (g_range) {
            g_tof.startContinuous(33);
        }
    }
    st3m_fw_alt_present(fw, g_baro != Baro::none, g_range);
}

void altsensors_tick(st3m_fw_t *fw, uint32_t now_us)
{
    const bool baro_due = g_baro != Baro::none && static_cast<int32_t>(now_us - g_baro_due) >= 0;
    const bool range_due = g_range && static_cast<int32_t>(now_us - g_range_due) >= 0;
    if (range_due && (!baro_due || g_turn_range)) {
        g_range_due = now_us + kRangePeriodUs / 4u; // poll at 4x the rate for the result
        range_tick(fw, now_us);
        g_turn_range = false;
    } else if (baro_due) {
        g_baro_due = now_us + kBaroPeriodUs;
        baro_tick(fw, now_us);
        g_turn_range = true;
    }
}
