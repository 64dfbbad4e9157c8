#!/usr/bin/python3
"""One picture of an exploration run (gmmx explore --out DIR): the resampled GMM map seen from above
with the vehicle's path, the map entropy over time and the data sent (MCG's keyframes against the
raw scans). README.md's picture is this script's output for a short run of the default world.

Reads DIR/map_cloud.ply (binary or ascii PLY with float x, y, z), DIR/trajectory.csv and
DIR/metrics.csv. Usage: overview_plot.py DIR --out FILE.png [--points N]
"""
import argparse
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PLY_TYPES = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "uchar": "u1", "uint8": "u1",
             "char": "i1", "int8": "i1", "ushort": "u2", "uint16": "u2", "short": "i2", "int16": "i2",
             "uint": "u4", "uint32": "u4", "int": "i4", "int32": "i4"}


def read_ply_xyz(path):
    """x, y, z of the vertex element of a PLY file (ascii or binary; no list properties in it)."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise SystemExit(f"{path}: not a PLY file")
        fmt, props, count, in_vertex = None, [], 0, False
        while True:
            line = f.readline()
            if not line:
                raise SystemExit(f"{path}: no end_header")
            words = line.decode("ascii", "replace").split()
            if not words:
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                in_vertex = words[1] == "vertex"
                if in_vertex:
                    count = int(words[2])
                elif count:
                    break  # elements after the vertices are not read
            elif words[0] == "property" and in_vertex:
                if words[1] == "list":
                    raise SystemExit(f"{path}: list property in the vertex element")
                props.append((words[2], PLY_TYPES[words[1]]))
            elif words[0] == "end_header":
                break
        while line.strip() != b"end_header":
            line = f.readline()
        names = [n for n, _ in props]
        if fmt == "ascii":
            data = np.loadtxt(f, max_rows=count, ndmin=2)
            cols = {n: data[:, i] for i, n in enumerate(names)}
        else:
            order = "<" if fmt == "binary_little_endian" else ">"
            dtype = np.dtype([(n, order + t) for n, t in props])
            data = np.frombuffer(f.read(dtype.itemsize * count), dtype=dtype, count=count)
            cols = {n: data[n] for n in names}
    return np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--out", required=True)
    ap.add_argument("--points", type=int, default=60000, help="map points drawn (a random subset)")
    args = ap.parse_args()

    traj = read_csv(f"{args.run_dir}/trajectory.csv")
    metrics = read_csv(f"{args.run_dir}/metrics.csv")
    cloud = read_ply_xyz(f"{args.run_dir}/map_cloud.ply")
    if len(cloud) > args.points:
        cloud = cloud[np.random.default_rng(0).choice(len(cloud), args.points, replace=False)]

    fig = plt.figure(figsize=(10, 4.2), dpi=90)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.15, 1])
    ax = fig.add_subplot(grid[:, 0])
    ax.scatter(cloud[:, 0], cloud[:, 1], c=cloud[:, 2], s=0.3, cmap="viridis", linewidths=0, rasterized=True)
    ax.plot(traj["x"], traj["y"], color="crimson", linewidth=1.4, label="vehicle path")
    ax.plot(traj["x"][:1], traj["y"][:1], "o", color="crimson", markersize=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("GMM map, resampled (colour: height)", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)

    t = metrics["t"]
    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, metrics["entropy_nats"] / 1e3, color="tab:blue")
    ax.set_ylabel("entropy (knats)")
    ax.set_title("map entropy", fontsize=10)
    ax.tick_params(labelbottom=False)

    ax = fig.add_subplot(grid[1, 1])
    ax.semilogy(t, np.maximum(metrics["bytes_sent"], 1) / 1e6, label="sent (GMM keyframes)", color="tab:green")
    if "bytes_raw" in metrics:
        ax.semilogy(t, np.maximum(metrics["bytes_raw"], 1) / 1e6, label="raw scans", color="tab:gray")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("data (MB)")
    ax.set_title("data transferred", fontsize=10)
    ax.legend(fontsize=8)

    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
