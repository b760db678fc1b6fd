#!/usr/bin/env python3
"""Ratios from one pvr-bench composite --peer icet CSV (one run).

Per (size, empty %, p): pvr's best strategy over mpi (every row whose
strategy does not start with icet-), IceT's best strategy (icet-*, over
mpi), their ratio (goal <= 0.5), and pvr's best over zmq against pvr's
best over mpi (goal <= 1.5). Times are the CSV's frame_ms medians
(composite + gather to rank 0, max over ranks). Rows that failed their
check are left out and counted."""
import csv
import sys


def main(path):
    best = {}
    bad = 0
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["check"] != "pass":
                bad += 1
                continue
            peer = r["strategy"].startswith("icet-")
            kind = "icet" if peer else r["backend"]
            key = (int(r["width"]), int(r["height"]), int(r["empty_pct"]), int(r["p"]))
            t = float(r["composite_ms"])
            cur = best.setdefault(key, {}).get(kind)
            if cur is None or t < cur[0]:
                best[key][kind] = (t, r["strategy"])
    print("%-10s %5s %3s  %-22s %-24s %7s  %-22s %7s" % ("size", "empty", "p", "pvr mpi best (ms)", "IceT best (ms)",
                                                          "ratio", "pvr zmq best (ms)", "zmq/mpi"))
    for key in sorted(best):
        b = best[key]
        w, h, e, p = key

        def cell(k):
            return "%.3f %s" % b[k] if k in b else "-"

        r1 = "%.2f" % (b["mpi"][0] / b["icet"][0]) if "mpi" in b and "icet" in b else "-"
        r2 = "%.2f" % (b["zmq"][0] / b["mpi"][0]) if "mpi" in b and "zmq" in b else "-"
        print("%-10s %4d%% %3d  %-22s %-24s %7s  %-22s %7s" % ("%dx%d" % (w, h), e, p, cell("mpi"), cell("icet"), r1,
                                                               cell("zmq"), r2))
    if bad:
        print("(%d rows failed their check and were left out)" % bad)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "build/peers/icet.csv")
