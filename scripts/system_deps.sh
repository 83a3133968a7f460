#!/usr/bin/env bash
# Debian packages the Python wheels need at run time (pyrealsense2 -> libusb-1.0).
set -euo pipefail
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then exit 0; fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    echo "installing libusb-1.0-0 (needed by pyrealsense2)"
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
else
    echo "warning: libusb-1.0 is missing; RealSense (.bag) support needs it: sudo apt-get install libusb-1.0-0" >&2
fi
