# The sources of each layer, lowest first: runtime <- codegen <- quant <- host_tools.
# Shared by the Makefile and tests/fuzz/fuzz.mk, so a new runtime file reaches both.
# runtime/platform/ is Linux I/O for the board binary (scripts/board/build.sh);
# only its plat_error.c, fv_fail, frame_window.c (frames of any size,
# host_tools/model.c) and foveation.c (host_tools/foveate.c) join the runtime archive.
RUNTIME_SRC := $(wildcard runtime/*.c runtime/kernels/*.c) runtime/platform/plat_error.c runtime/platform/frame_window.c \
               runtime/platform/foveation.c
CODEGEN_SRC := $(wildcard codegen/*.c)
QUANT_SRC   := $(wildcard quant/*.c)
HOST_SRC    := $(filter-out host_tools/fovea.c,$(wildcard host_tools/*.c host_tools/io/*.c host_tools/baselines/*.c))
