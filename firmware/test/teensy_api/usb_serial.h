// usb_serial.h (teensy_api): the members of teensy4/usb_serial.h's usb_serial_class
// (Serial, USB_SERIAL build) the glue uses. Declarations only.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "Stream.h"

extern "C" {
int usb_serial_available(void);
int usb_serial_getchar(void);
int usb_serial_peekchar(void);
int usb_serial_putchar(uint8_t c);
int usb_serial_write(const void *buffer, uint32_t size);
// Free transmit space: the core counts whole transfer buffers not in flight
// (not bytes), excluding the one being filled.
int usb_serial_write_buffer_free(void);
}

class usb_serial_class : public Stream {
public:
    constexpr usb_serial_class() {}
    void begin(long) {}
    virtual int available() { return usb_serial_available(); }
    virtual int read() { return usb_serial_getchar(); }
    virtual int peek() { return usb_serial_peekchar(); }
    virtual size_t write(uint8_t c) { return usb_serial_putchar(c); }
    virtual size_t write(const uint8_t *buffer, size_t size) { return usb_serial_write(buffer, size); }
    virtual int availableForWrite() { return usb_serial_write_buffer_free(); }
    using Print::write;
};

extern usb_serial_class Serial;
