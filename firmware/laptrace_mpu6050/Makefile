# MPU-6050-class IMUs over I2C (one at 0x68, a second at 0x69); see ../common.mk.
ARDUINO_LIBS = Wire
include ../common.mk
