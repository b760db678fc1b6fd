#!/bin/sh
# make mutate: mutation testing of the core files with the suites as the
# oracle (issue 15). Not part of CI: a full run takes hours on 2 cores.
#
#   sh scripts/mutate.sh [FILE...]
#
# Mutants come from PyPI's universalmutator (C rules; installed with pip
# when missing). For every FILE (default: the list below) it samples up to
# MUTATE_SAMPLE mutants (default 25, MUTATE_SEED picks them; 0 = all), and
# for each one, in a private copy of the tree (the working tree is never
# touched):
#   1. builds it (a mutant that does not compile is "invalid");
#   2. compares the object file with the original's, debug info stripped:
#      the same code is "equivalent" and not run;
#   3. runs the suites that cover FILE (SUITES_FOR below) under a bound:
#      any failure "kills" the mutant; all green means it "survived".
# Prints every survivor as a diff and the score killed / (killed +
# survived), and keeps the report in build/mutate/report.txt.
#
# Transports: only the frame/message checks are mutated (the line ranges
# come from the functions named in RANGES), as the issue asks.
set -u
cd "$(dirname "$0")/.." || exit 2
SRC=$(pwd)
SAMPLE=${MUTATE_SAMPLE:-25}
SEED=${MUTATE_SEED:-1}
BOUND=${MUTATE_BOUND:-1200}
OUT="$SRC/build/mutate"
mkdir -p "$OUT"

if ! command -v mutate >/dev/null 2>&1; then
    echo "mutate: installing universalmutator from PyPI"
    pip install -q universalmutator || pip install -q --user universalmutator || {
        echo "mutate: cannot install universalmutator (pip)" >&2
        exit 2
    }
fi

FILES=${*:-"lib/brick.c lib/emptyspace.c lib/raycast.c lib/render_params.c lib/composite.c lib/composite/bswap.c lib/composite/direct.c lib/composite/serial.c
lib/decomp.c lib/io/nrrd.c lib/io/raw.c lib/io/tf_json.c lib/io/image_io.c lib/io/io_common.c
transports/zmq/zmq.c transports/shm/shm.c transports/mpi/mpi.c"}

# The suites that cover a file (MUTATE_SUITES overrides): the ones that
# exercise it directly, not the whole tree, so a mutant costs minutes.
suites_for() {
    if [ -n "${MUTATE_SUITES:-}" ]; then echo "$MUTATE_SUITES"; return; fi
    case "$1" in
    lib/brick.c|lib/emptyspace.c|lib/raycast*.c|lib/render_params.c) echo "core skip" ;;
    lib/composite*) echo "inproc sparse" ;;
    lib/decomp.c) echo "core inproc" ;;
    lib/io/*) echo "io cli" ;;
    transports/zmq/*) echo "zmq" ;;
    transports/shm/*) echo "transport" ;;
    transports/mpi/*) echo "mpi" ;;
    *) echo "core" ;;
    esac
}

# Line ranges to mutate (start,end) for files where only part counts: the
# functions that check what a peer sent.
ranges_for() {
    f=$1
    case "$f" in
    transports/zmq/zmq.c) fns="zmqtx_handle zmqtx_dispatch zmqtx_recv_one zmqtx_recv" ;;
    transports/shm/shm.c) fns="shmtx_queue_match shmtx_recv" ;;
    transports/mpi/mpi.c) fns="mpitx_recv mpitx_check_tag mpitx_sendrecv" ;;
    *) return 0 ;;
    esac
    for fn in $fns; do
        s=$(grep -n "^[a-z].*[ *]$fn(" "$f" | head -1 | cut -d: -f1)
        [ -n "$s" ] || continue
        e=$(awk -v s="$s" 'NR > s && /^}/ { print NR; exit }' "$f")
        [ -n "$e" ] && seq "$s" "$e"
    done
}

WORK=$(mktemp -d /tmp/pvr-mutate-XXXXXX)
cleanup() { rm -rf "$WORK"; }
trap cleanup EXIT INT TERM
# A private copy of the tree: PVR_BUILD_DIR inside the tests points here.
tar -C "$SRC" --exclude=./build --exclude=./build-san --exclude=./build-tsan --exclude=./build-fuzz \
    --exclude=./.git -cf - . | tar -C "$WORK" -xf -
cd "$WORK" || exit 2
echo "mutate: building the original in $WORK"
make -j2 all >"$OUT/build.log" 2>&1 || { echo "mutate: the original does not build" >&2; exit 2; }

report="$OUT/report.txt"
: >"$report"
killed=0; survived=0; invalid=0; equiv=0
for f in $FILES; do
    [ -f "$f" ] || { echo "mutate: no file $f" >&2; continue; }
    obj="build/obj/${f%.c}.o"
    strip --strip-debug -o "$OUT/orig.o" "$obj"
    md="$OUT/mutants/$(echo "$f" | tr / _)"
    rm -rf "$md"; mkdir -p "$md"
    lines=""
    r=$(ranges_for "$f")
    if [ -n "$r" ]; then
        echo "$r" >"$OUT/lines.txt"
        lines="--lines $OUT/lines.txt"
    fi
    # shellcheck disable=SC2086
    mutate "$f" c --noCheck --mutantDir "$md" $lines >/dev/null 2>&1
    ls "$md" | sort >"$OUT/all.txt"
    total=$(wc -l <"$OUT/all.txt")
    if [ "$SAMPLE" -gt 0 ] && [ "$total" -gt "$SAMPLE" ]; then
        # a fixed pseudo-random sample (MUTATE_SEED)
        awk -v seed="$SEED" 'BEGIN { srand(seed) } { print rand() "\t" $0 }' "$OUT/all.txt" | sort -k1,1 |
            cut -f2 | head -n "$SAMPLE" >"$OUT/pick.txt"
    else
        cp "$OUT/all.txt" "$OUT/pick.txt"
    fi
    echo "== $f: $total mutants, running $(wc -l <"$OUT/pick.txt") against: $(suites_for "$f")"
    cp "$f" "$OUT/orig.c"
    while read -r m; do
        cp "$md/$m" "$f"
        d=$(diff "$OUT/orig.c" "$f" | grep '^[<>]' | head -4 | tr '\n' ' ')
        ln=$(diff "$OUT/orig.c" "$f" | head -1 | sed 's/[^0-9].*//')
        if ! make -j2 all >"$OUT/mbuild.log" 2>&1; then
            st=invalid; invalid=$((invalid + 1))
        elif strip --strip-debug -o "$OUT/mut.o" "$obj" && cmp -s "$OUT/orig.o" "$OUT/mut.o"; then
            st=equivalent; equiv=$((equiv + 1))
        elif PVR_SUITES="$(suites_for "$f")" timeout -k 10 "$BOUND" sh tests/run.sh build >"$OUT/mrun.log" 2>&1; then
            st=SURVIVED; survived=$((survived + 1))
        else
            st=killed; killed=$((killed + 1))
        fi
        printf '%s\t%s:%s\t%s\n' "$st" "$f" "$ln" "$d" >>"$report"
        [ "$st" = SURVIVED ] && printf 'SURVIVED %s:%s  %s\n' "$f" "$ln" "$d"
        cp "$OUT/orig.c" "$f"
    done <"$OUT/pick.txt"
    make -j2 all >/dev/null 2>&1
done
run=$((killed + survived))
echo "mutate: $killed killed, $survived survived, $equiv equivalent (same object code), $invalid invalid"
if [ "$run" -gt 0 ]; then
    echo "mutate: score $((100 * killed / run))% of $run non-equivalent mutants killed (report: $report)"
fi
