// LapTraceFrame: the LapTrace wire protocol, version 1, for Arduino sketches.
//
// Mirrors core/src/protocol/ byte for byte (PROTOCOL.md at the repository root is the
// specification; tests/tests/firmware_in_simavr.rs checks the two against each other).
// A frame is `version, type, payload..., crc16 (LE)`, COBS-encoded, then one 0x00.
//
// Header-only on purpose: an Arduino library needs no .cpp, and the same file compiles
// natively with g++ for the byte-for-byte test (the CRC then uses the C equivalent of
// avr-libc's _crc_xmodem_update, printed in avr-libc's <util/crc16.h> documentation).
//
// Nothing here allocates; the encoders write into a caller's buffer of kMaxWireLen bytes.

#ifndef LAPTRACE_FRAME_H
#define LAPTRACE_FRAME_H

#include <stdint.h>
#include <string.h>

#if defined(__AVR__)
#include <util/crc16.h>
#endif

namespace laptrace {

const uint8_t kProtocolVersion = 1;

// Message types (second byte of a frame).
const uint8_t kTypeSample = 0x01;
const uint8_t kTypeInfo = 0x02;
const uint8_t kTypeStatus = 0x03;
const uint8_t kTypeCommand = 0x10;

// Sensor profiles (Info.profile).
const uint8_t kProfileSeedAnalog = 1;
const uint8_t kProfileMpu6050 = 2;

// Command codes (Command.code).
const uint8_t kCommandStart = 1;
const uint8_t kCommandStop = 2;
const uint8_t kCommandSetRate = 3;
const uint8_t kCommandRequestInfo = 4;

// Bytes on the wire: header 2 + payload + CRC 2 + one COBS code byte + delimiter.
const uint8_t kSampleWireLen = 25;
const uint8_t kInfoWireLen = 17;
const uint8_t kStatusWireLen = 12;
const uint8_t kCommandWireLen = 9;
const uint8_t kMaxWireLen = kSampleWireLen;

// CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF, unreflected, no final XOR). avr-libc's
// _crc_xmodem_update is this polynomial unreflected; started at 0xFFFF it matches.
const uint16_t kCrcInit = 0xFFFF;

inline uint16_t crcUpdate(uint16_t crc, uint8_t data) {
#if defined(__AVR__)
  return _crc_xmodem_update(crc, data);
#else
  crc = crc ^ (static_cast<uint16_t>(data) << 8);
  for (uint8_t i = 0; i < 8; i++) {
    crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                         : static_cast<uint16_t>(crc << 1);
  }
  return crc;
#endif
}

// Longest frame before COBS: header, the Sample payload, CRC.
const uint8_t kMaxFrameLen = kSampleWireLen - 2;

// COBS (Cheshire & Baker, IEEE/ACM ToN 7(2), 1999): copies `n` bytes from `in` to `out`
// with every 0x00 removed, then appends the 0x00 delimiter; returns the bytes written
// (n + 2 for frames shorter than 254 bytes).
inline uint8_t cobsEncode(const uint8_t *in, uint8_t n, uint8_t *out) {
  uint8_t codeAt = 0;
  uint8_t len = 1;
  uint8_t code = 1;
  for (uint8_t i = 0; i < n; i++) {
    if (in[i] != 0) {
      out[len++] = in[i];
      if (++code != 0xFF) continue;  // never for our frames; kept exact
    }
    out[codeAt] = code;
    codeAt = len++;
    code = 1;
  }
  out[codeAt] = code;
  out[len++] = 0x00;
  return len;
}

// Builds one frame the way core's encode() does: header and payload into a buffer, then
// finish() appends the CRC and writes the COBS-encoded frame with its delimiter.
// (Three plain passes over 23 bytes cost about half the cycles of stuffing byte by byte.)
class FrameBuilder {
 public:
  explicit FrameBuilder(uint8_t type) : len_(2) {
    body_[0] = kProtocolVersion;
    body_[1] = type;
  }

  void put(uint8_t b) { body_[len_++] = b; }
  void putU16(uint16_t v) {
    put(static_cast<uint8_t>(v));
    put(static_cast<uint8_t>(v >> 8));
  }
  void putU32(uint32_t v) {
    putU16(static_cast<uint16_t>(v));
    putU16(static_cast<uint16_t>(v >> 16));
  }

  // Writes the wire frame to `out` (kMaxWireLen bytes); returns its length.
  uint8_t finish(uint8_t *out) {
    uint16_t crc = kCrcInit;
    for (uint8_t i = 0; i < len_; i++) crc = crcUpdate(crc, body_[i]);
    put(static_cast<uint8_t>(crc));
    put(static_cast<uint8_t>(crc >> 8));
    return cobsEncode(body_, len_, out);
  }

 private:
  uint8_t body_[kMaxFrameLen];
  uint8_t len_;
};

// PROTOCOL.md "Sample": six raw channels in the device's channel order.
inline uint8_t encodeSample(uint8_t *out, uint8_t deviceId, uint16_t seq, uint32_t tUs,
                            const int16_t raw[6]) {
  FrameBuilder w(kTypeSample);
  w.put(deviceId);
  w.putU16(seq);
  w.putU32(tUs);
  for (uint8_t i = 0; i < 6; i++) w.putU16(static_cast<uint16_t>(raw[i]));
  return w.finish(out);
}

// PROTOCOL.md "Info": what the device is.
struct Info {
  uint8_t deviceId;
  uint8_t firmwareVersion[3];
  uint8_t profile;
  uint16_t sampleRateHz;
  uint16_t adcRefMv;    // 0 for digital sensors
  uint8_t adcBits;      // effective bits of a raw value
  uint8_t oversampling; // ADC reads summed into each raw value
};

inline uint8_t encodeInfo(uint8_t *out, const Info &info) {
  FrameBuilder w(kTypeInfo);
  w.put(info.deviceId);
  for (uint8_t i = 0; i < 3; i++) w.put(info.firmwareVersion[i]);
  w.put(info.profile);
  w.putU16(info.sampleRateHz);
  w.putU16(info.adcRefMv);
  w.put(info.adcBits);
  w.put(info.oversampling);
  return w.finish(out);
}

// PROTOCOL.md "Status": the overrun count is never reset, so no loss can hide.
inline uint8_t encodeStatus(uint8_t *out, uint8_t deviceId, uint32_t overruns,
                            bool streaming) {
  FrameBuilder w(kTypeStatus);
  w.put(deviceId);
  w.putU32(overruns);
  w.put(streaming ? 1 : 0);
  return w.finish(out);
}

// PROTOCOL.md "Command" (PC -> device); here for tests and for boards that drive others.
inline uint8_t encodeCommand(uint8_t *out, uint8_t code, uint16_t arg) {
  FrameBuilder w(kTypeCommand);
  w.put(code);
  w.putU16(arg);
  return w.finish(out);
}

// Collects bytes from the PC and yields each intact Command frame. Anything else (a torn
// frame, a bad CRC, another type or length, an unknown code) is dropped up to the next
// 0x00 and counted in rejected(), the same rules as core's decoder.
class CommandParser {
 public:
  CommandParser() : len_(0), overflowed_(false), rejected_(0), code_(0), arg_(0) {}

  // Feeds one byte; returns true when it completed a valid command (see code(), arg()).
  bool feed(uint8_t b) {
    if (b != 0x00) {
      if (len_ == sizeof(block_)) overflowed_ = true;
      if (!overflowed_) block_[len_++] = b;
      return false;
    }
    const bool ok = !overflowed_ && len_ > 0 && parse();
    if (!ok && (overflowed_ || len_ > 0)) rejected_++;
    len_ = 0;
    overflowed_ = false;
    return ok;
  }

  uint8_t code() const { return code_; }
  uint16_t arg() const { return arg_; }
  uint16_t rejected() const { return rejected_; }

 private:
  // A Command block is 8 bytes; a little room lets longer garbage be seen as such.
  static const uint8_t kBlockCapacity = 16;

  bool parse() {
    uint8_t frame[kBlockCapacity];
    uint8_t n = 0;
    uint8_t i = 0;
    while (i < len_) {  // COBS decode
      const uint8_t code = block_[i];
      if (code == 0 || i + code > len_) return false;
      for (uint8_t k = i + 1; k < i + code; k++) frame[n++] = block_[k];
      i += code;
      if (code != 0xFF && i < len_) frame[n++] = 0x00;
    }
    if (n != 7) return false;
    uint16_t crc = kCrcInit;
    for (uint8_t k = 0; k < 5; k++) crc = crcUpdate(crc, frame[k]);
    if (crc != static_cast<uint16_t>(frame[5] | (frame[6] << 8))) return false;
    if (frame[0] != kProtocolVersion || frame[1] != kTypeCommand) return false;
    if (frame[2] < kCommandStart || frame[2] > kCommandRequestInfo) return false;
    code_ = frame[2];
    arg_ = static_cast<uint16_t>(frame[3] | (frame[4] << 8));
    return true;
  }

  uint8_t block_[kBlockCapacity];
  uint8_t len_;
  bool overflowed_;
  uint16_t rejected_;
  uint8_t code_;
  uint16_t arg_;
};

}  // namespace laptrace

#endif  // LAPTRACE_FRAME_H
