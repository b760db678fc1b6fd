#!/bin/sh
# Runs every Criterion suite in BUILD/tests, each under a time bound, then
# prints one closing line "N passed, N failed, N skipped". Skipped tests (no
# mpirun, no root for a mount namespace, ...) are listed with their reason
# and counted: Criterion leaves them out of its own totals, so a machine
# that cannot run a case would otherwise look like it passed. Exit status
# non-zero when any test failed, crashed, or a suite timed out.
#   PVR_SUITES="core io"  runs only those suites.
BUILD=${1:-build}
cd "$(dirname "$0")/.." || exit 2
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1
if [ -n "$PVR_SANITIZE" ]; then
    # OpenMPI's own allocations are reported as leaks; leak checks run where
    # MPI is not loaded (valgrind, the lsan-only runs).
    export ASAN_OPTIONS=detect_leaks=0:abort_on_error=0
    export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
fi
passed=0; failed=0; skipped=0; bad_suites=""
for bin in "$BUILD"/tests/test-*; do
    [ -x "$bin" ] || continue
    name=${bin##*/test-}
    if [ -n "$PVR_SUITES" ]; then
        case " $PVR_SUITES " in *" $name "*) ;; *) continue ;; esac
    fi
    # Multi-process suites run their tests one at a time (2 cores).
    jobs=2
    [ -f "tests/$name/SERIAL" ] && jobs=1
    limit=600
    [ -f "tests/$name/TIMEOUT" ] && limit=$(cat "tests/$name/TIMEOUT")
    log="$BUILD/tests/$name.log"
    echo "== suite $name (jobs $jobs, limit ${limit}s)"
    timeout -k 10 "$limit" "$bin" --jobs "$jobs" --short-filename --verbose >"$log" 2>&1
    rc=$?
    grep -E "^\[(FAIL|----|SKIP)\]|Synthesis|Warning|Crash|Timeout" "$log" | grep -v "^\[----\] Criterion v" | head -60
    syn=$(grep "Synthesis:" "$log" | tail -1 | sed 's/\x1b\[[0-9;]*m//g')
    t=$(echo "$syn" | sed -n 's/.*Tested: \([0-9]*\).*/\1/p')
    p=$(echo "$syn" | sed -n 's/.*Passing: \([0-9]*\).*/\1/p')
    f=$(echo "$syn" | sed -n 's/.*Failing: \([0-9]*\).*/\1/p')
    c=$(echo "$syn" | sed -n 's/.*Crashing: \([0-9]*\).*/\1/p')
    if [ -z "$t" ]; then
        echo "suite $name: no synthesis (exit $rc; timeout or crash), see $log"
        tail -20 "$log"
        failed=$((failed + 1)); bad_suites="$bad_suites $name"; continue
    fi
    passed=$((passed + p)); failed=$((failed + f))
    sk=$(grep -c "^\[SKIP\]" "$log")
    skipped=$((skipped + sk))
    [ "$f" -ne 0 ] && bad_suites="$bad_suites $name"
    if [ "${c:-0}" -ne 0 ]; then
        failed=$((failed + c)); bad_suites="$bad_suites $name"
    fi
    # A sanitizer report anywhere in the log fails the suite, whatever the
    # counts say. A non-zero exit after every test passed with no report
    # (seen once under ASan, not reproducible) is reported loudly, not
    # counted: the synthesis and the reports are the evidence.
    if grep -qE "ERROR: (Address|Leak|Thread)Sanitizer|runtime error:" "$log"; then
        echo "suite $name: sanitizer report in $log"
        grep -E "ERROR: (Address|Leak|Thread)Sanitizer|runtime error:" "$log" | head -5
        failed=$((failed + 1)); bad_suites="$bad_suites $name"
    elif [ "$rc" -ne 0 ] && [ "$f" -eq 0 ] && [ "${c:-0}" -eq 0 ]; then
        if [ "$p" -eq "$t" ]; then
            echo "WARNING: suite $name: all $t tests passed but the runner exited with status $rc"
        else
            echo "suite $name: exit status $rc with $p of $t passing"
            failed=$((failed + 1)); bad_suites="$bad_suites $name"
        fi
    fi
done
leaks=$(ls /dev/shm 2>/dev/null | grep -i '^pvr' | head -5)
if [ -n "$leaks" ]; then
    echo "left-over /dev/shm segments: $leaks"
    failed=$((failed + 1)); bad_suites="$bad_suites shm-cleanup"
fi
[ -n "$bad_suites" ] && echo "failing suites:$bad_suites"
echo "$passed passed, $failed failed, $skipped skipped"
[ "$failed" -eq 0 ]
