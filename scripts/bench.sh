#!/bin/sh
# make bench: the benchmark programs, each writing CSV under BUILD/bench/.
# Slow sweeps live here, never in make test.
set -e
BUILD=${1:-build}
B="$BUILD/bin/pvr-bench"
OUT="$BUILD/bench"
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "== render (ML 256^3 -> 512^2, transparent)"
"$B" render --volume builtin:ml:256 --threads 1,2 --frames 5 --csv "$OUT/render.csv"
echo "== transport"
"$B" transport --csv "$OUT/transport.csv"
for sub in composite skip accuracy paper; do
    if "$B" --help 2>/dev/null | grep -q "^  $sub "; then
        echo "== $sub"
        "$B" "$sub" --csv "$OUT/$sub.csv"
    fi
done
echo "CSV files in $OUT"
