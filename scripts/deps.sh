#!/bin/sh
# Installs every Debian package pvr needs that is missing. Idempotent, quick
# and quiet when everything is present.
set -e
PKGS="gcc g++ make pkg-config libopenmpi-dev openmpi-bin libzmq3-dev libsodium-dev
libcriterion-dev libopenimageio-dev libteem-dev libcjson-dev zlib1g-dev iproute2
procps clang valgrind python3-matplotlib tcpdump libmicrohttpd-dev chromium"
missing=""
for p in $PKGS; do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    case "$st" in *"install ok installed"*) ;; *) missing="$missing $p" ;; esac
done
[ -z "$missing" ] && exit 0
echo "deps: installing$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
