# ARMv7-A Cortex-A7/A15 with NEON (32-bit, hard float)
BOARD_DESC      := ARMv7 Cortex-A7/A15 NEON
BOARD_ARCH      := armv7
BOARD_CFLAGS    := -march=armv7-a -mfpu=neon-vfpv4 -mfloat-abi=hard -mtune=cortex-a15
BOARD_QEMU      := qemu-arm -cpu cortex-a15
BOARD_CORES     := 4
BOARD_L1D_KB    := 32
BOARD_L2_KB     := 1024
BOARD_L3_KB     := 0
BOARD_DOTPROD   := 0
BOARD_FP16      := 0
BOARD_CLOCK_MHZ := 1500
