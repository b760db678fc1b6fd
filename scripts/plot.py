#!/usr/bin/env python3
"""plot.py - PNG plots from the CSV files of pvr-bench.

    plot.py composite CSV OUTDIR [--sizes WxH,...] [--empty PCT,...]

composite: for each image size (default 512x512 when the CSV has it, else
every size in it) and each fraction of empty pixels (default 0 and 90, those
present), one PNG OUTDIR/composite_WxH_emptyPCT.png with two panels against
the process count p: the frame time (composite + gather, max over ranks,
median; log scale) with the memory-bandwidth bound of each strategy dotted,
and the bytes sent by the busiest rank. One colour per strategy, one marker
per backend; sparse pieces solid, dense (PVR_COMPOSITE_DENSE) dashed.
Prints the path of every file it writes. Needs matplotlib
(Debian: python3-matplotlib, installed by scripts/deps.sh).
"""
import csv
import os
import sys

STRAT_COLOR = {"serial": "tab:red", "direct-send": "tab:blue", "binary-swap": "tab:green"}
BACKEND_MARK = {"shm": "o", "zmq": "s", "mpi": "^"}


def die(msg):
    sys.stderr.write("plot.py: %s\n" % msg)
    sys.exit(1)


def read_rows(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        die("%s: %s" % (path, e.strerror))
    need = {"strategy", "backend", "p", "width", "height", "empty_pct", "composite_ms",
            "bytes_sent_max_rank", "bound_ms"}
    if rows and not need.issubset(rows[0].keys()):
        die("%s: missing columns %s" % (path, ", ".join(sorted(need - set(rows[0].keys())))))
    return rows


def composite(args):
    if len(args) < 2:
        die("usage: plot.py composite CSV OUTDIR [--sizes WxH,...] [--empty PCT,...]")
    path, outdir, rest = args[0], args[1], args[2:]
    sizes = empties = None
    while rest:
        if rest[0] == "--sizes" and len(rest) > 1:
            sizes = rest[1].split(",")
        elif rest[0] == "--empty" and len(rest) > 1:
            empties = [int(v) for v in rest[1].split(",")]
        else:
            die("unknown argument %r" % rest[0])
        rest = rest[2:]
    rows = read_rows(path)
    if not rows:
        die("%s: no rows" % path)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        die("matplotlib is not installed (apt-get install python3-matplotlib)")
    os.makedirs(outdir, exist_ok=True)
    have_sizes = sorted({"%sx%s" % (r["width"], r["height"]) for r in rows},
                        key=lambda s: [int(v) for v in s.split("x")])
    if sizes is None:
        sizes = ["512x512"] if "512x512" in have_sizes else have_sizes
    have_empty = sorted({int(r["empty_pct"]) for r in rows})
    if empties is None:
        empties = [e for e in (0, 90) if e in have_empty] or have_empty
    written = 0
    for size in sizes:
        for empty in empties:
            sel = [r for r in rows if "%sx%s" % (r["width"], r["height"]) == size
                   and int(r["empty_pct"]) == empty]
            if not sel:
                continue
            fig, (ax_t, ax_b) = plt.subplots(1, 2, figsize=(14, 5))
            keys = sorted({(r["strategy"], r["backend"], r.get("mode", "sparse")) for r in sel})
            for strat, backend, mode in keys:
                # bytes moved: sent through the transport, or read in place (shm)
                pts = sorted((int(r["p"]), float(r["composite_ms"]),
                              float(r["bytes_sent_max_rank"]) + float(r.get("bytes_in_place_max_rank") or 0))
                             for r in sel if r["strategy"] == strat and r["backend"] == backend
                             and r.get("mode", "sparse") == mode)
                ls = {"sparse": "-", "dense": "--"}.get(mode, "-.")
                kw = dict(color=STRAT_COLOR.get(strat, "tab:gray"), marker=BACKEND_MARK.get(backend, "x"),
                          linestyle=ls, label="%s %s %s" % (strat, backend, mode))
                ax_t.plot([q[0] for q in pts], [q[1] for q in pts], **kw)
                ax_b.plot([q[0] for q in pts], [q[2] / 1e6 for q in pts], **kw)
            for strat in sorted({r["strategy"] for r in sel}):
                bound = sorted({(int(r["p"]), float(r["bound_ms"])) for r in sel if r["strategy"] == strat
                                and r.get("mode", "sparse") == "sparse"})
                if bound:
                    ax_t.plot([q[0] for q in bound], [q[1] for q in bound], color=STRAT_COLOR.get(strat, "tab:gray"),
                              linestyle=":", linewidth=1.5, label="%s bandwidth bound" % strat)
            procs = sorted({int(r["p"]) for r in sel})
            for ax in (ax_t, ax_b):
                ax.set_xscale("log", base=2)
                ax.set_xticks(procs)
                ax.set_xticklabels([str(p) for p in procs])
                ax.set_xlabel("processes p")
                ax.grid(True, which="both", alpha=0.3)
            ax_t.set_yscale("log")
            ax_t.set_ylabel("composite + gather per frame [ms] (max over ranks, median)")
            ax_b.set_ylabel("bytes sent or read in place by the busiest rank per frame [MB]")
            ax_t.set_title("time, %s, %d%% empty" % (size, empty))
            ax_b.set_title("traffic, %s, %d%% empty" % (size, empty))
            ax_b.ticklabel_format(axis="y", style="plain", useOffset=False)
            ax_b.set_ylim(bottom=0)
            handles, labels = ax_t.get_legend_handles_labels()
            fig.legend(handles, labels, loc="center right", fontsize=7, frameon=False)
            fig.tight_layout(rect=(0, 0, 0.8, 1))
            out = os.path.join(outdir, "composite_%s_empty%d.png" % (size, empty))
            fig.savefig(out, dpi=110)
            plt.close(fig)
            print(out)
            written += 1
    if not written:
        die("%s: no rows for sizes %s and empty %s" % (path, ",".join(sizes), ",".join(map(str, empties))))


def main(argv):
    if len(argv) < 2 or argv[1] in ("-h", "--help"):
        sys.stdout.write(__doc__)
        return 0 if len(argv) >= 2 else 2
    if argv[1] == "composite":
        composite(argv[2:])
        return 0
    die("unknown plot %r (have: composite)" % argv[1])
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
