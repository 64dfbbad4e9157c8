#!/usr/bin/python3
"""Plots of one exploration run (gmmx explore --out DIR), as PNG and SVG in DIR/plots/.

  entropy.{png,svg}      map entropy over time (paper Fig. 7a-b)
  data.{png,svg}         cumulative data transferred, log axis (Figs. 7d, 10b)
  bitrate.{png,svg}      bit rate, log axis, Mars link bounds 500 and 32,000 bit/s (Fig. 10c): from
                         DIR/link.csv the 30 s moving average and the cumulative average of what was
                         sent, and with a limited link (--link-rate) what arrived and the bytes queued

Reads DIR/metrics.csv (columns t, entropy_nats, explored_m3, bytes_sent first) and, when present,
DIR/summary.json and DIR/link.csv (sent_t, delivered_t, kind, version, id, bytes; delivered_t -1:
still queued at the end). Usage: plot_run.py DIR [DIR ...] (several runs are overlaid, labelled by mode).
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import finish_time_plot  # noqa: E402

MARS_LINK_BPS = (500.0, 32000.0)  # Mars-to-Earth direct link, paper Section I
MOVING_AVERAGE_S = 30  # window of the bit-rate plot's moving average: several keyframes at 1 m/s


def read_metrics(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no rows")
    for key in ("t", "entropy_nats", "explored_m3", "bytes_sent"):
        if key not in rows[0]:
            raise SystemExit(f"{path}: missing column {key}")
    cols = {k: [float(r[k]) for r in rows] for k in rows[0].keys() if k}
    return cols


def label_of(run_dir):
    summary = os.path.join(run_dir, "summary.json")
    if os.path.exists(summary):
        with open(summary) as f:
            s = json.load(f)
        return s.get("mode", os.path.basename(run_dir)).upper()
    return os.path.basename(os.path.normpath(run_dir))


def bitrate(t, cum_bytes):
    """Bits per second in 1 s bins from cumulative bytes sampled at times t."""
    out_t, out_r = [], []
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        if dt <= 0:
            continue
        out_t.append(t[i])
        out_r.append(8.0 * (cum_bytes[i] - cum_bytes[i - 1]) / dt)
    return out_t, out_r


def read_link(path):
    """(sent_t, delivered_t, bytes) of every message of DIR/link.csv, or None without the file."""
    if not os.path.exists(path):
        return None
    with open(path, newline="") as f:
        return [(float(r["sent_t"]), float(r["delivered_t"]), int(r["bytes"])) for r in csv.DictReader(f)]


def link_series(messages, t_end):
    """Per second k = 0 .. t_end: 30 s moving average of bits sent and delivered, the cumulative
    average sent, and the bytes queued at the end of second k (sent, not yet delivered)."""
    n = int(t_end) + 1
    sent, delivered, queue_delta = [0.0] * n, [0.0] * n, [0.0] * (n + 1)
    for ts, td, b in messages:
        k = min(int(ts), n - 1)
        sent[k] += 8.0 * b
        queue_delta[k] += b
        if td >= 0:
            kd = int(td)
            if kd < n:
                delivered[kd] += 8.0 * b
            queue_delta[min(kd, n)] -= b
    def moving(x):
        out, acc = [], 0.0
        for k in range(n):
            acc += x[k] - (x[k - MOVING_AVERAGE_S] if k >= MOVING_AVERAGE_S else 0.0)
            out.append(acc / min(k + 1, MOVING_AVERAGE_S))
        return out
    cumulative, acc = [], 0.0
    for k in range(n):
        acc += sent[k]
        cumulative.append(acc / (k + 1))
    queue, q = [], 0.0
    for k in range(n):
        q += queue_delta[k]
        queue.append(q)
    return list(range(n)), moving(sent), moving(delivered), cumulative, queue


def plot_runs(run_dirs, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    runs = [(label_of(d), read_metrics(os.path.join(d, "metrics.csv"))) for d in run_dirs]

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, m in runs:
        ax.plot(m["t"], m["entropy_nats"], label=label)
    finish_time_plot(fig, ax, "map entropy (nats)", "Map entropy", out_dir, "entropy")

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, m in runs:
        t = [x for x, b in zip(m["t"], m["bytes_sent"]) if b > 0]
        b = [x for x in m["bytes_sent"] if x > 0]
        ax.plot(t, b, label=label)
    finish_time_plot(fig, ax, "cumulative data transferred (bytes)", "Data transferred", out_dir, "data", log_y=True)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    queue_ax = None
    for (label, m), d in zip(runs, run_dirs):
        link = read_link(os.path.join(d, "link.csv"))
        if link is None:  # no link log: the 1 s bins of metrics.csv
            t, r = bitrate(m["t"], m["bytes_sent"])
            pts = [(a, b) for a, b in zip(t, r) if b > 0]
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], label=label, linewidth=0.8)
            continue
        t, sent, delivered, cumulative, queue = link_series(link, max(m["t"]))
        line, = ax.plot(t, sent, label=f"{label} sent, {MOVING_AVERAGE_S} s average", linewidth=1.0)
        ax.plot(t, cumulative, color=line.get_color(), linestyle=":", linewidth=1.5,
                label=f"{label} sent, cumulative average ({cumulative[-1]:.0f} bit/s)")
        if any(q > 0 for q in queue):
            ax.plot(t, delivered, color=line.get_color(), linestyle="-.", linewidth=1.0,
                    label=f"{label} delivered, {MOVING_AVERAGE_S} s average")
            if queue_ax is None:
                queue_ax = ax.twinx()
                queue_ax.set_ylabel("queued (kB)")
            queue_ax.fill_between(t, [q / 1e3 for q in queue], color=line.get_color(), alpha=0.15, step="post")
            queue_ax.set_ylim(bottom=0)
    for bound in MARS_LINK_BPS:
        ax.axhline(bound, color="k", linestyle="--", linewidth=1)
    ax.text(0.01, MARS_LINK_BPS[0], "500 bit/s", va="bottom", transform=ax.get_yaxis_transform())
    ax.text(0.01, MARS_LINK_BPS[1], "32,000 bit/s", va="bottom", transform=ax.get_yaxis_transform())
    finish_time_plot(fig, ax, "bit rate (bit/s)", "Bit rate with Mars link bounds", out_dir, "bitrate", log_y=True,
                     fontsize=7, loc="upper right")


def main(argv):
    if len(argv) < 2:
        raise SystemExit(__doc__)
    run_dirs = argv[1:]
    for d in run_dirs:
        if not os.path.exists(os.path.join(d, "metrics.csv")):
            raise SystemExit(f"{d}: no metrics.csv (is it a gmmx explore output directory?)")
    out_dir = os.path.join(run_dirs[0], "plots")
    plot_runs(run_dirs, out_dir)
    print(f"plots written to {out_dir}")


if __name__ == "__main__":
    main(sys.argv)
