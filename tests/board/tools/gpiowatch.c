/* gpiowatch: the emulated board's independent view of the marker line.
 *   gpiowatch watch CHIP LINE SECONDS     line-info events (GPIO v2 uAPI): who requests
 *                                          the line, as what, and when it is released
 *   gpiowatch trace CHIP LINE             value changes gpiolib traced (tracefs gpio_value)
 *   gpiowatch hold CHIP LINE CONSUMER S   request the line as output for S seconds
 * CHIP is /dev/gpiochipN, LINE an offset or a line name.
 *
 * Why two sources: edge events in the v2 uAPI exist only for lines requested as
 * inputs, and a line has one owner — fovea-board, driving it as an output.  So
 * the watcher follows the request itself through line-info events, and the
 * value through the kernel's gpio_value tracepoint, which gpiolib fires on
 * every set of every line whoever requested it. */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <time.h>
#include <unistd.h>

#include <linux/gpio.h>

static int die(const char *what) {
  fprintf(stderr, "gpiowatch: %s: %s\n", what, strerror(errno));
  return 2;
}

/* Resolves LINE (offset or name) on the open chip. */
static int find_line(int fd, const char *line, unsigned *offset) {
  char *end;
  unsigned long v = strtoul(line, &end, 10);
  if (*line && !*end) {
    *offset = (unsigned)v;
    return 0;
  }
  struct gpiochip_info ci;
  if (ioctl(fd, GPIO_GET_CHIPINFO_IOCTL, &ci) < 0) return -1;
  for (unsigned i = 0; i < ci.lines; i++) {
    struct gpio_v2_line_info li;
    memset(&li, 0, sizeof li);
    li.offset = i;
    if (ioctl(fd, GPIO_V2_GET_LINEINFO_IOCTL, &li) == 0 && strcmp(li.name, line) == 0) {
      *offset = i;
      return 0;
    }
  }
  errno = ENOENT;
  return -1;
}

static const char *direction(unsigned long long flags) {
  return flags & GPIO_V2_LINE_FLAG_OUTPUT ? "output" : flags & GPIO_V2_LINE_FLAG_INPUT ? "input" : "?";
}

static int cmd_watch(int fd, unsigned off, int seconds) {
  struct gpio_v2_line_info li;
  memset(&li, 0, sizeof li);
  li.offset = off;
  if (ioctl(fd, GPIO_V2_GET_LINEINFO_WATCH_IOCTL, &li) < 0) return die("GPIO_V2_GET_LINEINFO_WATCH_IOCTL");
  printf("watch line %u '%s': %s\n", off, li.name, li.flags & GPIO_V2_LINE_FLAG_USED ? "in use" : "free");
  fflush(stdout);
  int requested = 0, released = 0;
  struct timespec t0;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (;;) {
    struct pollfd p = {.fd = fd, .events = POLLIN};
    int r = poll(&p, 1, seconds * 1000);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    struct gpio_v2_line_info_changed ev;
    if (read(fd, &ev, sizeof ev) != (ssize_t)sizeof ev) return die("read line-info event");
    const char *what = ev.event_type == GPIO_V2_LINE_CHANGED_REQUESTED ? "requested"
                       : ev.event_type == GPIO_V2_LINE_CHANGED_RELEASED ? "released" : "reconfigured";
    printf("event %s consumer '%s' %s\n", what, ev.info.consumer, direction(ev.info.flags));
    fflush(stdout);
    if (ev.event_type == GPIO_V2_LINE_CHANGED_REQUESTED) requested++;
    if (ev.event_type == GPIO_V2_LINE_CHANGED_RELEASED && requested) {
      released++;
      break;  /* one request's life seen whole */
    }
  }
  printf("watch summary: requested %d released %d\n", requested, released);
  return requested && released ? 0 : 1;
}

/* The global number of CHIP's first line, from debugfs ("gpiochipN: GPIOs A-B, ..."). */
static int chip_base(const char *chip) {
  const char *name = strrchr(chip, '/') ? strrchr(chip, '/') + 1 : chip;
  FILE *f = fopen("/sys/kernel/debug/gpio", "r");
  if (!f) return -1;
  char line[256];
  int base = -1;
  while (fgets(line, sizeof line, f)) {
    char n[32];
    int a, b;
    if (sscanf(line, "%31[^:]: GPIOs %d-%d", n, &a, &b) == 3 && strcmp(n, name) == 0) base = a;
  }
  fclose(f);
  return base;
}

static int cmd_trace(const char *chip, unsigned off) {
  int base = chip_base(chip);
  if (base < 0) {
    fprintf(stderr, "gpiowatch: no base for %s in /sys/kernel/debug/gpio (is debugfs mounted?)\n", chip);
    return 2;
  }
  unsigned gpio = (unsigned)base + off;
  FILE *f = fopen("/sys/kernel/tracing/trace", "r");
  if (!f) return die("/sys/kernel/tracing/trace");
  char line[512];
  int value = 0, sets = 0, rising = 0, falling = 0, other = 0;
  double high_at = 0, wmin = 1e9, wmax = 0, wsum = 0;
  while (fgets(line, sizeof line, f)) {
    char *p = strstr(line, "gpio_value: ");
    if (!p) continue;
    unsigned g;
    char op[4];
    int v;
    if (sscanf(p + 12, "%u %3s %d", &g, op, &v) != 3 || strcmp(op, "set")) continue;
    if (g != gpio) {
      other++;
      continue;
    }
    /* the timestamp is the last number before ": gpio_value" */
    char *q = p - 2;
    while (q > line && q[-1] != ' ') q--;
    double t = atof(q);
    sets++;
    if (v && !value) rising++, high_at = t;
    if (!v && value) {
      falling++;
      double w = (t - high_at) * 1e3;
      wmin = w < wmin ? w : wmin, wmax = w > wmax ? w : wmax, wsum += w;
    }
    value = v;
  }
  fclose(f);
  printf("trace gpio %u (%s line %u): sets %d rising %d falling %d final %d", gpio, chip, off, sets, rising, falling, value);
  if (falling) printf(" high min %.3f mean %.3f max %.3f ms", wmin, wsum / falling, wmax);
  printf(" other-lines %d\n", other);
  return 0;
}

static int cmd_hold(int fd, unsigned off, const char *consumer, int seconds) {
  struct gpio_v2_line_request req;
  memset(&req, 0, sizeof req);
  req.offsets[0] = off;
  req.num_lines = 1;
  req.config.flags = GPIO_V2_LINE_FLAG_OUTPUT;
  snprintf(req.consumer, sizeof req.consumer, "%s", consumer);
  if (ioctl(fd, GPIO_V2_GET_LINE_IOCTL, &req) < 0) return die("GPIO_V2_GET_LINE_IOCTL");
  printf("holding line %u as '%s' for %d s\n", off, consumer, seconds);
  fflush(stdout);
  sleep((unsigned)seconds);
  close(req.fd);
  return 0;
}

int main(int argc, char **argv) {
  if (argc < 4) {
    fprintf(stderr, "usage: gpiowatch watch|trace|hold CHIP LINE [...]\n");
    return 2;
  }
  int fd = open(argv[2], O_RDWR | O_CLOEXEC);
  if (fd < 0) return die(argv[2]);
  unsigned off;
  if (find_line(fd, argv[3], &off) < 0) return die(argv[3]);
  if (!strcmp(argv[1], "watch")) return cmd_watch(fd, off, argc > 4 ? atoi(argv[4]) : 30);
  if (!strcmp(argv[1], "trace")) return cmd_trace(argv[2], off);
  if (!strcmp(argv[1], "hold") && argc > 5) return cmd_hold(fd, off, argv[4], atoi(argv[5]));
  fprintf(stderr, "gpiowatch: unknown command %s\n", argv[1]);
  return 2;
}
