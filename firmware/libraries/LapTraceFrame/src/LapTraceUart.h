// LapTraceUart: a lean interrupt-driven driver for the ATmega328P's USART0, for sketches
// that stream LapTrace frames at 1 kHz and more.
//
// Why not Arduino's Serial: its write() costs about 130 CPU cycles per byte (a virtual call
// and an atomic block per byte) and its transmit interrupt about 80; at 2000 frames of 25
// bytes per second that alone is 70 % of the CPU. Here a whole frame is copied into the ring
// at once and the interrupt moves one byte in a few dozen cycles. write() never blocks: it
// takes the whole frame or nothing, so the caller decides what waits.
//
// It owns the USART0 interrupts, so a sketch that uses it cannot also use Serial (the link
// fails with "multiple definition of __vector_18"). AVR only; the frame encoder
// (LapTraceFrame.h) is separate and portable.
//
// References: ATmega328P datasheet, Atmel-8271J-AVR-11/2015, section 20 (USART0).

#ifndef LAPTRACE_UART_H
#define LAPTRACE_UART_H

#include <stdint.h>

namespace laptrace {
namespace uart {

// Transmit and receive ring sizes (powers of two; one slot stays free).
const uint8_t kTxRingBytes = 128;
const uint8_t kRxRingBytes = 32;

// 8N1 at `baud`, double speed (U2X0): UBRR0 = F_CPU / (8 baud) - 1, rounded (20.3.2,
// Table 20-1). 250000, 500000 and 1000000 baud are exact at 16 MHz (Table 20-7).
void begin(uint32_t baud);

// Bytes write() would take now.
uint8_t txFree();

// Queues all `n` bytes, or none if they do not fit; returns whether it queued them.
bool write(const uint8_t *bytes, uint8_t n);

// Whether the transmit ring is empty (the last byte may still be on the line).
bool txEmpty();

// Whether a received byte is waiting.
bool rxAvailable();

// The next received byte, or -1 if none.
int16_t read();

// Received bytes dropped because the receive ring was full.
uint16_t rxDropped();

}  // namespace uart
}  // namespace laptrace

#endif  // LAPTRACE_UART_H
