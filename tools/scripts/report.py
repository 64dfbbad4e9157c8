#!/usr/bin/python3
"""Report of a gmmx evaluation campaign (gmmx evaluate --out DIR): DIR/report.md and DIR/plots/.

Expects DIR/trials/<name>/{metrics.csv,summary.json} for every trial (summary.json keys: mode,
duration_s, bytes_sent, entropy_start_nats, entropy_end_nats, collisions, min_clearance_m; optional
planner, bytes_raw, start, seed, stage_profile, reachable_m3, time_to_coverage_s, complete_t_s) and optionally DIR/auc_study.json (windowed vs windowless
study). Puts the paper's figures (Tabib et al., RSS 2019, Section VI) beside gmmx's.
Usage: report.py DIR
"""
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import finish_time_plot  # noqa: E402

PAPER = {
    "bytes_mcg": 1.3e6,  # Section VI-A: data transferred after 1500 s
    "bytes_og": 204e6,
    "bytes_raw": 4.5e9,
    "auc_decrease_pct": 1.4,  # windowed vs windowless
    "fit_windowless_s": 1.22,
    "fit_windowed_s": 0.12,
}


def method_of(summary):
    """The method a trial ran: its map mode, with -nf for the nearest-frontier planner."""
    mode = summary["mode"]
    return mode + "-nf" if summary.get("planner", "csqmi") == "nearest-frontier" else mode


def mean_std(values):
    if not values:
        return float("nan"), float("nan")
    m = sum(values) / len(values)
    if len(values) < 2:
        return m, 0.0
    return m, math.sqrt(sum((v - m) ** 2 for v in values) / (len(values) - 1))


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in (rows[0].keys() if rows else []) if k}


def interp(ts, vs, t):
    if not ts:
        return float("nan")
    if t <= ts[0]:
        return vs[0]
    if t >= ts[-1]:
        return vs[-1]
    lo, hi = 0, len(ts) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ts[mid] <= t:
            lo = mid
        else:
            hi = mid
    a = (t - ts[lo]) / (ts[hi] - ts[lo]) if ts[hi] > ts[lo] else 0.0
    return vs[lo] + a * (vs[hi] - vs[lo])


def load_trials(root):
    trials_dir = os.path.join(root, "trials")
    if not os.path.isdir(trials_dir):
        raise SystemExit(f"{root}: no trials/ directory")
    trials = []
    for name in sorted(os.listdir(trials_dir)):
        d = os.path.join(trials_dir, name)
        if not os.path.isdir(d):
            continue  # per-trial logs sit beside the trial directories
        sp, mp = os.path.join(d, "summary.json"), os.path.join(d, "metrics.csv")
        if not (os.path.exists(sp) and os.path.exists(mp)):
            print(f"warning: {d} is incomplete (no summary.json or metrics.csv); skipped", file=sys.stderr)
            continue
        with open(sp) as f:
            summary = json.load(f)
        trials.append({"name": name, "summary": summary, "metrics": read_csv(mp)})
    if not trials:
        raise SystemExit(f"{root}: no complete trials")
    return trials


def fmt_bytes(b):
    if b != b:
        return "n/a"
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b:.0f} B"


def plot_mean_std(axis, trials, key, label, scale=1.0, hold=False):
    """Mean +- std over trials of a metrics column against time, up to the shortest trial's end, or
    with hold up to the longest one's, each trial's last value held after it ended (a run that
    stopped at "exploration complete" keeps its coverage)."""
    ends = [t["metrics"]["t"][-1] for t in trials]
    horizon = max(ends) if hold else min(ends)
    grid = [horizon * i / 200.0 for i in range(201)]
    mu, sd = [], []
    for g in grid:
        a, b = mean_std([scale * interp(t["metrics"]["t"], t["metrics"][key], g) for t in trials])
        mu.append(a)
        sd.append(b)
    axis.plot(grid, mu, label=label)
    axis.fill_between(grid, [a - b for a, b in zip(mu, sd)], [a + b for a, b in zip(mu, sd)], alpha=0.25)


def main(argv):
    if len(argv) != 2:
        raise SystemExit(__doc__)
    root = argv[1]
    trials = load_trials(root)
    plots = os.path.join(root, "plots")
    os.makedirs(plots, exist_ok=True)
    for t in trials:
        t["method"] = method_of(t["summary"])
    modes = sorted({t["method"] for t in trials})
    by_mode = {m: [t for t in trials if t["method"] == m] for m in modes}

    lines = ["# gmmx evaluation report", ""]
    lines.append(f"{len(trials)} trials: " + ", ".join(f"{m.upper()} x {len(by_mode[m])}" for m in modes) + ".")
    lines.append("")

    # Data transferred and entropy.
    lines += ["## Data transferred and entropy", "",
              "| method | trials | duration s | bytes sent (mean +- std) | paper at 1500 s | entropy reduction nats (mean +- std) | collisions | min clearance m |",
              "|---|---|---|---|---|---|---|---|"]
    reductions = {}
    for m in modes:
        ts = by_mode[m]
        b_mean, b_std = mean_std([t["summary"]["bytes_sent"] for t in ts])
        red = [t["summary"]["entropy_start_nats"] - t["summary"]["entropy_end_nats"] for t in ts]
        r_mean, r_std = mean_std(red)
        reductions[m] = r_mean
        dur = mean_std([t["summary"]["duration_s"] for t in ts])[0]
        coll = sum(int(t["summary"]["collisions"]) for t in ts)
        clear = min(float(t["summary"]["min_clearance_m"]) for t in ts)
        paper = fmt_bytes(PAPER.get(f"bytes_{m}", float("nan")))  # the paper's methods only (mcg, og)
        lines.append(f"| {m.upper()} | {len(ts)} | {dur:.0f} | {fmt_bytes(b_mean)} +- {fmt_bytes(b_std)} | {paper} | "
                     f"{r_mean:.4g} +- {r_std:.3g} | {coll} | {clear:.3f} |")
    raw = [t["summary"]["bytes_raw"] for t in trials if "bytes_raw" in t["summary"]]
    if raw:
        rm, rs = mean_std(raw)
        lines.append(f"| raw scans | {len(raw)} | | {fmt_bytes(rm)} +- {fmt_bytes(rs)} | {fmt_bytes(PAPER['bytes_raw'])} | | | |")
    lines.append("")
    if "mcg" in by_mode and "og" in by_mode:
        bm = mean_std([t["summary"]["bytes_sent"] for t in by_mode["mcg"]])[0]
        bo = mean_std([t["summary"]["bytes_sent"] for t in by_mode["og"]])[0]
        if bm > 0:
            lines.append(f"OG sends {bo / bm:.1f}x the bytes of MCG (paper: {PAPER['bytes_og'] / PAPER['bytes_mcg']:.0f}x).")
        if reductions.get("og"):
            lines.append(f"MCG's entropy reduction is {100.0 * reductions['mcg'] / reductions['og']:.1f}% of OG's.")
        lines.append("")

    # Coverage of the reachable free space (ground truth flood fill): time to each share, per start
    # and over all starts and seeds.
    levels = ["50", "80", "90", "95", "99"]
    have_cov = [t for t in trials if t["summary"].get("reachable_m3", 0) > 0]
    if have_cov:
        lines += ["## Coverage of the reachable volume", "",
                  "Time (s, mean +- std over trials) until the known share of the free space reachable from the start "
                  "(a flood fill of the world inside the bounds at 0.2 m) reaches each level; rows `all`: over every "
                  "start and seed; n/r (k/n): reached by k of n trials only, the mean over those k.", "",
                  "| start | method | trials | reachable m3 | " + " | ".join(f"{l}%" for l in levels) +
                  " | complete s | collisions |",
                  "|---|---|---|---|" + "---|" * len(levels) + "---|---|"]

        def coverage_row(label, m, ts):
            cells = []
            for l in levels:
                vals = [t["summary"]["time_to_coverage_s"].get(l, -1) for t in ts]
                got = [v for v in vals if v >= 0]
                if not got:
                    cells.append("n/r")
                    continue
                a, b = mean_std(got)
                cells.append(f"{a:.0f} +- {b:.0f}" + ("" if len(got) == len(vals) else f" n/r ({len(got)}/{len(vals)})"))
            comp = [t["summary"].get("complete_t_s", -1) for t in ts]
            done = [c for c in comp if c >= 0]
            comp_s = "n/r" if not done else "%.0f" % mean_std(done)[0] + ("" if len(done) == len(comp) else f" ({len(done)}/{len(comp)})")
            reach = mean_std([t["summary"]["reachable_m3"] for t in ts])[0]
            coll = sum(int(t["summary"]["collisions"]) for t in ts)
            return f"| {label} | {m.upper()} | {len(ts)} | {reach:.0f} | " + " | ".join(cells) + f" | {comp_s} | {coll} |"

        starts = sorted({int(t["summary"].get("start", -1)) for t in have_cov})
        for k in starts:
            for m in modes:
                ts = [t for t in have_cov if int(t["summary"].get("start", -1)) == k and t["method"] == m]
                if ts:
                    lines.append(coverage_row(str(k), m, ts))
        if len(starts) > 1:
            for m in modes:
                ts = [t for t in have_cov if t["method"] == m]
                if ts:
                    lines.append(coverage_row("all", m, ts))
        lines.append("")
        fig, ax = plt.subplots(figsize=(6, 4))
        for m in modes:
            ts = [t for t in have_cov if t["method"] == m and "coverage" in t["metrics"]]
            if ts:
                plot_mean_std(ax, ts, "coverage", m.upper(), scale=100.0, hold=True)
        finish_time_plot(fig, ax, "reachable volume known (%)", "Coverage of the reachable volume, mean +- std", plots,
                         "coverage")
        lines += ["![coverage](plots/coverage.png)", ""]

    # Entropy mean +- std over time per method.
    fig, ax = plt.subplots(figsize=(6, 4))
    fig2, ax2 = plt.subplots(figsize=(6, 4))
    for m in modes:
        for key, axis in (("entropy_nats", ax), ("bytes_sent", ax2)):
            plot_mean_std(axis, by_mode[m], key, m.upper())
    finish_time_plot(fig, ax, "map entropy (nats)", "Map entropy, mean +- std", plots, "entropy")
    finish_time_plot(fig2, ax2, "cumulative bytes sent", "Data transferred, mean +- std", plots, "data", log_y=True)
    lines += ["![entropy](plots/entropy.png) ![data](plots/data.png)", ""]

    # Windowed vs windowless AUC study.
    auc_path = os.path.join(root, "auc_study.json")
    if os.path.exists(auc_path):
        with open(auc_path) as f:
            study = json.load(f)
        lines += ["## Windowed vs windowless GMMs (reconstruction ROC AUC)", "",
                  "| resolution m | AUC windowed | AUC windowless | decrease % |", "|---|---|---|---|"]
        for row in study.get("rows", []):
            w, wl = row["auc_windowed"], row["auc_windowless"]
            dec = 100.0 * (wl - w) / wl if wl else float("nan")
            lines.append(f"| {row['resolution_m']:.2g} | {w:.4f} | {wl:.4f} | {dec:.2f} |")
        lines.append("")
        lines.append(f"Fit time per scan: windowed {study.get('fit_windowed_s', float('nan')):.4f} s, windowless "
                     f"{study.get('fit_windowless_s', float('nan')):.4f} s (paper: {PAPER['fit_windowed_s']} s vs "
                     f"{PAPER['fit_windowless_s']} s on a 4-core i7-6500U; AUC decrease {PAPER['auc_decrease_pct']}%).")
        lines.append("")

    # Per-stage timings.
    stages = {}
    for t in trials:
        for row in t["summary"].get("stage_profile", []):
            stages.setdefault((t["method"], row["name"]), []).append(row)
    if stages:
        lines += ["## Per-stage timings (mean over trials)", "", "| method | stage | calls | mean ms | p95 ms |",
                  "|---|---|---|---|---|"]
        for (m, name), rows in sorted(stages.items()):
            calls = mean_std([r["calls"] for r in rows])[0]
            mean_ms = mean_std([1e3 * r["mean_s"] for r in rows])[0]
            p95_ms = mean_std([1e3 * r["p95_s"] for r in rows])[0]
            lines.append(f"| {m.upper()} | {name} | {calls:.0f} | {mean_ms:.3f} | {p95_ms:.3f} |")
        lines.append("")

    out = os.path.join(root, "report.md")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"report written to {out}")


if __name__ == "__main__":
    main(sys.argv)
