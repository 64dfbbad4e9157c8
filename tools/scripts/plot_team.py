#!/usr/bin/python3
"""Plots of one team run (gmmx team --out DIR), as PNG and SVG in DIR/plots/.

  coverage.{png,svg}   the base station's coverage of the reachable volume over keyframe time
  bytes.{png,svg}      cumulative bytes each robot published (from robot_K/published.csv)

Usage: plot_team.py DIR [DIR ...] (several runs are overlaid, labelled by their robot count).
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(dirs):
    out = os.path.join(dirs[0], "plots")
    os.makedirs(out, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    for d in dirs:
        path = os.path.join(d, "base", "coverage.csv")
        if not os.path.exists(path):
            continue
        with open(os.path.join(d, "report.json")) as f:
            n = json.load(f)["robots"]
        r = rows(path)
        ax.plot([float(x["t_s"]) for x in r], [100 * float(x["coverage"]) for x in r], label=f"{n} robot(s)")
    ax.axhline(90, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("coverage of the reachable volume (%)")
    ax.legend()
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(os.path.join(out, f"coverage.{ext}"))
    fig, ax = plt.subplots(figsize=(6, 4))
    for d in dirs:
        for name in sorted(os.listdir(d)):
            path = os.path.join(d, name, "published.csv")
            if not name.startswith("robot_") or not os.path.exists(path):
                continue
            total, ts, cum = 0, [], []
            for x in rows(path):
                total += int(x["bytes"])
                ts.append(float(x["t_s"]))
                cum.append(total)
            ax.plot(ts, cum, label=f"{os.path.basename(os.path.normpath(d))}/{name}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bytes published")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(os.path.join(out, f"bytes.{ext}"))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1:])
