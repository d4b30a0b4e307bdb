#!/bin/bash
# Fetches the emulated board's kernel, modules, headers, gpio-sim source and
# busybox from Debian arm64 packages, and
# unpacks them under build/board/ (git-ignored).  Idempotent: a stamp per step,
# so a second run costs nothing.  The kernel version is resolved from what
# linux-image-arm64:arm64 depends on now (bookworm's point releases replace the
# ABI number, so a hard-coded one would vanish), then pinned in build/board/kver.
#   tests/board/fetch.sh            prints the resolved kernel version
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/board
mkdir -p $B/debs

resolve_kver() {
  apt-cache depends linux-image-arm64:arm64 2>/dev/null |
    sed -n 's/^ *Depends: linux-image-\([0-9][^:]*-arm64\)\(:arm64\)\{0,1\}$/\1/p' | head -1
}

if [ ! -s $B/kver ]; then
  kver=$(resolve_kver)
  if [ -z "$kver" ]; then  # lists missing or stale: refresh once
    SUDO=; [ "$(id -u)" = 0 ] || SUDO=sudo
    dpkg --print-foreign-architectures | grep -qx arm64 || $SUDO dpkg --add-architecture arm64
    $SUDO apt-get update -qq
    kver=$(resolve_kver)
  fi
  [ -n "$kver" ] || { echo "fetch: cannot resolve the kernel behind linux-image-arm64:arm64" >&2; exit 1; }
  echo "$kver" > $B/kver
fi
kver=$(cat $B/kver)             # e.g. 6.1.0-58-arm64
abi=${kver%-arm64}              # 6.1.0-58
series=${abi%%.0-*}             # 6.1

pkgs="linux-image-$kver-unsigned:arm64 linux-headers-$kver:arm64 linux-headers-$abi-common
 linux-kbuild-$series linux-source-$series busybox-static:arm64"
if [ ! -e $B/debs/.done-$kver ]; then
  echo "fetch: downloading arm64 kernel $kver, headers, source, busybox" >&2
  if ! (cd $B/debs && apt-get download -qq $pkgs); then
    # the pinned version left the archive (a point release): resolve once more
    if [ -z "${FV_REFETCH:-}" ]; then
      echo "fetch: $kver no longer downloadable; resolving the current kernel" >&2
      rm -f $B/kver $B/debs/*.deb; FV_REFETCH=1 exec "$0" "$@"
    fi
    exit 1
  fi
  touch $B/debs/.done-$kver
fi
deb() { ls $B/debs/"$1"_*.deb | head -1; }

# The kernel and its modules.  The .deb has no modules.dep: depmod makes it.
if [ ! -e $B/kpkg/.done-$kver ]; then
  rm -rf $B/kpkg; mkdir -p $B/kpkg
  dpkg-deb -x "$(deb linux-image-$kver-unsigned)" $B/kpkg
  depmod -b $B/kpkg "$kver"
  touch $B/kpkg/.done-$kver
fi

# Headers and kbuild for the out-of-tree gpio-sim build.  The arm64 headers
# Makefile includes the common tree by absolute path: point it at our copy.
if [ ! -e $B/hdr/.done-$kver ]; then
  rm -rf $B/hdr; mkdir -p $B/hdr
  for p in linux-headers-$kver linux-headers-$abi-common linux-kbuild-$series; do
    dpkg-deb -x "$(deb $p)" $B/hdr
  done
  sed -i "s|/usr/src/linux-headers-$abi-common|$PWD/$B/hdr/usr/src/linux-headers-$abi-common|" \
    $B/hdr/usr/src/linux-headers-$kver/Makefile
  # The headers' scripts/ symlinks point at /usr/lib/linux-kbuild-X: repoint them.
  find $B/hdr -lname "/usr/lib/linux-kbuild-$series*" | while read -r l; do
    t=$(readlink "$l"); ln -sfn "$PWD/$B/hdr$t" "$l"
  done
  touch $B/hdr/.done-$kver
fi

# Only the three files gpio-sim needs from the 130 MB source tarball.
if [ ! -e $B/src/.done-$kver ]; then
  rm -rf $B/src $B/srcpkg; mkdir -p $B/src $B/srcpkg
  dpkg-deb -x "$(deb linux-source-$series)" $B/srcpkg
  tar -C $B/src -xaf $B/srcpkg/usr/src/linux-source-$series.tar.xz --strip-components=1 \
    linux-source-$series/drivers/gpio/gpio-sim.c linux-source-$series/drivers/gpio/gpiolib.h \
    linux-source-$series/kernel/irq/irq_sim.c
  rm -rf $B/srcpkg
  touch $B/src/.done-$kver
fi

# busybox, static aarch64: the whole userland of the initramfs.
if [ ! -e $B/busybox/.done ]; then
  rm -rf $B/busybox; mkdir -p $B/busybox
  dpkg-deb -x "$(deb busybox-static)" $B/busybox
  touch $B/busybox/.done
fi
echo "$kver"
