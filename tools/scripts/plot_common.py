"""Figure helpers shared by the plotting scripts (plot_run.py, report.py)."""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save(fig, out_dir, name):
    """Writes fig as out_dir/name.png and .svg and closes it."""
    for ext in ("png", "svg"):
        fig.savefig(os.path.join(out_dir, f"{name}.{ext}"), dpi=120, bbox_inches="tight")
    plt.close(fig)


def finish_time_plot(fig, ax, ylabel, title, out_dir, name, log_y=False, **legend):
    """Labels a plot over time (s), with a grid and a legend, and saves it (save)."""
    if log_y:
        ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both" if log_y else "major", alpha=0.3)
    ax.legend(**legend)
    save(fig, out_dir, name)
