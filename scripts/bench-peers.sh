#!/bin/sh
# make bench-peers: pvr against other renderers on the same machine in the
# same run (optional; never part of the build or make test). Installs what
# the peers need (scripts/peers/deps.sh: Debian's python3-vtk9, xvfb, ...),
# then runs each peer; results and pictures go to BUILD/peers/.
#   VTK vtkFixedPointVolumeRayCastMapper (9.1 from python3-vtk9, or the 9.2 of
#   python3-paraview when that is installed): scripts/peers/bench_vtk.py
#   (PEERS_ROUNDS=4, PEERS_REPEAT=3, PEERS_THREADS=1,2, PEERS_N=256).
set -e
BUILD=${1:-build}
cd "$(dirname "$0")/.."
sh scripts/peers/deps.sh
# Debian's interpreter, the one python3-vtk9 installs into (a python3 earlier
# on PATH, e.g. from pyenv, does not see it).
PY=${PVR_PEERS_PYTHON:-/usr/bin/python3}
if ! "$PY" -c "import vtkmodules.vtkRenderingVolume" 2>/dev/null; then
    echo "bench-peers: $PY cannot import VTK:" >&2
    "$PY" -c "import vtkmodules.vtkRenderingVolume" >&2 || true
    exit 1
fi
for f in "$BUILD/bin/pvr-render" "$BUILD/lib/libpvr.so"; do
    [ -e "$f" ] || { echo "bench-peers: $f missing (make lib apps first)" >&2; exit 1; }
done
mkdir -p "$BUILD/peers"
echo "== VTK $("$PY" -c 'import vtkmodules.all as v; print(v.vtkVersion.GetVTKVersion())') vtkFixedPointVolumeRayCastMapper"
"$PY" scripts/peers/bench_vtk.py --build "$BUILD"
