#!/bin/sh
# Measures pvr-view (issue 13's "Measure"): frames per second it delivers
# for the CT head at 512^2 (full size) and 256^2 (the size while moving),
# in one process and on 4 shm ranks, and the latency from a mouse event to
# the new frame on screen in headless Chromium (tests/view/cdp_drive.py).
# The client asks for frames one after the other, turning the view 2
# degrees each time (as a drag does), JPEG at quality 85, over loopback.
#   sh scripts/view-measure.sh [BUILD] [FRAMES]     (prints a Markdown table)
set -e
BUILD=${1:-build}
N=${2:-40}
cd "$(dirname "$0")/.."
CT=data/cthead_256x256x113_uint16.nhdr
LOG=$(mktemp -d /tmp/pvr-view-measure-XXXXXX)
SPID=
trap '[ -n "$SPID" ] && kill -TERM $SPID 2>/dev/null; rm -rf "$LOG"' EXIT

start() { # start CMD...: in its own group, wait for the URL
    setsid "$@" > "$LOG/server.log" 2>&1 &
    SPID=$!
    i=0
    while ! grep -q "http://127.0.0.1:" "$LOG/server.log" 2>/dev/null; do
        i=$((i + 1)); [ $i -gt 400 ] && { cat "$LOG/server.log"; exit 1; }
        sleep 0.1
    done
    URL=$(grep -o "http://127.0.0.1:[0-9]*/" "$LOG/server.log" | head -1)
}
# pvr-view ends on SIGTERM; pvr-run ends its ranks on it
stop() { kill -TERM $SPID 2>/dev/null || true; wait $SPID 2>/dev/null || true; SPID=; }

fps() { # fps SIZE: frames/s over N sequential frames, and the server's phases
    python3 - "$URL" "$1" "$N" <<'EOF'
import json, sys, time, urllib.request
url, size, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def get(az):
    q = "render?az=%.1f&el=10&w=%d&h=%d&fmt=jpeg" % (az, size, size)
    with urllib.request.urlopen(url + q, timeout=60) as r:
        r.read()
        return json.loads(r.headers["X-Pvr-Timing"])
get(180)  # warm up
t0 = time.time(); tm = []
for k in range(n):
    tm.append(get(182 + 2 * k))
dt = time.time() - t0
med = lambda key: sorted(t[key] for t in tm)[len(tm) // 2]
print("%.1f|%.1f|%.1f|%.1f|%.1f" % (n / dt, med("render"), med("composite") + med("gather"), med("encode"), med("total")))
EOF
}

echo "| run | size | frames/s | render ms | composite+gather ms | encode ms | server total ms |"
echo "|---|---|---:|---:|---:|---:|---:|"
start "$BUILD/bin/pvr-view" --port 0 "$CT"
for s in 512 256; do echo "| 1 process | ${s}² | $(fps $s) |"; done
if command -v chromium >/dev/null 2>&1; then
    mkdir -p "$LOG/cdp"
    python3 tests/view/cdp_drive.py "$(command -v chromium)" "$URL" "$LOG/cdp" > "$LOG/lat1.json" || true
fi
stop
start "$BUILD/bin/pvr-run" -n 4 -t shm -- "$BUILD/bin/pvr-view" --transport shm --port 0 "$CT"
for s in 512 256; do echo "| 4 shm ranks | ${s}² | $(fps $s) |"; done
if command -v chromium >/dev/null 2>&1; then
    mkdir -p "$LOG/cdp4"
    python3 tests/view/cdp_drive.py "$(command -v chromium)" "$URL" "$LOG/cdp4" > "$LOG/lat4.json" || true
fi
stop
for f in lat1 lat4; do
    [ -s "$LOG/$f.json" ] || { echo "$f: no browser run (no Chromium?)"; continue; }
    python3 - "$LOG/$f.json" "$f" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1]))
l = sorted(j["lat_drag"])
who = "1 process" if sys.argv[2] == "lat1" else "4 shm ranks"
print("latency, mouse event to frame on screen (Chromium, 512² view, 256² frames while dragging, %s): "
      "median %.0f ms, max %.0f ms over %d frames; preset switch (full size) %.0f ms"
      % (who, l[len(l) // 2], l[-1], len(l), j["lat_preset"][-1]))
EOF
done
