#!/bin/sh
# make bench-peers-icet: pvr's compositors against IceT's on the same
# synthetic images, sizes, sparsity and p, in the same run.
#   1. unpacks IceT 2.2 from Debian's paraview and paraview-dev packages
#      (libvtkIceTCore / libvtkIceTMPI, headers under vtkicet/) into
#      BUILD/peers/icet-root with apt-get download + dpkg -x, without
#      installing them: installing paraview-dev pulls in python3-paraview,
#      which Conflicts with python3-vtk9, so apt would replace the VTK 9.1
#      the VTK peer is meant to measure by ParaView's VTK 9.2 (3-4x slower
#      on its scene here). An installed paraview-dev is used as it is.
#   2. builds BUILD/peers/icet_peer (scripts/peers/icet_peer.c) against it
#      and BUILD/lib/libpvr.a,
#   3. runs pvr-bench composite --peer icet over the copy path
#      (PVR_MPI_NO_SHARED=1) and zmq, writing BUILD/peers/icet.csv and a
#      table of the ratios (scripts/peers/icet_ratios.py).
# Neither the build nor make test needs any of it.
#   ICET_SIZES, ICET_EMPTY, ICET_PROCS, ICET_FRAMES, ICET_BACKENDS override
#   the sweep (defaults below).
set -e
BUILD=${1:-build}
SRC=$(cd "$(dirname "$0")/../.." && pwd)
OUT="$BUILD/peers"
mkdir -p "$OUT"
st=$(dpkg-query -W -f='${Status}' paraview-dev 2>/dev/null || true)
case "$st" in
*"install ok installed"*)
    hdr=$(dpkg -L paraview-dev | grep '/vtkicet/.*/IceT.h$' | head -1)
    core=$(dpkg -L paraview-dev paraview libparaview5.11 2>/dev/null | grep 'libvtkIceTCore[^/]*\.so$' | head -1)
    ;;
*)
    ROOT="$OUT/icet-root"
    find_icet() {
        hdr=$(find "$ROOT" -path '*/vtkicet/*/IceT.h' 2>/dev/null | head -1)
        core=$(find "$ROOT" -name 'libvtkIceTCore*.so' 2>/dev/null | head -1)
    }
    find_icet
    if [ -z "$hdr" ] || [ -z "$core" ]; then
        echo "bench-peers-icet: unpacking IceT from Debian's paraview, paraview-dev into $ROOT (not installed)"
        SUDO=""
        [ "$(id -u)" -ne 0 ] && SUDO="sudo"
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get update -qq
        rm -rf "$OUT/icet-debs" && mkdir -p "$OUT/icet-debs" "$ROOT"
        (cd "$OUT/icet-debs" && apt-get download -qq paraview paraview-dev >/dev/null)
        for d in "$OUT"/icet-debs/*.deb; do dpkg -x "$d" "$ROOT"; done
        rm -rf "$OUT/icet-debs"
        find_icet
    fi
    ;;
esac
mpil=""
[ -n "$core" ] && mpil=$(dirname "$core")/$(basename "$core" | sed 's/Core/MPI/')
if [ -z "$hdr" ] || [ ! -f "$core" ] || [ ! -f "$mpil" ]; then
    echo "bench-peers-icet: IceT headers or libraries not found (IceT.h: '$hdr', core: '$core')" >&2
    exit 1
fi
inc=$(dirname "$hdr")
mpi_cflags=$(pkg-config --cflags ompi-c)
mpi_libs=$(pkg-config --libs ompi-c)
libs=$(make -s -C "$SRC" BUILD="$BUILD" print-ext-libs 2>/dev/null | tail -1)
echo "bench-peers-icet: IceT from $inc, $core"
# shellcheck disable=SC2086
gcc -std=c99 -O2 -g -Wall -Wextra -Werror -I"$SRC/include" -I"$inc" $mpi_cflags \
    -o "$OUT/icet_peer" "$SRC/scripts/peers/icet_peer.c" "$BUILD/lib/libpvr.a" \
    "$core" "$mpil" -Wl,-rpath,"$(dirname "$core")" $libs $mpi_libs
[ "${ICET_BUILD_ONLY:-0}" = 1 ] && exit 0
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 PVR_MPI_NO_SHARED=1
"$BUILD/bin/pvr-bench" composite --peer icet \
    --backends "${ICET_BACKENDS:-mpi,zmq}" --procs "${ICET_PROCS:-2,4,8}" \
    --sizes "${ICET_SIZES:-512x512,1024x1024}" --empty "${ICET_EMPTY:-0,75}" \
    --modes sparse --frames "${ICET_FRAMES:-20}" --csv "$OUT/icet.csv"
python3 "$SRC/scripts/peers/icet_ratios.py" "$OUT/icet.csv"
