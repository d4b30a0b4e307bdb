# Cortex-A76 board (RK3588 / Raspberry Pi 5 class): dotprod, fp16 arithmetic
BOARD_DESC      := Cortex-A76
BOARD_ARCH      := aarch64
BOARD_CFLAGS    := -march=armv8.2-a+dotprod+fp16 -mtune=cortex-a76
BOARD_QEMU      := qemu-aarch64 -cpu cortex-a76
BOARD_CORES     := 4
BOARD_L1D_KB    := 64
BOARD_L2_KB     := 512
BOARD_L3_KB     := 2048
BOARD_DOTPROD   := 1
BOARD_FP16      := 1
BOARD_CLOCK_MHZ := 2400
