// Native build of the firmware's frame library, for the byte-for-byte test against core.
//
//   g++ -std=c++11 -I firmware/libraries/LapTraceFrame/src frame_vectors.cpp -o frame_vectors
//   frame_vectors          prints test vectors, one per line: the message's fields, then
//                          the wire bytes the firmware's encoder makes for it, in hex
//   frame_vectors parse    reads bytes on stdin through the firmware's CommandParser and
//                          prints "command CODE ARG" per accepted frame, then "rejected N"
//
// Off the AVR the header's CRC is the C equivalent of avr-libc's _crc_xmodem_update;
// the simulated-board test covers the AVR build itself.

#include <LapTraceFrame.h>

#include <stdint.h>
#include <stdio.h>

namespace {

void printHex(const uint8_t *bytes, uint8_t len) {
  for (uint8_t i = 0; i < len; i++) printf("%02x", bytes[i]);
  printf("\n");
}

void sample(uint8_t dev, uint16_t seq, uint32_t tUs, const int16_t raw[6]) {
  uint8_t out[laptrace::kMaxWireLen];
  const uint8_t len = laptrace::encodeSample(out, dev, seq, tUs, raw);
  printf("sample %u %u %lu", dev, seq, static_cast<unsigned long>(tUs));
  for (int i = 0; i < 6; i++) printf(" %d", raw[i]);
  printf(" ");
  printHex(out, len);
}

void info(const laptrace::Info &i) {
  uint8_t out[laptrace::kMaxWireLen];
  const uint8_t len = laptrace::encodeInfo(out, i);
  printf("info %u %u %u %u %u %u %u %u %u ", i.deviceId, i.firmwareVersion[0],
         i.firmwareVersion[1], i.firmwareVersion[2], i.profile, i.sampleRateHz, i.adcRefMv,
         i.adcBits, i.oversampling);
  printHex(out, len);
}

void status(uint8_t dev, uint32_t overruns, bool streaming) {
  uint8_t out[laptrace::kMaxWireLen];
  const uint8_t len = laptrace::encodeStatus(out, dev, overruns, streaming);
  printf("status %u %lu %u ", dev, static_cast<unsigned long>(overruns), streaming ? 1 : 0);
  printHex(out, len);
}

void command(uint8_t code, uint16_t arg) {
  uint8_t out[laptrace::kMaxWireLen];
  const uint8_t len = laptrace::encodeCommand(out, code, arg);
  printf("command %u %u ", code, arg);
  printHex(out, len);
}

void vectors() {
  // PROTOCOL.md's worked example.
  const int16_t example[6] = {512, 511, 620, 381, 382, -1};
  sample(0, 0x0102, 1000, example);
  // Zeros everywhere (a COBS code byte per zero) and ones everywhere (none).
  const int16_t zeros[6] = {0, 0, 0, 0, 0, 0};
  sample(0, 0, 0, zeros);
  const int16_t ones[6] = {-1, -1, -1, -1, -1, -1};
  sample(1, 0xFFFF, 0xFFFFFFFFUL, ones);
  const int16_t extremes[6] = {-32768, 32767, 256, 255, 1, -256};
  sample(1, 0x00FF, 0x00FF00FFUL, extremes);
  // Pseudo-random samples (a fixed LCG, Numerical Recipes constants).
  uint32_t x = 12345;
  for (int n = 0; n < 500; n++) {
    int16_t raw[6];
    for (int i = 0; i < 6; i++) {
      x = x * 1664525UL + 1013904223UL;
      // Many small values, as ADC counts are, so zero high bytes are common.
      raw[i] = static_cast<int16_t>((n % 3 == 0) ? (x >> 16) : ((x >> 16) & 0x0FFF));
    }
    x = x * 1664525UL + 1013904223UL;
    sample(static_cast<uint8_t>(n & 1), static_cast<uint16_t>(x), x * 7u, raw);
  }
  const laptrace::Info analog = {0, {0, 1, 0}, laptrace::kProfileSeedAnalog, 1000, 3300, 11, 4};
  info(analog);
  const laptrace::Info mpu = {1, {0, 1, 0}, laptrace::kProfileMpu6050, 500, 0, 16, 1};
  info(mpu);
  const laptrace::Info odd = {255, {255, 0, 7}, 0, 0, 0xFFFF, 0, 0};
  info(odd);
  status(0, 0, true);
  status(1, 0x01020304UL, false);
  status(0, 0xFFFFFFFFUL, true);
  command(laptrace::kCommandStart, 0);
  command(laptrace::kCommandStop, 0);
  command(laptrace::kCommandSetRate, 2000);
  command(laptrace::kCommandSetRate, 256);
  command(laptrace::kCommandRequestInfo, 0);
}

void parse() {
  laptrace::CommandParser parser;
  int c;
  while ((c = getchar()) != EOF) {
    if (parser.feed(static_cast<uint8_t>(c))) printf("command %u %u\n", parser.code(), parser.arg());
  }
  printf("rejected %u\n", parser.rejected());
}

}  // namespace

int main(int argc, char **argv) {
  if (argc == 2 && argv[1][0] == 'p') {
    parse();
  } else {
    vectors();
  }
  return 0;
}
