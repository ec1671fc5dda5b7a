#!/usr/bin/env python3
"""Example: query a fastcal database from Python and plot a stroke map (docs/python.md).

Usage: PYTHONPATH=<prefix>/lib/python3/dist-packages /usr/bin/python3 docs/stroke_map_example.py DB.h5 \
           [--azimuth-deg 30] [--zenith-deg 15] [--temperature-c 20] [--out stroke_map.png]

Plots the 2226 actuators at their base-node positions (x, y), coloured by the stroke the
database gives for one apex and temperature, and a second panel with S - S0 (the
deformation the controller commands relative to the base sphere).
"""
import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import fastcal  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("db")
    p.add_argument("--azimuth-deg", type=float, default=30.0)
    p.add_argument("--zenith-deg", type=float, default=15.0)
    p.add_argument("--temperature-c", type=float, default=20.0)
    p.add_argument("--out", default="stroke_map.png")
    a = p.parse_args()

    db = fastcal.open(a.db)
    strokes, flags = db.query(a.azimuth_deg, a.zenith_deg, a.temperature_c)
    if not flags["ok"]:
        sys.exit(f"refused: {flags['status']}: {flags['message']}")
    xyz = db.node_positions_m
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
    for ax, values, title in ((axes[0], strokes * 1e3, "stroke S [mm]"), (axes[1], (strokes - db.s0_m) * 1e3, "S - S0 [mm]")):
        sc = ax.scatter(xyz[:, 0], xyz[:, 1], c=values, s=4, cmap="viridis")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(title)
        fig.colorbar(sc, ax=ax, shrink=0.8)
    fig.suptitle(f"{db.identity['model_name']}: apex azimuth {a.azimuth_deg} deg, zenith {a.zenith_deg} deg, "
                 f"{a.temperature_c} degC (triangle {flags['triangle']})")
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
