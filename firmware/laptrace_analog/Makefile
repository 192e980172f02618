# The seed's analog IMU on A0-A5; see ../common.mk for the targets.
include ../common.mk
