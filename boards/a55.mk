# Cortex-A55 little cores: in-order, dotprod and fp16 arithmetic
BOARD_DESC      := Cortex-A55
BOARD_ARCH      := aarch64
BOARD_CFLAGS    := -march=armv8.2-a+dotprod+fp16 -mtune=cortex-a55
BOARD_QEMU      := qemu-aarch64 -cpu cortex-a76
BOARD_CORES     := 4
BOARD_L1D_KB    := 32
BOARD_L2_KB     := 128
BOARD_L3_KB     := 1024
BOARD_DOTPROD   := 1
BOARD_FP16      := 1
BOARD_CLOCK_MHZ := 1800
