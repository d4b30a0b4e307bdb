/* Shared by the libFuzzer targets: the library's readers take a path, so each
 * input is written into one memfd and read back through /proc/self/fd/N (a
 * regular file, no disk traffic, no temporary names left behind). */
#ifndef FV_FUZZ_COMMON_H
#define FV_FUZZ_COMMON_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <unistd.h>

static int fuzz_fd = -1;
static char fuzz_path_buf[64];

/* The path of a regular file holding exactly data[0..size). */
static const char *fuzz_file(const uint8_t *data, size_t size) {
  if (fuzz_fd < 0) {
    fuzz_fd = memfd_create("fovea-fuzz", MFD_CLOEXEC);
    if (fuzz_fd < 0) {
      perror("memfd_create");
      abort();
    }
    snprintf(fuzz_path_buf, sizeof fuzz_path_buf, "/proc/self/fd/%d", fuzz_fd);
  }
  if (ftruncate(fuzz_fd, 0) != 0) abort();
  size_t done = 0;
  while (done < size) {
    ssize_t w = pwrite(fuzz_fd, data + done, size - done, (off_t)done);
    if (w <= 0) abort();
    done += (size_t)w;
  }
  return fuzz_path_buf;
}

/* A finding that is not a memory error: a broken promise of the interface. */
#define FUZZ_CHECK(cond, ...)                                                   \
  do {                                                                          \
    if (!(cond)) {                                                              \
      fprintf(stderr, "fuzz invariant failed: %s: ", #cond);                     \
      fprintf(stderr, __VA_ARGS__);                                             \
      fputc('\n', stderr);                                                      \
      abort();                                                                  \
    }                                                                           \
  } while (0)

/* Every error message names the file.  With FUZZ_STRICT=1 it must also be
 * one line (names copied from the input may carry newlines). */
#include <string.h>
#include "fovea/status.h"
static void fuzz_check_message(const fv_error *err, const char *path) {
  static int strict = -1;
  if (strict < 0) strict = getenv("FUZZ_STRICT") && getenv("FUZZ_STRICT")[0] == '1';
  FUZZ_CHECK(err->msg[0] != 0, "empty message (status %d)", (int)err->status);
  if (strict) FUZZ_CHECK(strchr(err->msg, '\n') == NULL, "message spans lines: %s", err->msg);
  if (path) FUZZ_CHECK(strstr(err->msg, path) != NULL, "message does not name %s: %s", path, err->msg);
}

#endif
