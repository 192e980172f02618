// LapTrace firmware for the seed report's analog IMU: SparkFun 6DOF Razor (product 9431):
// ADXL335 accelerometer, LPR530AL pitch/roll gyro and LY530ALH yaw gyro at their 4X
// outputs, on an Arduino Uno or Duemilanove (ATmega328P, 16 MHz), AREF wired to 3.3 V.
//
// It streams raw ADC counts of A0..A5 in LapTrace Sample frames (PROTOCOL.md) and nothing
// else: the PC does all the maths, so the raw record is never lost.
//
//   Timer1 (CTC), 4^n ticks per sample period
//     each tick --> ADC, by interrupt: one read of A0..A5 (a "burst", ~100 us), summed
//     after 4^n bursts: one finished sample --> 8-slot ring
//   loop()  <-- encode, queue for the UART (LapTraceUart); commands; Info and Status
//
// The 4^n reads of a channel are spread evenly over the period (oversampling at 4^n times
// the sample rate, Atmel AVR121), so the sum averages the whole period, not 64 us of it.
//
// Sampling never waits for the serial line: a period that finds the ADC still busy or the
// ring full is an overrun. It is counted (Status) and its sequence number is skipped, so the
// PC sees the gap too. Nothing is hidden.
//
// Datasheet references are to the ATmega328P datasheet, Atmel-8271J-AVR-11/2015.

#include <LapTraceFrame.h>
#include <LapTraceUart.h>
#include <avr/sleep.h>
#include <util/atomic.h>

// ---- Build-time settings (override with -D, e.g. `make LAPTRACE_BAUD=1000000`) ----

// 250000, 500000 and 1000000 baud are exact at 16 MHz with U2X (Table 20-7: UBRR 7/3/1,
// 0.0 % error); 115200 is not. At 1000 Hz a 500000-baud line is half busy.
#ifndef LAPTRACE_BAUD
#define LAPTRACE_BAUD 500000
#endif
// The voltage on AREF in mV. The seed board feeds it from the Arduino's 3.3 V pin;
// measure yours and put the value here for the best absolute accuracy.
#ifndef LAPTRACE_AREF_MV
#define LAPTRACE_AREF_MV 3300
#endif
// Sample rate at power-up; the PC can change it (Command 3).
#ifndef LAPTRACE_RATE_HZ
#define LAPTRACE_RATE_HZ 1000
#endif

namespace {

const uint8_t kFirmwareVersion[3] = {0, 1, 0};
const uint8_t kDeviceId = 0;

// Raw channel i is ADC input Ai (PROTOCOL.md, seed report Figure 14 / Appendix B):
// A0 gyro Y out, A1 gyro X out, A2 yaw gyro, A3 acc Z, A4 acc Y, A5 acc X.
const uint8_t kChannels = 6;

// Rates the PC may ask for. Timer1 at clk/8 counts 0.5 us ticks; its period,
// 2 MHz / (rate * 4^n), fits OCR1A's 16 bits across the range (2500 at 50 Hz, 200 at 10 kHz).
const uint16_t kMinRateHz = 50;
const uint16_t kMaxRateHz = 10000;
const uint8_t kTimer1TicksPerUs = 2;

// ADC clock 16 MHz / 16 = 1 MHz (ADPS = 100, Table 24-5): 13 ADC clocks = 13 us per
// conversion (24.4), about 16 us with the ADC interrupt, so a burst of six reads takes
// ~100 us. The datasheet promises full 10-bit accuracy only up to 200 kHz; at 1 MHz
// linearity suffers somewhat, the price of 24 reads per millisecond.
// Oversampling (Atmel AVR121): sum 4^n reads and shift right by n for 10 + n bits. The
// largest n (up to kMaxShift) that keeps the bursts at or below kMaxBurstsPerS is used,
// so the ADC is never more than ~40 % busy: 1000 Hz -> n = 1 (4 reads, 11 bits);
// 250 Hz -> n = 2 (16 reads, 12 bits); above 1000 Hz single reads (10 bits).
const uint8_t kMaxShift = 2;
const uint16_t kMaxBurstsPerS = 4000;

// REFS1:0 = 00: external AREF, internal reference off (Table 24-3). Never select another
// reference while 3.3 V is wired to AREF: that would short it to the internal one (24.9.1).
const uint8_t kAdmuxAref = 0;
// ADEN | ADIE | ADPS2 (24.9.2): ADC on, interrupt on completion, prescaler 16.
const uint8_t kAdcsra = _BV(ADEN) | _BV(ADIE) | _BV(ADPS2);

// Finished samples waiting for the serial line (power of two).
const uint8_t kRingSlots = 8;
const uint8_t kRingMask = kRingSlots - 1;

const uint16_t kStatusPeriodMs = 1000;
// A new overrun is reported this soon, but no more often.
const uint16_t kOverrunReportMs = 100;

struct Slot {
  uint16_t seq;
  uint32_t tUs;
  int16_t raw[kChannels];
};

// Shared with the interrupts.
volatile Slot gRing[kRingSlots];
volatile uint8_t gRingHead = 0;  // next slot the ADC fills (interrupts only)
volatile uint8_t gRingTail = 0;  // next slot loop() sends (loop only)
volatile bool gConverting = false;  // a burst is running
volatile bool gPeriodLost = false;  // this period's sample is abandoned (overrun or stop)
volatile uint8_t gTick = 0;         // Timer1 ticks into the period
volatile uint8_t gBursts = 0;       // bursts finished in the period
volatile uint8_t gChannel = 0;
volatile uint16_t gSum[kChannels];  // at most 16 x 1023
volatile uint16_t gNextSeq = 0;
volatile uint32_t gOverruns = 0;
// Set by configureRate() while no conversion runs.
volatile uint8_t gShift = 0;
volatile uint8_t gReadsPerChannel = 1;

// loop() only.
uint16_t gRateHz = 0;
uint16_t gPendingRateHz = 0;  // a rate change waiting for the ring to drain
bool gStreaming = false;
bool gInfoPending = false;
bool gStatusPending = false;
uint32_t gReportedOverruns = 0;
uint32_t gLastStatusMs = 0;
laptrace::CommandParser gParser;

// ---- Sampling (interrupts) ----

// Starts a sample period: stamps it and reserves its ring slot. In CTC mode TCNT1 restarts
// at 0 on the compare match (15.9.2), so it holds the ticks since the period began:
// subtracting them takes this interrupt's latency (other interrupts first) out of the
// timestamp.
inline void startPeriod() {
  const uint16_t lateTicks = TCNT1;
  const uint32_t tUs = micros() - lateTicks / kTimer1TicksPerUs;
  const uint16_t seq = gNextSeq++;
  const uint8_t next = (gRingHead + 1) & kRingMask;
  gPeriodLost = gConverting || next == gRingTail;
  if (gPeriodLost) {
    gOverruns++;  // this period is lost; its seq is skipped so the PC sees the gap
    return;
  }
  volatile Slot &slot = gRing[gRingHead];
  slot.seq = seq;
  slot.tUs = tUs;
  gBursts = 0;
  for (uint8_t ch = 0; ch < kChannels; ch++) gSum[ch] = 0;
}

ISR(TIMER1_COMPA_vect) {
  if (gTick == 0) startPeriod();
  if (++gTick == gReadsPerChannel) gTick = 0;
  if (gPeriodLost) return;
  if (gConverting) {  // the last burst is not done: this period cannot be completed
    gPeriodLost = true;
    gOverruns++;
    return;
  }
  gConverting = true;
  gChannel = 0;
  ADMUX = kAdmuxAref | 0;
  ADCSRA = kAdcsra | _BV(ADSC);
}

// One conversion done: add it to its channel and start the next channel's; after A5 the
// burst is over, and after the period's last burst the sample is complete.
// ADC must be read before ADMUX changes.
ISR(ADC_vect) {
  gSum[gChannel] += ADC;
  if (++gChannel < kChannels) {
    ADMUX = kAdmuxAref | gChannel;
    ADCSRA = kAdcsra | _BV(ADSC);
    return;
  }
  gConverting = false;
  if (gPeriodLost || ++gBursts < gReadsPerChannel) return;
  volatile Slot &slot = gRing[gRingHead];
  for (uint8_t ch = 0; ch < kChannels; ch++) {
    slot.raw[ch] = static_cast<int16_t>(gSum[ch] >> gShift);
  }
  gRingHead = (gRingHead + 1) & kRingMask;
}

// ---- Configuration (loop, with sampling stopped) ----

uint8_t shiftForRate(uint16_t rateHz) {
  uint8_t n = kMaxShift;
  while (n > 0 && uint32_t(rateHz) << (2 * n) > kMaxBurstsPerS) n--;
  return n;
}

void startSampling() {
  gTick = 0;
  TCNT1 = 0;
  TIFR1 = _BV(OCF1A);  // drop a match that came while stopped
  TIMSK1 |= _BV(OCIE1A);
}

// A period cut short by a stop was not lost to an overrun: it is abandoned and its
// sequence number is used again, so the PC sees no gap across stop and start.
void stopSampling() {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    TIMSK1 &= ~_BV(OCIE1A);
    if (gTick != 0 && !gPeriodLost) {
      gPeriodLost = true;
      gNextSeq--;
    }
  }
}

// Timer1 in CTC mode 4 (WGM12, TOP = OCR1A, Table 15-5) at clk/8 (CS11, Table 15-6),
// 4^n ticks per period: f = 16 MHz / (8 * (1 + OCR1A)), exact when the tick rate divides
// 2 MHz (1000 Hz x 4, 250 Hz x 16, 2000 Hz).
void configureRate(uint16_t rateHz) {
  gShift = shiftForRate(rateHz);
  gReadsPerChannel = 1 << (2 * gShift);
  gRateHz = rateHz;
  TCCR1A = 0;
  TCCR1B = _BV(WGM12) | _BV(CS11);
  OCR1A = static_cast<uint16_t>(F_CPU / 8 / (uint32_t(rateHz) * gReadsPerChannel) - 1);
}

// ---- Serial side (loop) ----

void handleCommand(uint8_t code, uint16_t arg) {
  switch (code) {
    case laptrace::kCommandStart:
      if (!gStreaming && gPendingRateHz == 0) startSampling();
      gStreaming = true;
      gStatusPending = true;
      break;
    case laptrace::kCommandStop:
      stopSampling();
      gStreaming = false;
      gStatusPending = true;
      break;
    case laptrace::kCommandSetRate:
      if (arg >= kMinRateHz && arg <= kMaxRateHz) {
        // Samples already taken keep their oversampling: send them all before the Info
        // that announces the new settings (applyPendingRate).
        stopSampling();
        gPendingRateHz = arg;
      } else {
        gInfoPending = true;  // refused: the Info shows the rate still in effect
      }
      break;
    case laptrace::kCommandRequestInfo:
      gInfoPending = true;
      break;
  }
}

bool ringEmpty() { return gRingTail == gRingHead; }

void applyPendingRate() {
  if (gPendingRateHz == 0 || gConverting || !ringEmpty()) return;
  configureRate(gPendingRateHz);
  gPendingRateHz = 0;
  gInfoPending = true;
  if (gStreaming) startSampling();
}

uint32_t overruns() {
  uint32_t n;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = gOverruns; }
  return n;
}

bool statusDue() {
  if (gStatusPending) return true;
  const uint32_t sinceMs = millis() - gLastStatusMs;
  if (gStreaming && sinceMs >= kStatusPeriodMs) return true;
  return overruns() != gReportedOverruns && sinceMs >= kOverrunReportMs;
}

// Info and Status go before samples, so a new Info always precedes the samples it describes.
void sendControl() {
  uint8_t buf[laptrace::kMaxWireLen];
  if (gInfoPending && laptrace::uart::txFree() >= laptrace::kInfoWireLen) {
    laptrace::Info info;
    info.deviceId = kDeviceId;
    memcpy(info.firmwareVersion, kFirmwareVersion, 3);
    info.profile = laptrace::kProfileSeedAnalog;
    info.sampleRateHz = gRateHz;
    info.adcRefMv = LAPTRACE_AREF_MV;
    info.adcBits = 10 + gShift;
    info.oversampling = gReadsPerChannel;
    laptrace::uart::write(buf, laptrace::encodeInfo(buf, info));
    gInfoPending = false;
  }
  if (statusDue() && laptrace::uart::txFree() >= laptrace::kStatusWireLen) {
    gReportedOverruns = overruns();
    laptrace::uart::write(buf,
                          laptrace::encodeStatus(buf, kDeviceId, gReportedOverruns, gStreaming));
    gLastStatusMs = millis();
    gStatusPending = false;
  }
}

// Sends at most one sample, so Info and Status get their turn in between even when the
// samples never stop coming; returns whether it sent one.
bool sendSample() {
  if (gInfoPending || ringEmpty() || laptrace::uart::txFree() < laptrace::kSampleWireLen) {
    return false;
  }
  // The interrupts only write gRing[gRingHead], never the tail slot while it is full.
  const volatile Slot &slot = gRing[gRingTail];
  int16_t raw[kChannels];
  for (uint8_t i = 0; i < kChannels; i++) raw[i] = slot.raw[i];
  uint8_t buf[laptrace::kSampleWireLen];
  laptrace::uart::write(buf, laptrace::encodeSample(buf, kDeviceId, slot.seq, slot.tUs, raw));
  gRingTail = (gRingTail + 1) & kRingMask;
  return true;
}

// Idle sleep (9.5) keeps the timers, ADC and USART running and wakes on any of their
// interrupts. Only a finished sample needs an immediate wake-up, and it cannot be lost:
// the check runs with interrupts off, and `sei; sleep` executes the SLEEP before any
// pending interrupt (7.7). Anything else (a command byte, room in the transmit ring, the
// Status timer) comes with an interrupt of its own (RX, UDRE, Timer0 every 1.024 ms).
// Interrupts stay off here for a few cycles only, so the ADC chain is not held up.
void sleepUnlessSampleReady(uint8_t seenHead) {
  cli();
  if (gRingHead == seenHead) {
    sleep_enable();
    sei();
    sleep_cpu();
    sleep_disable();
  }
  sei();
}

}  // namespace

void setup() {
  laptrace::uart::begin(LAPTRACE_BAUD);
  DIDR0 = 0x3F;  // A0..A5 digital input buffers off: less noise and current (24.9.5)
  ADMUX = kAdmuxAref;
  ADCSRA = kAdcsra;
  set_sleep_mode(SLEEP_MODE_IDLE);
  configureRate(LAPTRACE_RATE_HZ);
  gInfoPending = true;
  gStreaming = true;
  gStatusPending = true;
  startSampling();
}

void loop() {
  const uint8_t seenHead = gRingHead;
  for (int16_t b; (b = laptrace::uart::read()) >= 0;) {
    if (gParser.feed(static_cast<uint8_t>(b))) handleCommand(gParser.code(), gParser.arg());
  }
  applyPendingRate();
  sendControl();
  if (!sendSample() && !laptrace::uart::rxAvailable()) sleepUnlessSampleReady(seenHead);
}
