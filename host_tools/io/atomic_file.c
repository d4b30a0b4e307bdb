#include <errno.h>
#include <fcntl.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "atomic_file.h"

/* Unique per process and call, so concurrent writers of the same target (even
 * threads) never share a temporary. */
static atomic_uint tmp_counter;

void fv_atomic_tmp_name(const char *path, char *tmp, size_t tmp_size) {
  const char *slash = strrchr(path, '/');
  int dirlen = slash ? (int)(slash - path + 1) : 0;
  int n = snprintf(tmp, tmp_size, "%.*s.%s.tmp.%ld.%u", dirlen, path, path + dirlen,
                   (long)getpid(), atomic_fetch_add(&tmp_counter, 1));
  /* A truncated name would sit somewhere else: give none rather than a wrong one. */
  if (n < 0 || (size_t)n >= tmp_size) tmp[0] = '\0';
}

/* Best effort: makes the rename itself durable.  The new file is already in
 * place, so a failure here is not worth failing the write for. */
static void sync_dir(const char *path) {
  char dir[4096];
  const char *slash = strrchr(path, '/');
  if (!slash) {
    strcpy(dir, ".");
  } else {
    size_t n = slash == path ? 1 : (size_t)(slash - path);
    if (n >= sizeof dir) return;
    memcpy(dir, path, n);
    dir[n] = '\0';
  }
  int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    fsync(fd);
    close(fd);
  }
}

fv_status fv_atomic_open(fv_atomic_file *f, const char *path, fv_error *err) {
  f->fp = NULL;
  f->path[0] = f->tmp_path[0] = '\0';
  if (strlen(path) >= sizeof f->path)
    return fv_fail(err, FV_ERR_ARG, "%.64s...: path too long", path);
  strcpy(f->path, path);
  int fd = -1;
  /* O_EXCL: never reuse a file someone else created under our name. */
  for (int tries = 0; fd < 0 && tries < 100; tries++) {
    fv_atomic_tmp_name(path, f->tmp_path, sizeof f->tmp_path);
    if (!f->tmp_path[0]) return fv_fail(err, FV_ERR_ARG, "%s: path too long", path);
    fd = open(f->tmp_path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) {
    int e = errno;
    f->tmp_path[0] = '\0';
    return fv_fail(err, FV_ERR_IO, "%s: cannot create temporary file: %s", path, strerror(e));
  }
  f->fp = fdopen(fd, "wb");
  if (!f->fp) {
    int e = errno;
    close(fd);
    fv_atomic_abort(f);
    return fv_fail(err, FV_ERR_IO, "%s: cannot create temporary file: %s", path, strerror(e));
  }
  return FV_OK;
}

fv_status fv_atomic_write(fv_atomic_file *f, const void *p, size_t n, fv_error *err) {
  if (!f->fp) return fv_fail(err, FV_ERR_ARG, "%s: file is not open", f->path);
  errno = 0;
  if (fwrite(p, 1, n, f->fp) == n) return FV_OK;
  int e = errno ? errno : EIO;
  fv_atomic_abort(f);
  return fv_fail(err, FV_ERR_IO, "%s: write failed: %s", f->path, strerror(e));
}

fv_status fv_atomic_commit(fv_atomic_file *f, fv_error *err) {
  if (!f->fp) return fv_fail(err, FV_ERR_ARG, "%s: file is not open", f->path);
  /* ferror catches an earlier fwrite the caller did not check; errno is then
   * whatever that write left, which fflush usually sets again. */
  errno = 0;
  int bad = fflush(f->fp) != 0 || ferror(f->fp);
  const char *what = "write failed";
  if (!bad && fsync(fileno(f->fp)) != 0) bad = 1, what = "fsync failed";
  int e = errno;
  if (fclose(f->fp) != 0 && !bad) bad = 1, what = "close failed", e = errno;
  f->fp = NULL;
  if (bad) {
    fv_atomic_abort(f);
    return fv_fail(err, FV_ERR_IO, "%s: %s: %s", f->path, what,
                   e ? strerror(e) : "I/O error");
  }
  if (rename(f->tmp_path, f->path) != 0) {
    e = errno;
    fv_atomic_abort(f);
    return fv_fail(err, FV_ERR_IO, "%s: cannot rename temporary file into place: %s", f->path,
                   strerror(e));
  }
  f->tmp_path[0] = '\0';
  sync_dir(f->path);
  return FV_OK;
}

void fv_atomic_abort(fv_atomic_file *f) {
  if (f->fp) fclose(f->fp);
  f->fp = NULL;
  if (f->tmp_path[0]) unlink(f->tmp_path);
  f->tmp_path[0] = '\0';
}

fv_status fv_atomic_rename(const char *tmp, const char *path, fv_error *err) {
  /* The writer that made tmp (a library) may not have synced it; without this
   * a crash after the rename could leave an empty file under the final name. */
  int fd = open(tmp, O_RDONLY | O_CLOEXEC);
  if (fd < 0 || fsync(fd) != 0) {
    int e = errno;
    if (fd >= 0) close(fd);
    unlink(tmp);
    return fv_fail(err, FV_ERR_IO, "%s: fsync failed: %s", path, strerror(e));
  }
  close(fd);
  if (rename(tmp, path) != 0) {
    int e = errno;
    unlink(tmp);
    return fv_fail(err, FV_ERR_IO, "%s: cannot rename temporary file into place: %s", path,
                   strerror(e));
  }
  sync_dir(path);
  return FV_OK;
}
