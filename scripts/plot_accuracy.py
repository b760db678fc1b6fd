#!/usr/bin/env python3
"""Pareto plot of pvr-bench accuracy: time against RMSE, one panel per scene,
one front per shading mode (each mode is measured against its own converged
reference; the dotted line per mode is ten times that reference's own error
estimate, below which a point's RMSE is not resolved).

usage: plot_accuracy.py ACCURACY.csv OUT.png
"""
import csv
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = list(csv.DictReader(open(sys.argv[1])))
scenes = list(dict.fromkeys(r["scene"] for r in rows))
colors = {"phong": "tab:red", "gouraud": "tab:blue", "none": "tab:green"}
fig, axes = plt.subplots(1, len(scenes), figsize=(5 * len(scenes), 4.2), squeeze=False)
for ax, sc in zip(axes[0], scenes):
    pts = [r for r in rows if r["scene"] == sc]
    for sh, col in colors.items():
        for pi, mk in (("0", "o"), ("1", "^")):
            sel = [r for r in pts if r["shading"] == sh and r["preint"] == pi]
            if sel:
                ax.scatter([float(r["time_s"]) * 1e3 for r in sel], [float(r["rmse"]) for r in sel], s=14,
                           c=col, marker=mk, alpha=0.45,
                           label=f"{sh}{' preint' if pi == '1' else ''}")
    for sh, col in colors.items():
        front = sorted((r for r in pts if r["pareto"] == "1" and r["shading"] == sh), key=lambda r: float(r["time_s"]))
        if not front:
            continue
        ax.plot([float(r["time_s"]) * 1e3 for r in front], [float(r["rmse"]) for r in front], "-", c=col, lw=1.3,
                label=f"{sh} front")
        for r in front[:: max(1, len(front) // 3)]:
            ax.annotate(f"r{r['rate']} ss{r['supersample']}{' pi' if r['preint'] == '1' else ''}",
                        (float(r["time_s"]) * 1e3, float(r["rmse"])), fontsize=6, xytext=(3, 3),
                        textcoords="offset points", color=col)
    if pts and "ref_est" in pts[0]:
        for sh, col in colors.items():
            est = [float(r["ref_est"]) for r in pts if r["shading"] == sh]
            if est:
                ax.axhline(10 * max(est), color=col, ls=":", lw=0.9, alpha=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time (ms, median of 3)")
    ax.set_ylabel("RMSE vs reference")
    ax.set_title(sc)
    ax.grid(True, which="both", alpha=0.3)
axes[0][0].legend(fontsize=7, loc="best")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110)
