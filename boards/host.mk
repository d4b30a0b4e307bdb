# The x86-64 build machine (AVX2 / AVX-512 VNNI), so host benchmarks mean something
BOARD_DESC      := x86-64 host
BOARD_ARCH      := x86_64
BOARD_CFLAGS    := -march=native
BOARD_QEMU      :=
BOARD_CORES     := 2
BOARD_L1D_KB    := 32
BOARD_L2_KB     := 1024
BOARD_L3_KB     := 32768
BOARD_DOTPROD   := 0
BOARD_FP16      := 0
BOARD_CLOCK_MHZ := 2500
