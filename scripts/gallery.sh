#!/bin/sh
# Renders the README's pictures (docs/gallery/) from the volumes in data/
# with the programs in BUILD (make gallery). Each picture's command is
# printed as it runs, and is the one shown under the picture in README.md
# (with build/bin/ for BUILD/bin/). Also writes docs/gallery/commands.txt.
set -e
BUILD=${1:-build}
cd "$(dirname "$0")/.."
B=$BUILD/bin
OUT=docs/gallery
CT=data/cthead_256x256x113_uint16.nhdr
MR=data/brainsmall_128x128x84_uint8.nhdr
mkdir -p "$OUT"
: > "$OUT/commands.txt"

run() {
    echo "$*" | sed "s|^$B/|build/bin/|; s| $B/| build/bin/|g" | tee -a "$OUT/commands.txt"
    "$@"
}

# The Stanford/UNC CT head, 256 x 256 x 113: opaque skin, skin over bone, bone.
run $B/pvr-render $CT --tf ct-skin --azimuth 200 --elevation 10 -s 320x320 -q -o $OUT/ct-skin.png
run $B/pvr-render $CT --tf ct-skin-bone --azimuth 200 --elevation 10 -s 320x320 -q -o $OUT/ct-skin-bone.png
run $B/pvr-render $CT --tf ct-bone --azimuth 150 --elevation 20 -s 320x320 -q -o $OUT/ct-bone.png
# The embedded VTK head, 64 x 64 x 93: the same presets find its levels.
run $B/pvr-render builtin:head --tf ct-skin --azimuth 20 --elevation 10 -s 320x320 -q -o $OUT/head-skin.png
run $B/pvr-render builtin:head --tf ct-skin-bone --azimuth 20 --elevation 10 -s 320x320 -q -o $OUT/head-skin-bone.png
# The MRI head (sagittal slices: a look-at camera puts it upright).
run $B/pvr-render $MR --tf mri-head --eye 110,-40,330 --focus 64,64,42 --up 0,-1,0 -s 320x320 -q -o $OUT/mri-head.png
run $B/pvr-render $MR --tf mri-brain --eye 110,-40,330 --focus 64,64,42 --up 0,-1,0 -s 320x320 -q -o $OUT/mri-brain.png
# Marschner-Lobb, a thin shell: half a sample per voxel misses it (rings
# and holes), pre-integration at the same rate does not, 8 per voxel is
# the reference.
run $B/pvr-render builtin:ml:64 --tf docs/gallery/ml-band.json --rate 0.5 --azimuth 30 --elevation 30 -s 320x320 -q -o $OUT/ml-rate0.5.png
run $B/pvr-render builtin:ml:64 --tf docs/gallery/ml-band.json --rate 0.5 --jitter --azimuth 30 --elevation 30 -s 320x320 -q -o $OUT/ml-jitter0.5.png
run $B/pvr-render builtin:ml:64 --tf docs/gallery/ml-band.json --rate 0.5 --preint --azimuth 30 --elevation 30 -s 320x320 -q -o $OUT/ml-preint0.5.png
run $B/pvr-render builtin:ml:64 --tf docs/gallery/ml-band.json --rate 8 --azimuth 30 --elevation 30 -s 320x320 -q -o $OUT/ml-rate8.png
# Four shm ranks, each rank's part in its tint.
run $B/pvr-run -n 4 -t shm -- $B/pvr-render --transport shm $CT --tf ct-skin-bone --show-bricks --azimuth 200 --elevation 10 -s 320x320 -q -o $OUT/bricks.png
# An orbit, as an animated GIF.
run $B/pvr-render $CT --tf ct-skin-bone --elevation 10 --azimuth 180 --frames 36 --fps 12 -s 256x256 -q -o $OUT/orbit.gif
echo "gallery: $(ls $OUT | wc -l) files in $OUT"
