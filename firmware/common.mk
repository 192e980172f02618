# Shared command-line build of the LapTrace sketches with Debian's arduino-mk
# (`apt install arduino-mk`), included by each sketch's Makefile. From a sketch folder:
#
#   make                        build build-uno/<sketch>_.elf and .hex
#   make upload                 flash the board on MONITOR_PORT (default /dev/ttyACM0)
#   make size                   flash and RAM use (avr-size)
#   make LAPTRACE_BAUD=1000000 OBJDIR=build-uno-1M    a variant, in its own folder
#
# The sketches' only library of ours, LapTraceFrame, lives in ../libraries: the layout of an
# Arduino sketchbook, so the IDE finds it too when its sketchbook location is this folder.

FIRMWARE_DIR := $(realpath $(dir $(lastword $(MAKEFILE_LIST))))

ARDUINO_DIR ?= /usr/share/arduino
BOARD_TAG ?= uno
MONITOR_PORT ?= /dev/ttyACM0
USER_LIB_PATH := $(FIRMWARE_DIR)/libraries
ARDUINO_LIBS += LapTraceFrame

# Debian's Arduino core needs this for WString.cpp (see the project's STACK-NOTES).
CXXFLAGS += -DDECIMAL_DIG=__DECIMAL_DIG__

# Build-time settings of the sketches (each has a default in its source).
ifdef LAPTRACE_BAUD
CPPFLAGS += -DLAPTRACE_BAUD=$(LAPTRACE_BAUD)
endif
ifdef LAPTRACE_RATE_HZ
CPPFLAGS += -DLAPTRACE_RATE_HZ=$(LAPTRACE_RATE_HZ)
endif
ifdef LAPTRACE_AREF_MV
CPPFLAGS += -DLAPTRACE_AREF_MV=$(LAPTRACE_AREF_MV)
endif

include $(ARDUINO_DIR)/Arduino.mk
