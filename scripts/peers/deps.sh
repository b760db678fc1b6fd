#!/bin/sh
# Installs the Debian packages the peer benchmarks need (make bench-peers
# only; never the build or make test): VTK 9.1's Python bindings, and an X
# server without a screen for VTK's render window. Idempotent, quiet when
# everything is present. Same pattern as scripts/deps.sh.
set -e
PKGS="python3-vtk9 python3-numpy xvfb xauth time"
missing=""
for p in $PKGS; do
    st=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    case "$st" in *"install ok installed"*) ;; *) missing="$missing $p" ;; esac
done
[ -z "$missing" ] && exit 0
echo "peers deps: installing$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
