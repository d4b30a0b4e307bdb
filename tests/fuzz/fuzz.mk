# libFuzzer targets, built with clang straight from the library sources (not
# from the gcc archives), instrumented for coverage and built with ASan+UBSan.
# Driven by scripts/fuzz.sh:   make -f tests/fuzz/fuzz.mk [FUZZ_OUT=build/fuzz] TARGETS...
FUZZ_OUT ?= build/fuzz
CLANG    ?= clang
SAN      := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
CFLAGS_F := -std=c11 -D_GNU_SOURCE -O1 -g -ffp-contract=off -march=native $(SAN) \
            -Iinclude -I$(FUZZ_OUT)/gen -I/usr/include/OpenEXR -Wno-unused-command-line-argument
LIBS     := -lprotobuf-c -lOpenEXRCore-3_1 -lcrypto -lm
ONNX_PROTO := /usr/lib/python3/dist-packages/onnx/onnx.proto

# The parsers and everything they reach (host_tools/latency.c: budgets and traces):
# the runtime, codegen and quant layers whole, and the host files the parsers use.
include mk/layers.mk
LIB_SRC := $(RUNTIME_SRC) $(CODEGEN_SRC) $(QUANT_SRC) $(wildcard host_tools/io/*.c) \
           runtime/platform/frame_convert.c runtime/platform/npy_frame.c \
           host_tools/model.c host_tools/array.c host_tools/cmd_info.c host_tools/args.c host_tools/latency.c
# emit.c needs the embedded sources of a full build; no parser reaches it
LIB_SRC := $(filter-out codegen/emit.c,$(LIB_SRC))
LIB_OBJ := $(patsubst %.c,$(FUZZ_OUT)/obj/%.o,$(LIB_SRC)) $(FUZZ_OUT)/obj/gen/onnx.pb-c.o
LIB      := $(FUZZ_OUT)/libfuzzlib.a

.PHONY: all
TARGET_SRC := $(wildcard tests/fuzz/fuzz_*.c)
all: $(patsubst tests/fuzz/%.c,$(FUZZ_OUT)/%,$(TARGET_SRC))

$(FUZZ_OUT)/gen/onnx.pb-c.c $(FUZZ_OUT)/gen/onnx.pb-c.h: $(ONNX_PROTO)
	@mkdir -p $(FUZZ_OUT)/gen
	cp $(ONNX_PROTO) $(FUZZ_OUT)/gen/onnx.proto
	cd $(FUZZ_OUT)/gen && protoc-c --c_out=. onnx.proto

$(FUZZ_OUT)/obj/gen/onnx.pb-c.o: $(FUZZ_OUT)/gen/onnx.pb-c.c
	@mkdir -p $(dir $@)
	$(CLANG) $(CFLAGS_F) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_OUT)/obj/%.o: %.c | $(FUZZ_OUT)/gen/onnx.pb-c.h
	@mkdir -p $(dir $@)
	$(CLANG) $(CFLAGS_F) -fsanitize=fuzzer-no-link -MMD -MP -c $< -o $@

$(LIB): $(LIB_OBJ)
	@rm -f $@
	ar rcs $@ $^

$(FUZZ_OUT)/fuzz_%: tests/fuzz/fuzz_%.c tests/fuzz/fuzz_common.h $(LIB)
	$(CLANG) $(CFLAGS_F) -fsanitize=fuzzer -DFUZZ_ROOT='"$(CURDIR)"' $< $(LIB) $(LIBS) -o $@

-include $(shell find $(FUZZ_OUT)/obj -name '*.d' 2>/dev/null)
