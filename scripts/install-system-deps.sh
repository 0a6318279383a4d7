#!/usr/bin/env bash
# open3d's Linux wheels load libusb-1.0 at import. Install it where we can (root with
# apt-get), otherwise say exactly what is missing.
set -euo pipefail
if [ "$(uname -s)" != "Linux" ]; then exit 0; fi
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then exit 0; fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    echo "installing libusb-1.0-0 (needed by open3d)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
    exit 0
fi
echo "error: open3d needs the system library libusb-1.0 (Debian/Ubuntu: sudo apt-get install libusb-1.0-0)" >&2
exit 1
