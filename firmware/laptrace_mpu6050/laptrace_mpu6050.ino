// LapTrace firmware for MPU-6050-class IMUs over I2C on an Arduino Uno (ATmega328P,
// 16 MHz): one IMU at address 0x68 (AD0 low) is device 0; a second one at 0x69 (AD0 high),
// for a second instrument, is device 1. Both are found at start-up.
//
// Streams the sensors' own registers in LapTrace Sample frames (PROTOCOL.md, profile 2):
// raw[0..3] accelerometer x, y, z, raw[3..6] gyro x, y, z, at +-4 g and +-500 deg/s, the
// ranges core/src/profile.rs converts.
//
//   Timer1 (CTC) --period start--> stamp + sequence number; a period still pending = overrun
//   loop() --> read each IMU (14 bytes, one I2C burst), encode, queue for the UART;
//              commands; Info and Status
//
// The I2C reads run in loop(), not in the interrupt (Wire needs interrupts of its own). A
// period that comes before the last one was read is an overrun: counted in Status, its
// sequence number skipped so the PC sees the gap too.
//
// Time and bandwidth: one IMU at 1000 Hz is half of a 500000-baud line. Two at 1000 Hz
// do not fit a 1 ms period at any baud: a period's work (two 14-byte bursts, then two
// frames encoded and queued) takes 1.08 ms in simavr (tests/tests/mpu6050_in_simavr.rs),
// whose I2C runs at 1 us per bit, and would take ~1.5 ms at a real 400 kHz (2.5 us per
// bit). So with two IMUs the default rate is 500 Hz, at 500000 or 1000000 baud; the PC
// may ask for more, and the Status then counts the overruns.
//
// Register references: InvenSense "MPU-6000 and MPU-6050 Register Map and Descriptions",
// RM-MPU-6000A-00 rev 4.2 (sections 4.x); timer references: ATmega328P datasheet,
// Atmel-8271J-AVR-11/2015.

#include <LapTraceFrame.h>
#include <LapTraceUart.h>
#include <Wire.h>
#include <avr/sleep.h>
#include <util/atomic.h>

// ---- Build-time settings (override with -D, e.g. `make LAPTRACE_BAUD=1000000`) ----

// 250000, 500000 and 1000000 baud are exact at 16 MHz with U2X (Table 20-7).
#ifndef LAPTRACE_BAUD
#define LAPTRACE_BAUD 500000
#endif

namespace {

const uint8_t kFirmwareVersion[3] = {0, 1, 0};

namespace reg {
const uint8_t kSmplrtDiv = 0x19;    // 4.2
const uint8_t kConfig = 0x1A;       // 4.3
const uint8_t kGyroConfig = 0x1B;   // 4.4
const uint8_t kAccelConfig = 0x1C;  // 4.5
const uint8_t kAccelXoutH = 0x3B;   // 4.17-4.19: accel, temperature, gyro; 14 bytes, big-endian
const uint8_t kPwrMgmt1 = 0x6B;     // 4.28
const uint8_t kWhoAmI = 0x75;       // 4.32
}  // namespace reg

// DEVICE_RESET, then CLKSEL = 1: the PLL on the X gyro, steadier than the internal
// oscillator (4.28).
const uint8_t kPwrMgmt1Reset = 0x80;
const uint8_t kPwrMgmt1PllX = 0x01;
// DLPF_CFG = 1: accelerometer 184 Hz, gyro 188 Hz bandwidth, 1 kHz internal rate (4.3);
// with SMPLRT_DIV = 0 the registers update every 1 ms (4.2).
const uint8_t kConfigDlpf188Hz = 0x01;
const uint8_t kSmplrtDiv1kHz = 0x00;
// FS_SEL = 1: +-500 deg/s, 65.5 LSB/(deg/s) (4.4); AFS_SEL = 1: +-4 g, 8192 LSB/g (4.5).
const uint8_t kGyroConfig500Dps = 0x08;
const uint8_t kAccelConfig4g = 0x08;
// WHO_AM_I of register-compatible parts: MPU-6050 0x68 (whatever AD0 is), MPU-6500 0x70,
// MPU-9250 0x71, MPU-9255 0x73.
const uint8_t kKnownWhoAmI[] = {0x68, 0x70, 0x71, 0x73};

const uint8_t kMaxImus = 2;
const uint8_t kImuAddress[kMaxImus] = {0x68, 0x69};  // device ids 0 and 1

// The sensors update their registers at 1 kHz: faster would read the same values twice.
const uint16_t kMinRateHz = 50;
const uint16_t kMaxRateHz = 1000;
const uint8_t kTimer1TicksPerUs = 2;  // clk/8

const uint32_t kI2cClockHz = 400000;  // fast mode, which the MPU-6050 supports
const uint32_t kI2cTimeoutUs = 3000;  // a stuck bus costs a period, not the board
const uint16_t kStatusPeriodMs = 1000;
const uint16_t kOverrunReportMs = 100;
const uint16_t kProbePeriodMs = 1000;  // while no IMU answers

// Shared with Timer1's interrupt.
volatile bool gPeriodPending = false;
volatile uint16_t gPendingSeq = 0;
volatile uint32_t gPendingTUs = 0;
volatile uint16_t gNextSeq = 0;
volatile uint32_t gOverruns = 0;

// loop() only.
bool gPresent[kMaxImus] = {false, false};
uint8_t gImuCount = 0;
uint16_t gRateHz = 0;
bool gStreaming = false;
bool gInfoPending = false;
bool gStatusPending = false;
uint32_t gReportedOverruns = 0;
uint32_t gLastStatusMs = 0;
uint32_t gLastProbeMs = 0;
laptrace::CommandParser gParser;

// ---- Period timing (interrupt) ----

// In CTC mode TCNT1 restarts at 0 on the compare match (15.9.2): it holds the ticks since
// the period began, which takes the interrupt latency out of the timestamp.
ISR(TIMER1_COMPA_vect) {
  const uint16_t lateTicks = TCNT1;
  const uint32_t tUs = micros() - lateTicks / kTimer1TicksPerUs;
  const uint16_t seq = gNextSeq++;
  if (gPeriodPending) {
    gOverruns++;  // loop() has not read the last period yet: this one is lost
    return;
  }
  gPendingSeq = seq;
  gPendingTUs = tUs;
  gPeriodPending = true;
}

// Timer1 in CTC mode 4 (WGM12, TOP = OCR1A, Table 15-5) at clk/8 (CS11, Table 15-6).
void configureRate(uint16_t rateHz) {
  TCCR1A = 0;
  TCCR1B = _BV(WGM12) | _BV(CS11);
  OCR1A = static_cast<uint16_t>(F_CPU / 8 / rateHz - 1);
  gRateHz = rateHz;
}

void startSampling() {
  TCNT1 = 0;
  TIFR1 = _BV(OCF1A);
  TIMSK1 |= _BV(OCIE1A);
}

void stopSampling() {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    TIMSK1 &= ~_BV(OCIE1A);
    if (gPeriodPending) {  // not read yet: drop it and use its number again
      gPeriodPending = false;
      gNextSeq = gPendingSeq;
    }
  }
}

// ---- The IMUs (I2C) ----

bool writeRegister(uint8_t address, uint8_t reg, uint8_t value) {
  Wire.beginTransmission(address);
  Wire.write(reg);
  Wire.write(value);
  return Wire.endTransmission() == 0;
}

// Reads `n` registers from `reg` on in one burst (the MPU auto-increments the address).
bool readRegisters(uint8_t address, uint8_t reg, uint8_t *out, uint8_t n) {
  Wire.beginTransmission(address);
  Wire.write(reg);
  if (Wire.endTransmission(false) != 0) return false;  // repeated start, keep the bus
  if (Wire.requestFrom(address, n) != n) return false;
  for (uint8_t i = 0; i < n; i++) out[i] = Wire.read();
  return true;
}

bool knownWhoAmI(uint8_t id) {
  for (uint8_t i = 0; i < sizeof(kKnownWhoAmI); i++) {
    if (kKnownWhoAmI[i] == id) return true;
  }
  return false;
}

// Resets and configures the IMU at `address`; false if none answers there.
bool setUpImu(uint8_t address) {
  uint8_t id = 0;
  if (!readRegisters(address, reg::kWhoAmI, &id, 1) || !knownWhoAmI(id)) return false;
  if (!writeRegister(address, reg::kPwrMgmt1, kPwrMgmt1Reset)) return false;
  delay(100);  // the reset takes up to 100 ms
  return writeRegister(address, reg::kPwrMgmt1, kPwrMgmt1PllX) &&
         writeRegister(address, reg::kSmplrtDiv, kSmplrtDiv1kHz) &&
         writeRegister(address, reg::kConfig, kConfigDlpf188Hz) &&
         writeRegister(address, reg::kGyroConfig, kGyroConfig500Dps) &&
         writeRegister(address, reg::kAccelConfig, kAccelConfig4g);
}

// Accelerometer x, y, z and gyro x, y, z; the temperature in between is skipped.
bool readImu(uint8_t address, int16_t raw[6]) {
  uint8_t b[14];
  if (!readRegisters(address, reg::kAccelXoutH, b, sizeof(b))) return false;
  for (uint8_t i = 0; i < 3; i++) {
    raw[i] = static_cast<int16_t>((b[2 * i] << 8) | b[2 * i + 1]);
    raw[3 + i] = static_cast<int16_t>((b[8 + 2 * i] << 8) | b[9 + 2 * i]);
  }
  return true;
}

// Two IMUs at 1000 Hz need more than a 1 ms period holds (see the top of this file).
uint16_t startupRateHz() {
#ifdef LAPTRACE_RATE_HZ
  return LAPTRACE_RATE_HZ;
#else
  return gImuCount == 2 ? 500 : 1000;
#endif
}

void probeImus() {
  gImuCount = 0;
  for (uint8_t d = 0; d < kMaxImus; d++) {
    gPresent[d] = setUpImu(kImuAddress[d]);
    gImuCount += gPresent[d] ? 1 : 0;
  }
  gLastProbeMs = millis();
}

// ---- Serial side ----

void handleCommand(uint8_t code, uint16_t arg) {
  switch (code) {
    case laptrace::kCommandStart:
      if (!gStreaming && gImuCount > 0) {
        startSampling();
        gStreaming = true;
      }
      gStatusPending = true;
      break;
    case laptrace::kCommandStop:
      stopSampling();
      gStreaming = false;
      gStatusPending = true;
      break;
    case laptrace::kCommandSetRate:
      if (arg >= kMinRateHz && arg <= kMaxRateHz) {
        stopSampling();
        configureRate(arg);
        if (gStreaming) startSampling();
      }
      gInfoPending = true;  // the Info shows the rate in effect, changed or not
      break;
    case laptrace::kCommandRequestInfo:
      gInfoPending = true;
      break;
  }
}

uint32_t overruns() {
  uint32_t n;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = gOverruns; }
  return n;
}

// Waiting for room is fine here: sampling time comes from Timer1, and a wait that makes
// loop() miss a period shows up as an overrun.
void send(const uint8_t *frame, uint8_t len) {
  while (!laptrace::uart::write(frame, len)) {
  }
}

void sendInfo() {
  uint8_t buf[laptrace::kMaxWireLen];
  for (uint8_t d = 0; d < kMaxImus; d++) {
    if (!gPresent[d]) continue;
    laptrace::Info info;
    info.deviceId = d;
    memcpy(info.firmwareVersion, kFirmwareVersion, 3);
    info.profile = laptrace::kProfileMpu6050;
    info.sampleRateHz = gRateHz;
    info.adcRefMv = 0;
    info.adcBits = 16;
    info.oversampling = 1;
    send(buf, laptrace::encodeInfo(buf, info));
  }
}

// One Status per IMU (the periods are shared, so are the overruns); with no IMU, one for
// device 0 saying "not streaming", so the PC still sees the board alive.
void sendStatus() {
  uint8_t buf[laptrace::kMaxWireLen];
  gReportedOverruns = overruns();
  for (uint8_t d = 0; d < kMaxImus; d++) {
    if (!gPresent[d] && !(d == 0 && gImuCount == 0)) continue;
    send(buf, laptrace::encodeStatus(buf, d, gReportedOverruns, gStreaming));
  }
  gLastStatusMs = millis();
  gStatusPending = false;
}

bool statusDue() {
  if (gStatusPending) return true;
  const uint32_t sinceMs = millis() - gLastStatusMs;
  if ((gStreaming || gImuCount == 0) && sinceMs >= kStatusPeriodMs) return true;
  return overruns() != gReportedOverruns && sinceMs >= kOverrunReportMs;
}

void readAndSendPeriod() {
  uint16_t seq;
  uint32_t tUs;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    seq = gPendingSeq;
    tUs = gPendingTUs;
  }
  int16_t raw[kMaxImus][6];
  bool ok[kMaxImus];
  for (uint8_t d = 0; d < kMaxImus; d++) {
    // A failed read sends nothing for that device: the PC sees the gap in its sequence.
    ok[d] = gPresent[d] && readImu(kImuAddress[d], raw[d]);
  }
  // The next period may start now: the registers are read, only the sending remains.
  gPeriodPending = false;
  uint8_t buf[laptrace::kSampleWireLen];
  for (uint8_t d = 0; d < kMaxImus; d++) {
    if (ok[d]) send(buf, laptrace::encodeSample(buf, d, seq, tUs, raw[d]));
  }
}

void sleepUntilInterrupt() {
  cli();
  if (!gPeriodPending && !laptrace::uart::rxAvailable()) {
    sleep_enable();
    sei();  // the instruction after SEI runs before any pending interrupt (7.7)
    sleep_cpu();
    sleep_disable();
  }
  sei();
}

}  // namespace

void setup() {
  laptrace::uart::begin(LAPTRACE_BAUD);
  Wire.begin();
  Wire.setClock(kI2cClockHz);
  Wire.setWireTimeout(kI2cTimeoutUs, true);
  set_sleep_mode(SLEEP_MODE_IDLE);
  delay(100);  // the MPU-6050 needs ~30 ms after power-up before it answers
  probeImus();
  configureRate(startupRateHz());
  gInfoPending = true;
  gStatusPending = true;
  if (gImuCount > 0) {
    gStreaming = true;
    startSampling();
  }
}

void loop() {
  for (int16_t b; (b = laptrace::uart::read()) >= 0;) {
    if (gParser.feed(static_cast<uint8_t>(b))) handleCommand(gParser.code(), gParser.arg());
  }
  if (gImuCount == 0 && millis() - gLastProbeMs >= kProbePeriodMs) {
    probeImus();  // plugged in late? once found, streaming starts
    if (gImuCount > 0) {
      configureRate(startupRateHz());
      gInfoPending = true;
      gStreaming = true;
      gStatusPending = true;
      startSampling();
    }
  }
  if (gInfoPending) {
    sendInfo();
    gInfoPending = false;
  }
  if (statusDue()) sendStatus();
  if (gPeriodPending) readAndSendPeriod();
  sleepUntilInterrupt();
}
