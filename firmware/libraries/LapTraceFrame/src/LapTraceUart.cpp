// LapTraceUart: see LapTraceUart.h. Section numbers: ATmega328P datasheet, Atmel-8271J.
#if defined(__AVR_ATmega328P__) || defined(__AVR_ATmega328__) || defined(__AVR_ATmega168__)

#include "LapTraceUart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

namespace laptrace {
namespace uart {
namespace {

const uint8_t kTxMask = kTxRingBytes - 1;
const uint8_t kRxMask = kRxRingBytes - 1;

uint8_t gTx[kTxRingBytes];
volatile uint8_t gTxHead = 0;  // written by write()
volatile uint8_t gTxTail = 0;  // written by the UDRE interrupt
uint8_t gRx[kRxRingBytes];
volatile uint8_t gRxHead = 0;  // written by the RX interrupt
volatile uint8_t gRxTail = 0;  // written by read()
volatile uint16_t gRxDropped = 0;

}  // namespace

void begin(uint32_t baud) {
  UCSR0A = _BV(U2X0);
  const uint16_t ubrr = static_cast<uint16_t>((F_CPU / 4 / baud - 1) / 2);
  UBRR0H = static_cast<uint8_t>(ubrr >> 8);
  UBRR0L = static_cast<uint8_t>(ubrr);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);               // 8 data bits, no parity, 1 stop (20.11.4)
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);  // UDRIE0 only while there is data
}

uint8_t txFree() {
  return static_cast<uint8_t>((gTxTail - gTxHead - 1) & kTxMask);
}

bool txEmpty() { return gTxHead == gTxTail; }

bool write(const uint8_t *bytes, uint8_t n) {
  if (n > txFree()) return false;
  uint8_t head = gTxHead;
  for (uint8_t i = 0; i < n; i++) {
    gTx[head] = bytes[i];
    head = (head + 1) & kTxMask;
  }
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    gTxHead = head;
    UCSR0B |= _BV(UDRIE0);  // the interrupt clears it again when the ring runs dry
  }
  return true;
}

bool rxAvailable() { return gRxTail != gRxHead; }

int16_t read() {
  const uint8_t tail = gRxTail;
  if (tail == gRxHead) return -1;
  const uint8_t b = gRx[tail];
  gRxTail = (tail + 1) & kRxMask;
  return b;
}

uint16_t rxDropped() {
  uint16_t n;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = gRxDropped; }
  return n;
}

}  // namespace uart
}  // namespace laptrace

using namespace laptrace::uart;

// Data register empty (20.11.2): the next byte; after the last one, stop asking. write()
// sets UDRIE0 again with interrupts off, so a byte queued meanwhile is never stranded.
ISR(USART_UDRE_vect) {
  const uint8_t tail = gTxTail;
  UDR0 = gTx[tail];
  const uint8_t next = (tail + 1) & kTxMask;
  gTxTail = next;
  if (next == gTxHead) UCSR0B &= ~_BV(UDRIE0);
}

// Receive complete: keep the byte if there is room (reading UDR0 clears the flag, 20.7.4).
ISR(USART_RX_vect) {
  const uint8_t b = UDR0;
  const uint8_t next = (gRxHead + 1) & kRxMask;
  if (next == gRxTail) {
    gRxDropped++;
    return;
  }
  gRx[gRxHead] = b;
  gRxHead = next;
}

#endif
