#!/bin/sh
# fuzz.sh - build and run pvr's libFuzzer harnesses (tests/fuzz/fuzz_*.c).
#
#   sh scripts/fuzz.sh [-t SECONDS] [-d DIR] [-j JOBS] [NAME...]
#
#   -t SECONDS  fuzzing time per harness (default $FUZZ_SECONDS, else 60);
#               0 = only replay the committed seeds (the regression check)
#   -d DIR      build and work directory (default $FUZZ_BUILD, else build-fuzz)
#   NAME        harnesses to run (default all): nrrd raw tf_json piece zmq_frame
#
# The library sources (lib/, lib/composite/, lib/io/ without the OIIO image
# I/O, which no harness needs) are compiled with clang and
# -fsanitize=fuzzer-no-link,address,undefined into DIR/obj; each harness
# links them with -fsanitize=fuzzer. The zmq harness compiles
# transports/zmq/zmq.c into itself (see fuzz_zmq_frame.c).
#
# Each run first replays every committed seed in tests/fuzz/NAME/ (valid
# inputs plus regression inputs of bugs once found), then fuzzes for the
# bounded time with DIR/corpus/NAME as the working corpus (new inputs go
# there, never into the source tree) and the seeds as a read-only second
# corpus. A crash leaves DIR/artifacts/NAME-crash-* and fails the run; add
# the input to tests/fuzz/NAME/ once fixed. A summary (runs, coverage,
# corpus size) goes to DIR/fuzz-summary.txt and stdout. Exit 0 when no
# harness found anything.
set -u
cd "$(dirname "$0")/.." || exit 2
SECS=${FUZZ_SECONDS:-60}
DIR=${FUZZ_BUILD:-build-fuzz}
CLANG=${FUZZ_CC:-clang}
while getopts t:d: o; do
    case $o in
    t) SECS=$OPTARG ;;
    d) DIR=$OPTARG ;;
    *) echo "usage: $0 [-t SECONDS] [-d DIR] [NAME...]" >&2; exit 2 ;;
    esac
done
shift $((OPTIND - 1))
ALL="nrrd raw tf_json piece zmq_frame"
NAMES=${*:-$ALL}

command -v "$CLANG" >/dev/null 2>&1 || { echo "fuzz: $CLANG not found (needs clang with libFuzzer)" >&2; exit 2; }

SAN="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
CFLAGS="-std=c99 -O1 -g -Wall -Wextra -Wno-unknown-pragmas -D_POSIX_C_SOURCE=200809L -DPVR_VERSION=\"0.1.0\" -Iinclude -Ilib"
PKGC() { pkg-config "$@" 2>/dev/null; }
CJSON_CFLAGS=$(PKGC --cflags libcjson)
ZMQ_CFLAGS=$(PKGC --cflags libzmq)
ZMQ_LIBS=$(PKGC --libs libzmq)
[ -n "$ZMQ_LIBS" ] || ZMQ_LIBS=-lzmq
# zmq.c uses libsodium directly (CURVE keys) when it is installed
if grep -q "<sodium.h>" transports/zmq/zmq.c 2>/dev/null; then ZMQ_LIBS="$ZMQ_LIBS $(PKGC --libs libsodium || echo -lsodium)"; fi
LIBS="-lteem -lcjson -lz -lm -lpthread"

mkdir -p "$DIR/obj" "$DIR/gen" "$DIR/bin" "$DIR/corpus" "$DIR/artifacts" || exit 2

# --- build ------------------------------------------------------------------
# Recompile a source when it, or any header it may include, is newer than
# its object (coarse but safe: headers are few).
HDR_NEWEST=$(ls -t include/pvr/*.h lib/*.h lib/*/*.h transports/zmq/*.h 2>/dev/null | head -1)
build_obj() { # src obj extra-flags
    if [ ! -f "$2" ] || [ "$1" -nt "$2" ] || [ "$HDR_NEWEST" -nt "$2" ]; then
        mkdir -p "$(dirname "$2")"
        echo "  CC  $1"
        $CLANG $CFLAGS $3 $SAN -fsanitize=fuzzer-no-link -c "$1" -o "$2" || return 1
    fi
    return 0
}
fail=0
if [ ! -x "$DIR/host/bin2c" ] || [ tools/bin2c.c -nt "$DIR/host/bin2c" ]; then
    mkdir -p "$DIR/host" && cc -std=c99 -O2 tools/bin2c.c -o "$DIR/host/bin2c" || exit 2
fi
if [ ! -f "$DIR/gen/head_data.c" ] || [ data/headsq_64x64x93_int16.raw -nt "$DIR/gen/head_data.c" ]; then
    "$DIR/host/bin2c" pvri_head_data data/headsq_64x64x93_int16.raw > "$DIR/gen/head_data.c" || exit 2
fi
OBJS=""
for src in lib/*.c lib/composite/*.c lib/io/*.c transports/loop/*.c "$DIR/gen/head_data.c"; do
    case $src in lib/io/image_io.c) continue ;; esac
    obj="$DIR/obj/$(echo "$src" | sed "s|^$DIR/||; s|\.c$|.o|")"
    build_obj "$src" "$obj" "$CJSON_CFLAGS" || fail=1
    OBJS="$OBJS $obj"
done
[ $fail -eq 0 ] || { echo "fuzz: library build failed" >&2; exit 1; }
for n in $NAMES; do
    h="tests/fuzz/fuzz_$n.c"
    [ -f "$h" ] || { echo "fuzz: no harness $h" >&2; exit 2; }
    bin="$DIR/bin/fuzz_$n"
    extra=""; xlibs=""
    [ "$n" = zmq_frame ] && { extra="$ZMQ_CFLAGS"; xlibs="$ZMQ_LIBS"; }
    newer=0
    [ ! -x "$bin" ] && newer=1
    for f in "$h" $OBJS transports/zmq/zmq.c; do [ "$f" -nt "$bin" ] && newer=1; done
    if [ $newer -eq 1 ]; then
        echo "  LD  $bin"
        $CLANG $CFLAGS $extra $SAN -fsanitize=fuzzer "$h" $OBJS -o "$bin" $xlibs $LIBS || { fail=1; continue; }
    fi
done
[ $fail -eq 0 ] || { echo "fuzz: harness build failed" >&2; exit 1; }

# --- run --------------------------------------------------------------------
BASE_ASAN="detect_leaks=1:allocator_may_return_null=1:abort_on_error=0${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$(pwd)/tests/fuzz/lsan.supp:print_suppressions=0"
SUM="$DIR/fuzz-summary.txt"
: > "$SUM"
bad=""
for n in $NAMES; do
    bin="$DIR/bin/fuzz_$n"
    seeds="tests/fuzz/$n"
    work="$DIR/corpus/$n"
    log="$DIR/fuzz-$n.log"
    mkdir -p "$work"
    # Teem has no frame pointers: the leak suppression for it (lsan.supp)
    # needs the slow unwinder to see its frames.
    ASAN_OPTIONS=$BASE_ASAN
    [ "$n" = nrrd ] && ASAN_OPTIONS="$BASE_ASAN:fast_unwind_on_malloc=0"
    export ASAN_OPTIONS
    # 1. regression: every committed seed, once
    nseeds=$(ls "$seeds" 2>/dev/null | wc -l)
    if [ "$nseeds" -gt 0 ]; then
        if ! timeout -k 5 300 "$bin" -rss_limit_mb=2560 -timeout=20 "$seeds"/* > "$log.seeds" 2>&1; then
            echo "fuzz $n: a committed seed fails (see $log.seeds)"
            grep -E "ERROR|runtime error|SUMMARY|Running:" "$log.seeds" | tail -8
            bad="$bad $n"
            continue
        fi
    fi
    [ "$SECS" -gt 0 ] || { printf '%-10s seeds %3d replayed ok\n' "$n" "$nseeds" | tee -a "$SUM"; continue; }
    # 2. bounded fuzzing
    timeout -k 10 $((SECS + 120)) "$bin" -max_total_time="$SECS" -rss_limit_mb=2560 -timeout=20 \
        -max_len=65536 -print_final_stats=1 -artifact_prefix="$DIR/artifacts/$n-" \
        "$work" "$seeds" > "$log" 2>&1
    rc=$?
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    last=$(grep -E "^#[0-9]+" "$log" | tail -1)
    cov=$(echo "$last" | sed -n 's/.* cov: \([0-9]*\).*/\1/p')
    ft=$(echo "$last" | sed -n 's/.* ft: \([0-9]*\).*/\1/p')
    corp=$(echo "$last" | sed -n 's/.* corp: \([0-9]*\).*/\1/p')
    printf '%-10s %ss  runs %-9s cov %-5s ft %-6s corpus %-5s seeds %-3s %s\n' "$n" "$SECS" "${runs:-?}" \
        "${cov:-?}" "${ft:-?}" "${corp:-?}" "$nseeds" "$([ $rc -eq 0 ] && echo ok || echo "FOUND (exit $rc)")" |
        tee -a "$SUM"
    if [ $rc -ne 0 ]; then
        grep -E "ERROR|runtime error|SUMMARY|Test unit written|artifact" "$log" | head -8
        bad="$bad $n"
    fi
done
rm -f /tmp/pvr-fuzz-*-[0-9]*.nrrd /tmp/pvr-fuzz-*-[0-9]*.raw 2>/dev/null
[ -z "$bad" ] || { echo "fuzz: findings in:$bad (logs and artifacts in $DIR)"; exit 1; }
echo "fuzz: no findings"
exit 0
