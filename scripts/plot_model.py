#!/usr/bin/env python3
"""Plots pvr-bench model's CSV: predicted composite + gather time against p
per strategy, one panel per image size, with the measured points (p <= 16)
drawn over their strategy's line."""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(path, outdir):
    rows = list(csv.DictReader(open(path, newline="")))
    sizes = sorted({(int(r["width"]), int(r["height"])) for r in rows if r["kind"] == "model"})
    fig, axes = plt.subplots(1, len(sizes), figsize=(5 * len(sizes), 4), squeeze=False)
    for ax, (w, h) in zip(axes[0], sizes):
        strats = sorted({r["strategy"] for r in rows if r["kind"] == "model"})
        for s in strats:
            pts = sorted((int(r["p"]), float(r["model_ms"])) for r in rows
                         if r["kind"] == "model" and r["strategy"] == s and int(r["width"]) == w and int(r["height"]) == h)
            line, = ax.plot([p for p, _ in pts], [t for _, t in pts], label=s)
            meas = [(int(r["p"]), float(r["measured_ms"])) for r in rows
                    if r["kind"] == "measured" and r["strategy"] == s and int(r["width"]) == w and int(r["height"]) == h]
            if meas:
                ax.scatter([p for p, _ in meas], [t for _, t in meas], color=line.get_color(), marker="o")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("p")
        ax.set_ylabel("composite + gather (ms)")
        ax.set_title("%dx%d (lines: model, dots: measured)" % (w, h))
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    out = os.path.join(outdir, "model.png")
    fig.savefig(out, dpi=90)
    print("plot:", out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
