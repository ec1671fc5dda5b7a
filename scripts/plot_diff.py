#!/usr/bin/env python3
"""PNG maps of `fastcal diff` (DIR/cap.csv, DIR/net.csv): the largest stroke change per
apex over the cap, and the change per actuator at one entry over the net."""
import argparse
import csv
import json
import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def scatter_map(path, x, y, c, size, cmap, label, xlabel, ylabel, title):
    """One colour-coded scatter map, equal axes, saved as the PNG `path`."""
    fig, ax = plt.subplots(figsize=(6, 5))
    sc = ax.scatter(x, y, c=c, s=size, cmap=cmap)
    cb = fig.colorbar(sc, ax=ax, label=label)
    cb.formatter.set_useOffset(False)
    cb.update_ticks()
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_aspect("equal")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", required=True)
    a = ap.parse_args()
    summary = json.load(open(os.path.join(a.dir, "diff.json")))
    cap = read(os.path.join(a.dir, "cap.csv"))
    # The cap: apex direction projected on the horizontal plane (zenith as radius).
    x = [float(r["zenith_deg"]) * math.cos(math.radians(float(r["azimuth_deg"]))) for r in cap]
    y = [float(r["zenith_deg"]) * math.sin(math.radians(float(r["azimuth_deg"]))) for r in cap]
    c = [float(r["max_change_m"]) * 1e3 for r in cap]
    scatter_map(os.path.join(a.dir, "cap.png"), x, y, c, 30, "viridis", "largest stroke change over temperatures [mm]",
                "zenith cos(azimuth) [deg]", "zenith sin(azimuth) [deg]", "fastcal diff: stroke change per apex")
    net_path = os.path.join(a.dir, "net.csv")
    if os.path.exists(net_path):
        net = read(net_path)
        e = summary.get("net_map_entry", {})
        scatter_map(os.path.join(a.dir, "net.png"), [float(r["x_m"]) for r in net], [float(r["y_m"]) for r in net],
                    [float(r["change_m"]) * 1e3 for r in net], 4, "coolwarm", "stroke change [mm]", "x [m]", "y [m]",
                    "stroke change per actuator, apex (%.2f, %.2f) deg, %.1f degC" % (
                        e.get("azimuth_deg", float("nan")), e.get("zenith_deg", float("nan")),
                        e.get("temperature_c", float("nan"))))


if __name__ == "__main__":
    main()
