#!/bin/sh
# make test-loaded: the whole suite while a CPU hog runs on every core, as
# on a CI machine that other jobs share. A test that depends on timing
# (a short budget, a sleep standing in for an event) fails here first.
#   sh scripts/test-loaded.sh [BUILD]
BUILD=${1:-build}
cd "$(dirname "$0")/.." || exit 2
n=$(nproc 2>/dev/null || echo 2)
pids=""
stop() {
    # shellcheck disable=SC2086
    [ -n "$pids" ] && kill $pids 2>/dev/null
    pids=""
}
trap stop EXIT INT TERM
i=0
while [ "$i" -lt "$n" ]; do
    sh -c 'while :; do :; done' &
    pids="$pids $!"
    i=$((i + 1))
done
echo "test-loaded: $n CPU hogs running (pids$pids)"
sh tests/run.sh "$BUILD"
rc=$?
stop
exit $rc
