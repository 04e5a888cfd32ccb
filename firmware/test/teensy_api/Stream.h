// Stream.h (teensy_api): the Print / Stream members the glue reaches through
// Serial, Serial1 and Wire (teensy4/Print.h, teensy4/Stream.h).
#pragma once

#include <stddef.h>
#include <stdint.h>

class Print {
public:
    constexpr Print() : write_error(0) {}
    virtual size_t write(uint8_t b) = 0;
    virtual size_t write(const uint8_t *buffer, size_t size);
    virtual int availableForWrite(void) { return 0; }
    virtual void flush() {}

private:
    char write_error;
};

class Stream : public Print {
public:
    constexpr Stream() : _timeout(1000), read_error(0) {}
    virtual int available() = 0;
    virtual int read() = 0;
    virtual int peek() = 0;

protected:
    unsigned long _timeout;

private:
    char read_error;
};
