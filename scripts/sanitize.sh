#!/bin/sh
# sanitize.sh - the TSan and valgrind runs behind `make tsan` / `make valgrind`
# (`make sanitize`, ASan+UBSan over the whole suite, is in the Makefile).
#
#   sh scripts/sanitize.sh tsan [DIR]        (DIR default build-tsan)
#   sh scripts/sanitize.sh valgrind [BUILD]  (BUILD default build)
#
# tsan: builds pvr-render and pvr-run with clang -fsanitize=thread into DIR
# and renders the built-in head over a matrix of settings that exercises
# every threaded path of the ray caster (macrocell build, gouraud
# preshading, supersampling, early termination on and off, both TFs, tiles)
# with OMP_NUM_THREADS=2, plus a 2-rank shm job. OpenMP: clang's libomp
# with the Archer tool (OMP_TOOL_LIBRARIES=libarcher.so) tells TSan about
# OpenMP's barriers and task edges, and ignore_noninstrumented_modules=1
# hides the runtime's own unannotated internals (what Archer asks for);
# that removes the libgomp/libomp false positives without a blanket
# suppression, so tsan.supp stays empty of pvr code.
# The Criterion suites cannot run under TSan here: Criterion's boxfort
# "inheritable arena" mmap fails in TSan's address layout ("Could not
# initialize inheritable arena"), so the renderer runs as a program.
#
# valgrind: memcheck with --leak-check=full --error-exitcode=1 on the demo
# render (pvr-render builtin:head --size 128x128), with the suppressions in
# scripts/valgrind.supp (third-party one-time allocations only; see there).
set -u
cd "$(dirname "$0")/.." || exit 2
mode=${1:-}
case $mode in
tsan)
    DIR=${2:-build-tsan}
    command -v clang >/dev/null 2>&1 || { echo "tsan: clang not found" >&2; exit 2; }
    ARCHER=$(ls /usr/lib/llvm-*/lib/libarcher.so 2>/dev/null | tail -1)
    env -u MAKEFLAGS make --no-print-directory BUILD="$DIR" CC=clang CXX=clang++ OPT="-O1 -g" SAN="-fsanitize=thread" \
        -j2 "$DIR/bin/pvr-render" "$DIR/bin/pvr-run" > "/tmp/pvr-tsan-build.$$.log" 2>&1 ||
        { tail -30 "/tmp/pvr-tsan-build.$$.log"; rm -f "/tmp/pvr-tsan-build.$$.log"; echo "tsan: build failed" >&2; exit 1; }
    rm -f "/tmp/pvr-tsan-build.$$.log"
    export OMP_NUM_THREADS=2
    [ -n "$ARCHER" ] && export OMP_TOOL_LIBRARIES="$ARCHER"
    [ -z "$ARCHER" ] && echo "tsan: libarcher.so not found; OpenMP reports may be false positives"
    export TSAN_OPTIONS="halt_on_error=0 exitcode=66 ignore_noninstrumented_modules=1 suppressions=$(pwd)/scripts/tsan.supp"
    out=$(mktemp -d /tmp/pvr-tsan-XXXXXX)
    bad=0; n=0
    run() { # label, then pvr-render arguments
        label=$1; shift
        n=$((n + 1))
        log="$out/run$n.log"
        "$@" > "$log" 2>&1
        rc=$?
        races=$(grep -c "WARNING: ThreadSanitizer" "$log")
        if [ "$rc" -ne 0 ] || [ "$races" -ne 0 ]; then
            echo "tsan: FAIL $label (exit $rc, $races reports)"
            grep -E "SUMMARY|^    #[0-3] " "$log" | head -12
            bad=$((bad + 1))
        else
            echo "tsan: ok   $label"
        fi
    }
    R="$DIR/bin/pvr-render"
    run "phong, ERT 0.99"            "$R" -q builtin:head -s 96x96 -j 2 -S phong -o "$out/a.png"
    run "gouraud, 2x2 supersample"   "$R" -q builtin:head -s 96x96 -j 2 -S gouraud -k 2 -o "$out/b.png"
    run "none, transparent, no ERT"  "$R" -q builtin:head -s 96x96 -j 2 -S none -t transparent -e 1 -o "$out/c.png"
    run "ml:48 rate 2, 3 frames"     "$R" -q builtin:ml:48 -s 80x64 -j 2 -r 2 -n 3 -o "$out/d.png"
    run "shm 2 ranks, binary-swap"   "$DIR/bin/pvr-run" -n 2 -t shm --timeout 60000 -- "$R" -q builtin:head -s 64x64 \
        -j 2 -n 2 -o "$out/e.png"
    rm -rf "$out"
    [ $bad -eq 0 ] || { echo "tsan: $bad of $n runs reported data races (or failed)"; exit 1; }
    echo "tsan: $n runs clean"
    ;;
valgrind)
    B=${2:-build}
    command -v valgrind >/dev/null 2>&1 || { echo "valgrind: not installed" >&2; exit 2; }
    out=$(mktemp -d /tmp/pvr-vg-XXXXXX)
    # OpenMP's worker pool stays alive past exit; 2 threads keep it short.
    OMP_NUM_THREADS=2 valgrind --tool=memcheck --leak-check=full --show-leak-kinds=definite,indirect,possible \
        --errors-for-leak-kinds=definite,indirect,possible --error-exitcode=1 \
        --suppressions=scripts/valgrind.supp --num-callers=30 --log-file="$out/vg.log" \
        "$B/bin/pvr-render" builtin:head --size 128x128 -j 2 -o "$out/demo.png"
    rc=$?
    grep -E "ERROR SUMMARY|definitely lost|indirectly lost|possibly lost|still reachable|suppressed:" "$out/vg.log"
    [ -s "$out/demo.png" ] || { echo "valgrind: no image written"; rc=1; }
    if [ $rc -ne 0 ]; then
        sed -n '1,80p' "$out/vg.log"
        echo "valgrind: FAIL (log kept in $out/vg.log)"
        exit 1
    fi
    rm -rf "$out"
    echo "valgrind: memcheck clean"
    ;;
*)
    echo "usage: $0 tsan [DIR] | valgrind [BUILD]" >&2
    exit 2
    ;;
esac
