#!/bin/sh
# Installs the Debian packages the peer benchmarks need (make bench-peers
# only; never the build or make test): VTK's Python bindings, an X server
# without a screen for VTK's render window, GNU time for peak RSS.
# Idempotent, quiet when everything is present. Same pattern as
# scripts/deps.sh.
#
# VTK: python3-vtk9 (VTK 9.1). Debian 12's python3-paraview (ParaView 5.11,
# pulled in by paraview or paraview-dev) ships the same vtkmodules package
# (its own VTK 9.2) and Conflicts with python3-vtk9; when it is installed it
# is used as it is, and nothing is removed for our sake: apt runs with
# --no-remove, so a conflict fails here instead of uninstalling another
# package. The bench prints the VTK version it ran.
set -e
PKGS="python3-numpy xvfb xauth time"
installed() {
    st=$(dpkg-query -W -f='${Status}' "$1" 2>/dev/null || true)
    case "$st" in *"install ok installed"*) return 0 ;; esac
    return 1
}
missing=""
for p in $PKGS; do
    installed "$p" || missing="$missing $p"
done
installed python3-vtk9 || installed python3-paraview || missing="$missing python3-vtk9"
[ -z "$missing" ] && exit 0
echo "peers deps: installing$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends --no-remove $missing >/dev/null
