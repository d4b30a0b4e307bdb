# Cortex-A53 (Raspberry Pi 3 class): ARMv8.0 NEON only, no dotprod, no fp16 arithmetic
BOARD_DESC      := Cortex-A53
BOARD_ARCH      := aarch64
BOARD_CFLAGS    := -march=armv8-a -mtune=cortex-a53
BOARD_QEMU      := qemu-aarch64 -cpu cortex-a53
BOARD_CORES     := 4
BOARD_L1D_KB    := 32
BOARD_L2_KB     := 512
BOARD_L3_KB     := 0
BOARD_DOTPROD   := 0
BOARD_FP16      := 0
BOARD_CLOCK_MHZ := 1400
