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
    fig, ax = plt.subplots(figsize=(6, 5))
    sc = ax.scatter(x, y, c=c, s=30, cmap="viridis")
    cb = fig.colorbar(sc, ax=ax, label="largest stroke change over temperatures [mm]")
    cb.formatter.set_useOffset(False)
    cb.update_ticks()
    ax.set_xlabel("zenith cos(azimuth) [deg]")
    ax.set_ylabel("zenith sin(azimuth) [deg]")
    ax.set_aspect("equal")
    ax.set_title("fastcal diff: stroke change per apex")
    fig.tight_layout()
    fig.savefig(os.path.join(a.dir, "cap.png"), dpi=120)
    net_path = os.path.join(a.dir, "net.csv")
    if os.path.exists(net_path):
        net = read(net_path)
        e = summary.get("net_map_entry", {})
        fig, ax = plt.subplots(figsize=(6, 5))
        sc = ax.scatter([float(r["x_m"]) for r in net], [float(r["y_m"]) for r in net],
                        c=[float(r["change_m"]) * 1e3 for r in net], s=4, cmap="coolwarm")
        cb = fig.colorbar(sc, ax=ax, label="stroke change [mm]")
        cb.formatter.set_useOffset(False)
        cb.update_ticks()
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        ax.set_title("stroke change per actuator, apex (%.2f, %.2f) deg, %.1f degC" % (
            e.get("azimuth_deg", float("nan")), e.get("zenith_deg", float("nan")), e.get("temperature_c", float("nan"))))
        fig.tight_layout()
        fig.savefig(os.path.join(a.dir, "net.png"), dpi=120)


if __name__ == "__main__":
    main()
