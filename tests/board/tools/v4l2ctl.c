/* v4l2ctl: sets a V4L2 control by name, so the emulated board can drive
 * vivid's error injection (dropped buffers, disconnect, streaming errors)
 * from a second process while fovea-board streams.
 *   v4l2ctl DEV                 list controls
 *   v4l2ctl DEV "NAME" VALUE    set one (buttons: any value) */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <linux/videodev2.h>

int main(int argc, char **argv) {
  if (argc != 2 && argc != 4) {
    fprintf(stderr, "usage: v4l2ctl DEV [\"NAME\" VALUE]\n");
    return 2;
  }
  int fd = open(argv[1], O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    fprintf(stderr, "v4l2ctl: %s: %s\n", argv[1], strerror(errno));
    return 2;
  }
  struct v4l2_queryctrl q;
  memset(&q, 0, sizeof q);
  q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
  while (ioctl(fd, VIDIOC_QUERYCTRL, &q) == 0) {
    if (argc == 2) {
      printf("0x%08x type %d %-40s %d..%d\n", q.id, q.type, (char *)q.name, q.minimum, q.maximum);
    } else if (strcmp((char *)q.name, argv[2]) == 0) {
      struct v4l2_ext_control c;
      struct v4l2_ext_controls cs;
      memset(&c, 0, sizeof c);
      memset(&cs, 0, sizeof cs);
      c.id = q.id;
      c.value = atoi(argv[3]);
      cs.which = V4L2_CTRL_WHICH_CUR_VAL;
      cs.count = 1;
      cs.controls = &c;
      if (ioctl(fd, VIDIOC_S_EXT_CTRLS, &cs) < 0) {
        fprintf(stderr, "v4l2ctl: %s: set '%s' = %s: %s\n", argv[1], argv[2], argv[3], strerror(errno));
        return 1;
      }
      close(fd);
      return 0;
    }
    q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
  }
  if (argc == 4) {
    fprintf(stderr, "v4l2ctl: %s: no control named '%s'\n", argv[1], argv[2]);
    return 1;
  }
  close(fd);
  return 0;
}
