#!/bin/bash
# Unpacks libgpiod-dev for a target architecture into build/board/sysroot-ARCH,
# for linking fovea-board statically: Debian's libgpiod-dev ships libgpiod.a,
# so `apt-get download` + `dpkg-deb -x` is enough and nothing foreign gets
# installed on the host.  Idempotent.  Prints the sysroot path.
#   scripts/board/sysroot.sh arm64|armhf
set -euo pipefail
cd "$(dirname "$0")/../.."
arch=${1:?usage: sysroot.sh arm64|armhf}
case $arch in arm64) triplet=aarch64-linux-gnu ;; armhf) triplet=arm-linux-gnueabihf ;;
  *) echo "sysroot.sh: unknown arch $arch" >&2; exit 2 ;; esac
S=build/board/sysroot-$arch
if [ ! -e $S/.done ]; then
  mkdir -p build/board/debs
  if ! ls build/board/debs/libgpiod-dev_*_$arch.deb >/dev/null 2>&1; then
    (cd build/board/debs && apt-get download -qq libgpiod-dev:$arch 2>/dev/null) || {
      # the foreign architecture's package lists may be missing: add them once
      SUDO=; [ "$(id -u)" = 0 ] || SUDO=sudo
      dpkg --print-foreign-architectures | grep -qx $arch || $SUDO dpkg --add-architecture $arch
      $SUDO apt-get update -qq
      (cd build/board/debs && apt-get download -qq libgpiod-dev:$arch)
    }
  fi
  rm -rf $S; mkdir -p $S
  dpkg-deb -x "$(ls build/board/debs/libgpiod-dev_*_$arch.deb | head -1)" $S
  [ -e $S/usr/lib/$triplet/libgpiod.a ] || { echo "sysroot.sh: libgpiod-dev:$arch ships no libgpiod.a" >&2; exit 1; }
  touch $S/.done
fi
echo $S
