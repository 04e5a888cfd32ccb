// VL53L1X.h (teensy_api): the members of Pololu's VL53L1X Arduino library
// (pololu/vl53l1x-arduino, VL53L1X.h; PlatformIO lib_deps pololu/VL53L1X) that
// the glue uses. Declarations only, with the library's signatures.
#pragma once

#include <stdint.h>

class VL53L1X {
public:
    enum regAddr : uint16_t { GPIO__TIO_HV_STATUS = 0x0031 };
    enum DistanceMode { Short, Medium, Long, Unknown };
    enum RangeStatus : uint8_t { RangeValid = 0, None = 255 };
    struct RangingData {
        uint16_t range_mm;
        RangeStatus range_status;
        float peak_signal_count_rate_MCPS;
        float ambient_count_rate_MCPS;
    };

    RangingData ranging_data;
    uint8_t last_status;

    VL53L1X();
    bool init(bool io_2v8 = true);
    uint8_t readReg(regAddr reg);
    bool setDistanceMode(DistanceMode mode);
    bool setMeasurementTimingBudget(uint32_t budget_us);
    void startContinuous(uint32_t period_ms);
    uint16_t read(bool blocking = true);
    void setTimeout(uint16_t timeout);
    bool timeoutOccurred();
};
