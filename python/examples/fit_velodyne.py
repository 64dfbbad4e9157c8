#!/usr/bin/env python3
"""Fits a shared Velodyne HDL-32 scan with gmmx and plots the occupied GMM's 1-sigma ellipsoids over
the points (top view and side view). Skips with a message when ../shared/data is absent.

Usage: fit_velodyne.py [SCAN.pcd] [--out FIGURE.png]
(with the build tree: PYTHONPATH=build/release/python /usr/bin/python3 python/examples/fit_velodyne.py)
"""

import argparse
import os
import sys

import numpy as np

import gmmx

DEFAULT_SCAN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../../shared/data/velodyne-hdl32/251370668.pcd")


def ellipse(mean2, cov2, n=48):
    """The 1-sigma ellipse of a 2-D Gaussian as an (n, 2) polyline."""
    vals, vecs = np.linalg.eigh(cov2)
    t = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    return mean2 + (circle * np.sqrt(np.maximum(vals, 0))) @ vecs.T


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scan", nargs="?", default=DEFAULT_SCAN)
    ap.add_argument("--out", default="velodyne_gmm.png")
    ap.add_argument("--rmax", type=float, default=20.0, help="mapping range r_max in m (the HDL-32 sees far)")
    args = ap.parse_args(argv)
    if not os.path.exists(args.scan):
        print(f"fit_velodyne: {args.scan} is absent; skipping")
        return 0
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = gmmx.read_point_cloud(args.scan)
    kf = gmmx.fit_scan(points, config={"sensor": {"r_max_m": args.rmax}})
    g = kf.occupied
    print(f"{args.scan}: {len(points)} points -> {len(g)} occupied and {len(kf.free)} free components "
          f"({gmmx.Runtime().describe()})")

    near = points[np.linalg.norm(points, axis=1) < args.rmax]
    fig, axes = plt.subplots(1, 2, figsize=(14, 6))
    for ax, (i, j), title in ((axes[0], (0, 1), "top view (x, y)"), (axes[1], (0, 2), "side view (x, z)")):
        ax.scatter(near[:, i], near[:, j], s=0.2, c="0.6", rasterized=True)
        for mu, cov, w in zip(g.means, g.covariances, g.weights):
            e = ellipse(mu[[i, j]], cov[np.ix_([i, j], [i, j])])
            ax.plot(e[:, 0], e[:, 1], color="tab:red", lw=0.6, alpha=min(1.0, 0.3 + 30 * float(w)))
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlabel("m")
    fig.suptitle(f"gmmx: {len(g)} occupied components (1-sigma) over {len(near)} returns within {args.rmax:g} m")
    fig.tight_layout()
    fig.savefig(args.out, dpi=150)
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
