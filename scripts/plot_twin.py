#!/usr/bin/python3
"""Figures of `fastcal twin-study` (docs/digital-twin.md): node shape-error maps of the
base sphere and of the open-loop paraboloid (the paper's Fig. 9 and Fig. 11), and the
end-to-end open-loop errors.

Usage: plot_twin.py --dir OUT_DIR [--fig-dir DIR]
Reads OUT_DIR/section4_nodes.csv (and end_to_end.csv, update_down_cables.csv if
present) and writes twin-fig9.png, twin-fig11.png, twin-update.png, twin-end-to-end.png
into --fig-dir (default OUT_DIR). Needs Debian's python3 with python3-matplotlib and
python3-numpy; run it with /usr/bin/python3.
"""
import argparse
import csv
import os
import sys

try:
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError as e:  # pragma: no cover
    sys.stderr.write("plot_twin.py: needs numpy and matplotlib (%s); on Debian: apt-get install python3-numpy "
                     "python3-matplotlib, and run it with /usr/bin/python3\n" % e)
    sys.exit(2)


def read_csv(path, required=True):
    if not os.path.isfile(path):
        if required:
            sys.stderr.write("plot_twin.py: %s: no such file (run fastcal twin-study first)\n" % path)
            sys.exit(2)
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.stderr.write("plot_twin.py: %s: no rows\n" % path)
        sys.exit(2)
    return {k: np.array([float(r[k]) if k != "id" and k != "label" else 0.0 for r in rows]) for k in rows[0]}


def node_map(ax, x, y, e_mm, title, vmax):
    sc = ax.scatter(x, y, c=e_mm, s=9, cmap="RdBu_r", vmin=-vmax, vmax=vmax)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=10)
    return sc


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dir", required=True)
    ap.add_argument("--fig-dir", default=None)
    a = ap.parse_args()
    fig_dir = a.fig_dir or a.dir
    os.makedirs(fig_dir, exist_ok=True)
    n = read_csv(os.path.join(a.dir, "section4_nodes.csv"))
    x, y = n["x_m"], n["y_m"]
    # Fig. 9: the base sphere.
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    for ax, key, what in zip(axs, ["base_measured_m", "base_true_m"], ["measured", "true (twin)"]):
        e = n[key] * 1e3
        sc = node_map(ax, x, y, e, "%s: %.2f mm RMS (2226 nodes)" % (what, np.sqrt(np.mean(e ** 2))), 5)
    fig.suptitle("base sphere calibrated on the twin at 20 degC: radial shape error (cf. the paper's Fig. 9)")
    fig.colorbar(sc, ax=axs, label="radial shape error [mm] (+ outward)")
    fig.savefig(os.path.join(fig_dir, "twin-fig9.png"), dpi=110)
    plt.close(fig)
    # Fig. 11: the open-loop paraboloid, aperture nodes.
    s = n["open_loop_scored"] > 0.5
    fig, axs = plt.subplots(1, 2, figsize=(11, 5))
    for ax, key, what in zip(axs, ["open_loop_measured_m", "open_loop_true_m"], ["measured", "true (twin)"]):
        e = n[key][s] * 1e3
        ax.scatter(x[~s], y[~s], s=2, c="0.85")
        sc = node_map(ax, x[s], y[s], e, "%s: %.2f mm RMS (%d aperture nodes)" % (what, np.sqrt(np.mean(e ** 2)), s.sum()), 6)
    fig.suptitle("paraboloid (269.29, 26.41) interpolated from six site calibrations, open loop at 6 degC (cf. Fig. 11)")
    fig.colorbar(sc, ax=axs, label="shape error along the radius [mm] (+ outward)")
    fig.savefig(os.path.join(fig_dir, "twin-fig11.png"), dpi=110)
    plt.close(fig)
    # Model update: estimated vs true down-cable corrections.
    u = read_csv(os.path.join(a.dir, "update_down_cables.csv"), required=False)
    if u is not None:
        t, e = u["truth_effective_down_length_m"] * 1e3, u["estimated_down_length_m"] * 1e3
        fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
        axs[0].plot(t, e, ".", ms=2)
        lim = max(abs(t).max(), abs(e).max()) * 1.05
        axs[0].plot([-lim, lim], [-lim, lim], "k-", lw=0.5)
        axs[0].set_xlabel("twin truth c_j = dL_j + o_j (e.a) [mm]")
        axs[0].set_ylabel("estimated c_j [mm]")
        axs[0].set_title("down-cable corrections (2226)", fontsize=10)
        sc = axs[1].scatter(x, y, c=e - t, s=9, cmap="RdBu_r", vmin=-3, vmax=3)
        axs[1].set_aspect("equal")
        axs[1].set_title("estimate - truth: %.2f mm RMS" % np.sqrt(np.mean((e - t) ** 2)), fontsize=10)
        fig.colorbar(sc, ax=axs[1], label="[mm]")
        fig.savefig(os.path.join(fig_dir, "twin-update.png"), dpi=110)
        plt.close(fig)
    # End to end.
    d = read_csv(os.path.join(a.dir, "end_to_end.csv"), required=False)
    if d is not None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        k = np.arange(len(d["rms_nominal_m"]))
        ax.plot(k, d["rms_nominal_m"] * 1e3, "o", label="nominal model + site S0 (mean %.2f mm)" % (1e3 * d["rms_nominal_m"].mean()))
        ax.plot(k, d["rms_updated_m"] * 1e3, "s", label="updated model (mean %.2f mm)" % (1e3 * d["rms_updated_m"].mean()))
        ax.axhline(5, color="k", lw=0.5, ls="--")
        ax.set_xlabel("sample (random apex in the patch, random temperature)")
        ax.set_ylabel("true aperture shape RMS [mm]")
        ax.set_title("open loop on the twin: nominal vs updated database", fontsize=10)
        ax.legend(fontsize=8)
        fig.savefig(os.path.join(fig_dir, "twin-end-to-end.png"), dpi=110)
        plt.close(fig)
    print("plot_twin.py: wrote the figures into %s" % fig_dir)


if __name__ == "__main__":
    main()
