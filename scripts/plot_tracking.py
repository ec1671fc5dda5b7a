#!/usr/bin/python3
"""Figures of `fastcal track` (docs/tracking.md): the source's track on the calibrated
cap with the 26.4 deg (full aperture) and 40 deg (cap) circles; the largest actuator
speed over time against the tracking and slewing limits; and, with --h5 and --db, stroke
and speed maps of the net at three moments (start, middle, end of the track).

Usage: plot_tracking.py --track PREFIX [--h5 PREFIX.h5 --db DATABASE.h5] [--fig-dir DIR] [--name NAME]
       plot_tracking.py --slew PREFIX [--slew PREFIX2 ...] [--fig-dir DIR] [--name NAME]
Reads PREFIX.csv and PREFIX.json; writes NAME-cap.png, NAME-speed.png (and NAME-maps.png)
into --fig-dir (default: beside PREFIX); for slews (`fastcal slew --out PREFIX`), NAME-slew.png:
the largest actuator speed of each command sequence against the slewing limit. Needs Debian's python3 with python3-matplotlib,
python3-numpy (and python3-h5py for the maps); run it with /usr/bin/python3.
"""
import argparse
import csv
import json
import os
import sys

try:
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError as e:  # pragma: no cover
    sys.stderr.write("plot_tracking.py: needs numpy and matplotlib (%s); on Debian: apt-get install python3-numpy "
                     "python3-matplotlib, and run it with /usr/bin/python3\n" % e)
    sys.exit(2)


def read_track(prefix):
    for ext in (".csv", ".json"):
        if not os.path.isfile(prefix + ext):
            sys.stderr.write("plot_tracking.py: %s%s not found (run fastcal track --out %s)\n" % (prefix, ext, prefix))
            sys.exit(2)
    with open(prefix + ".csv") as f:
        rows = list(csv.DictReader(f))
    cols = {k: np.array([float(r[k]) if r[k] not in ("", "nan") else np.nan for r in rows])
            for k in ("t_s", "model_azimuth_deg", "zenith_deg", "fd_max_speed_m_s", "analytic_max_speed_m_s", "flags")}
    with open(prefix + ".json") as f:
        summary = json.load(f)
    return cols, summary


def plot_cap(c, s, path, title):
    fig = plt.figure(figsize=(6.2, 6))
    ax = fig.add_subplot(111, projection="polar")
    th = np.radians(c["model_azimuth_deg"])
    sc = ax.scatter(th, c["zenith_deg"], c=c["t_s"] / 3600.0, s=2, cmap="viridis")
    refused = (c["flags"].astype(int) & 1) != 0
    if refused.any():
        ax.scatter(th[refused], c["zenith_deg"][refused], s=4, color="red", label="refused")
    phi = np.linspace(0, 2 * np.pi, 361)
    full = s["options"]["full_aperture_zenith_deg"]
    cap = s["options"]["cap_zenith_deg"]
    ax.plot(phi, np.full_like(phi, full), "--", color="tab:orange", label="%.1f deg: full aperture" % full)
    ax.plot(phi, np.full_like(phi, cap), "-", color="k", label="%.0f deg: calibrated cap" % cap)
    ax.set_rlim(0, max(cap + 5, np.nanmax(c["zenith_deg"]) + 2))
    ax.set_title("%s\napex path on the cap (model azimuth from +x toward +y, radius = zenith angle)" % title, fontsize=9)
    fig.colorbar(sc, ax=ax, shrink=0.7, pad=0.1, label="hours after %s" % s["start_utc"])
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_speed(c, s, path, title):
    fig, ax = plt.subplots(figsize=(8, 4))
    h = c["t_s"] / 3600.0
    ax.plot(h, c["fd_max_speed_m_s"] * 1e3, lw=0.8, label="largest |dS/dt|, finite differences of the commands")
    ax.plot(h, c["analytic_max_speed_m_s"] * 1e3, lw=0.5, ls="--", label="largest |dS/dt|, analytic (chain rule)")
    ax.axhline(s["options"]["speed_limit_m_s"] * 1e3, color="tab:red", label="tracking limit")
    if "speed_slewing_max_m_s" in s["options"]:
        ax.axhline(s["options"]["speed_slewing_max_m_s"] * 1e3, color="tab:purple", ls=":", label="slewing limit")
    ax.set_xlabel("hours after %s" % s["start_utc"])
    ax.set_ylabel("largest actuator speed [mm/s]")
    ax.set_ylim(0, None)
    ax.set_title("%s: largest actuator speed per %.2g s step" % (title, s["options"]["step_s"]), fontsize=9)
    ax.legend(fontsize=8, loc="lower center")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_maps(h5, db, c, s, path, title):
    import h5py
    with h5py.File(db, "r") as f:
        x = f["base/node_positions_m"][...]
    with h5py.File(h5, "r") as f:
        strokes = f["strokes_m"]
        n = strokes.shape[0]
        ks = [0, n // 2, n - 2]
        dt = s["options"]["step_s"]
        fig, axes = plt.subplots(2, 3, figsize=(13, 8))
        for j, k in enumerate(ks):
            s0 = strokes[k, :]
            v = np.abs(strokes[k + 1, :] - s0) / dt * 1e3
            for i, (val, lab, cmap) in enumerate(((s0 * 1e3, "stroke [mm]", "coolwarm"), (v, "speed [mm/s]", "magma"))):
                ax = axes[i, j]
                m = ax.scatter(x[:, 0], x[:, 1], c=val, s=3, cmap=cmap)
                ax.set_aspect("equal")
                ax.set_title("t = %.2f h, zenith %.2f deg: %s" % (c["t_s"][k] / 3600, c["zenith_deg"][k], lab), fontsize=8)
                fig.colorbar(m, ax=ax, shrink=0.8)
                ax.set_xticks([])
                ax.set_yticks([])
        fig.suptitle("%s: strokes and speeds of the net (model frame, x right, y up)" % title, fontsize=10)
        fig.savefig(path, dpi=72, bbox_inches="tight")
        plt.close(fig)


def plot_slews(prefixes, path):
    fig, ax = plt.subplots(figsize=(8, 4))
    limit = None
    for pre in prefixes:
        with open(pre + ".json") as f:
            s = json.load(f)
        with open(pre + ".csv") as f:
            rows = list(csv.DictReader(f))
        t = np.array([float(r["t_s"]) for r in rows]) / 60.0
        v = np.array([float(r["fd_max_speed_m_s"]) if r["fd_max_speed_m_s"] != "nan" else np.nan for r in rows]) * 1e3
        ax.plot(t, v, lw=0.8, label="%s path: %.1f min over %.2f deg" % (s["path"], s["duration_s"] / 60.0, s["arc_deg"]))
        limit = s["speed_limit_m_s"]
    if limit:
        ax.axhline(limit * 1e3, color="tab:purple", ls=":", label="slewing limit")
    ax.set_xlabel("minutes after the start of the slew")
    ax.set_ylabel("largest actuator speed [mm/s]")
    ax.set_ylim(0, None)
    ax.legend(fontsize=8, loc="lower center")
    ax.grid(alpha=0.3)
    ax.set_title("slew: largest actuator speed per command", fontsize=9)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", help="the --out PREFIX of fastcal track")
    p.add_argument("--slew", action="append", help="the --out PREFIX of fastcal slew (repeatable)")
    p.add_argument("--h5", help="the trajectory PREFIX.h5 (for the maps)")
    p.add_argument("--db", help="the database (node positions, for the maps)")
    p.add_argument("--fig-dir", help="output directory (default: beside PREFIX)")
    p.add_argument("--name", default="track", help="file name stem of the figures")
    p.add_argument("--title", default=None)
    a = p.parse_args()
    if not a.track and not a.slew:
        p.error("give --track PREFIX and/or --slew PREFIX")
    if a.slew:
        out = a.fig_dir or os.path.dirname(os.path.abspath(a.slew[0]))
        os.makedirs(out, exist_ok=True)
        plot_slews(a.slew, os.path.join(out, a.name + "-slew.png"))
        print("wrote %s-slew.png in %s" % (a.name, out))
    if not a.track:
        return
    c, s = read_track(a.track)
    out = a.fig_dir or os.path.dirname(os.path.abspath(a.track))
    os.makedirs(out, exist_ok=True)
    title = a.title or s.get("pointing", "track")
    plot_cap(c, s, os.path.join(out, a.name + "-cap.png"), title)
    plot_speed(c, s, os.path.join(out, a.name + "-speed.png"), title)
    if a.h5 and a.db:
        plot_maps(a.h5, a.db, c, s, os.path.join(out, a.name + "-maps.png"), title)
    print("wrote %s-*.png in %s" % (a.name, out))


if __name__ == "__main__":
    main()
