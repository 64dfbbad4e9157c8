#!/usr/bin/python3
"""Rate-distortion plot of the link (gmmx evaluate): bits per component against the occupancy AUC of
the decoded map's reconstruction against the world (docs/link.md), one point per v2 coding of the
sweep and v1 (40 bytes a component) as the reference, with the AUC band v2 must stay in (v1 - 0.005).

Reads DIR/rate_distortion.json, writes DIR/plots/rate_distortion.{png,svg}. Usage: plot_rd.py DIR
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

AUC_TOLERANCE = 0.005  # issue #13: the base station's AUC within 0.005 of v1's


def coding_label(row):
    def one(q):
        return (f"{q['mean_step_m']:g} m, {q['log_sd_step']:g}, {q['ratio_step']:g}"
                f"{', floor %g' % q['ratio_floor_m'] if q['ratio_floor_m'] > 0 else ''}, {q['weight_bits']} b")
    c = row["coding"]
    return one(c["occupied"]) if c["occupied"] == c["free"] else one(c["occupied"]) + " / " + one(c["free"])


def main():
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    out = sys.argv[1]
    with open(os.path.join(out, "rate_distortion.json")) as f:
        data = json.load(f)
    rows = data["rows"]
    if not rows or rows[0]["format"] != "v1":
        raise SystemExit(f"{out}/rate_distortion.json: the first row must be v1")
    v1 = rows[0]
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.axhspan(v1["quality"]["auc"] - AUC_TOLERANCE, v1["quality"]["auc"], color="0.9", label="v1 AUC - 0.005")
    ax.scatter([v1["bits_per_component"]], [v1["quality"]["auc"]], marker="s", color="k", label="v1 (10 float32)")
    v2 = rows[1:]
    ax.scatter([r["bits_per_component"] for r in v2], [r["quality"]["auc"] for r in v2], color="C0", label="v2")
    for r in v2:
        ax.annotate(coding_label(r), (r["bits_per_component"], r["quality"]["auc"]), fontsize=6, xytext=(4, 2),
                    textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("bits per component (whole messages)")
    ax.set_ylabel("occupancy AUC against the world")
    ax.set_title(f"link rate-distortion, {data['keyframes']} keyframes")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    os.makedirs(os.path.join(out, "plots"), exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(os.path.join(out, "plots", f"rate_distortion.{ext}"), dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    main()
