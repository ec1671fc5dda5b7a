#!/usr/bin/python3
"""Plots of `fastcal error-study` (paper Fig. 7 (a)/(b) and the temperature domain,
the whole-cap map, the convergence against edge length).

Usage: plot_error_study.py --dir OUT_DIR [--what fig7|map|convergence]
  fig7 (default): reads OUT_DIR/{triangle,fig7,temperature}.csv, writes fig7.png and
                  temperature.png;
  map:            reads OUT_DIR/{map,map_profile}.csv, writes map.png and map_profile.png;
  convergence:    reads OUT_DIR/{convergence_summary,convergence_orders}.csv and
                  convergence.json, writes convergence.png.
Needs Debian's python3 with python3-matplotlib and python3-numpy
(apt-get install python3-matplotlib python3-numpy).
"""
import json
import argparse
import csv
import math
import os
import sys

try:
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError as e:  # pragma: no cover
    sys.stderr.write("plot_error_study.py: needs numpy and matplotlib (%s); on Debian: "
                     "apt-get install python3-numpy python3-matplotlib, and run it with /usr/bin/python3\n" % e)
    sys.exit(2)


def read_csv(path):
    if not os.path.isfile(path):
        sys.stderr.write("plot_error_study.py: %s: no such file (run fastcal error-study first)\n" % path)
        sys.exit(2)
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def az_zen(axis):
    """Pointing (azimuth, zenith) [deg] of a paraboloid axis (axis = -source direction)."""
    s = -np.asarray(axis, dtype=float)
    s = s / np.linalg.norm(s, axis=-1, keepdims=True)
    zen = np.degrees(np.arccos(np.clip(s[..., 2], -1, 1)))
    az = np.degrees(np.arctan2(s[..., 1], s[..., 0])) % 360.0
    return az, zen


def arc(a, b, n=40):
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.linspace(0, 1, n)[:, None]
    p = (1 - t) * a + t * b  # normalised chord = the great-circle arc (same points, other spacing)
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def unwrap_az(az, ref):
    return (az - ref + 180.0) % 360.0 - 180.0 + ref


def fig7(d):
    tri = read_csv(os.path.join(d, "triangle.csv"))
    rows = read_csv(os.path.join(d, "fig7.csv"))
    nodes = {r["label"]: np.array([float(r["x"]), float(r["y"]), float(r["z"])]) for r in tri}
    ref = float(tri[0]["azimuth_deg"])
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.6), constrained_layout=True)
    panels = [("rms_initial_mm", "(a) Initial method: interpolating S"),
              ("rms_improved_mm", "(b) Improved method: interpolating S_C = S - S0 - S_G (eq. 13)")]
    aaz = unwrap_az(np.array([float(r["azimuth_deg"]) for r in rows]), ref)
    azen = np.array([float(r["zenith_deg"]) for r in rows])
    for ax, (key, title) in zip(axes, panels):
        for a, b in (("v0", "v1"), ("v1", "v2"), ("v2", "v0")):
            az, zen = az_zen(arc(nodes[a], nodes[b]))
            ax.plot(unwrap_az(az, ref), zen, "k-", lw=1.2)
        for r in tri:
            naz = unwrap_az(float(r["azimuth_deg"]), ref)
            nzen = float(r["zenith_deg"])
            ax.plot(naz, nzen, "s", color="k", ms=7, zorder=3)
            ax.annotate("%s (P%s)" % (r["label"], r["point_id"]), (naz, nzen), textcoords="offset points",
                        xytext=(6, -12), fontsize=8)
        err = np.array([float(r[key]) for r in rows])
        sc = ax.scatter(aaz, azen, c=err, cmap="viridis", marker="*", s=260, edgecolors="r", linewidths=0.8,
                        zorder=4, vmin=0.0, vmax=max(err.max(), 1e-12))
        for x, y, e in zip(aaz, azen, err):
            ax.annotate("%.3f" % e, (x, y), textcoords="offset points", xytext=(8, 6), fontsize=9, color="firebrick")
        fig.colorbar(sc, ax=ax, label="RMS stroke error [mm]")
        ax.set_title(title + "\nmean %.3f mm, max %.3f mm" % (err.mean(), err.max()), fontsize=10)
        ax.set_xlabel("azimuth [deg]")
        ax.set_ylabel("zenith angle [deg]")
        ax.grid(alpha=0.3)
    ratio = np.array([float(r["ratio"]) for r in rows])
    fig.suptitle("Interpolation error at %d interior apexes vs FE truth (%s actuators); improved/initial = %.1f-%.1f %% "
                 "(mean %.1f %%; paper: 10-15 %%)" % (len(rows), rows[0]["actuators"], 100 * ratio.min(),
                                                      100 * ratio.max(), 100 * ratio.mean()), fontsize=11)
    out = os.path.join(d, "fig7.png")
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def temperature(d):
    rows = read_csv(os.path.join(d, "temperature.csv"))
    if not rows:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    labels = []
    for r in rows:
        if r["label"] not in labels:
            labels.append(r["label"])
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (ki, km, what) in zip(axes, [("rms_initial_mm", "rms_improved_mm", "all actuators"),
                                         ("rms_aperture_initial_mm", "rms_aperture_improved_mm", "aperture actuators")]):
        for i, lab in enumerate(labels):
            rs = sorted((r for r in rows if r["label"] == lab), key=lambda r: float(r["temperature_c"]))
            t = [float(r["temperature_c"]) for r in rs]
            # floor for the log axis: a standard paraboloid at a knot is exact (0)
            ei = [max(float(r[ki]), 1e-6) for r in rs]
            em = [max(float(r[km]), 1e-6) for r in rs]
            c = colours[i % len(colours)]
            ax.plot(t, ei, "o-", color=c, label="%s initial" % lab)
            ax.plot(t, em, "s--", color=c, label="%s improved" % lab)
        for r in rows:
            if r["at_knot"] == "1":
                ax.axvline(float(r["temperature_c"]), color="0.7", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xlabel("temperature [degC] (dotted: database knots)")
        ax.set_ylabel("RMS stroke error [mm] (zero drawn at 1e-6)")
        ax.set_title("FE truth vs spline in T + spatial interpolation, %s\n"
                     "v0 = a standard paraboloid: spatially exact, only the spline in T errs" % what, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    out = os.path.join(d, "temperature.png")
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


CLASS_LABELS = {
    "inside_far": "inside aperture, > near-edge angle from its edge",
    "inside_near": "inside, near the edge",
    "crossing": "crossing the aperture edge within the triangle",
    "outside_near": "outside, near the edge",
    "outside_far": "outside, far from the edge",
    "released_all": "released in the truth and all node entries",
    "released_some": "released in some only (set changes in the triangle)",
    "all": "all actuators",
}
CLASS_STYLE = {"inside_far": ("tab:blue", "o"), "inside_near": ("tab:cyan", "v"), "crossing": ("tab:red", "s"),
               "outside_near": ("tab:olive", "^"), "outside_far": ("tab:green", "D"), "released_all": ("tab:purple", "P"),
               "released_some": ("tab:pink", "X"),
               "all": ("k", "*")}


def polar_panel(fig, pos, az, zen, val, title, label, vmin=None, vmax=None, cmap="viridis", extend="neither", size=14):
    ax = fig.add_subplot(pos, projection="polar")
    ax.set_theta_zero_location("E")
    ax.set_theta_direction(1)
    sc = ax.scatter(np.radians(az), zen, c=val, s=size, cmap=cmap, vmin=vmin, vmax=vmax, linewidths=0)
    ax.set_rlim(0, 40.5)
    ax.set_rticks([10, 20, 26.4, 30, 40])
    ax.set_yticklabels(["10", "20", "26.4", "30", "40 deg"], fontsize=7)
    ax.set_rlabel_position(100)
    ax.set_title(title, fontsize=10, pad=14)
    cb = fig.colorbar(sc, ax=ax, shrink=0.8, pad=0.1, extend=extend)
    cb.set_label(label)
    return ax


def map_plot(d):
    rows = [r for r in read_csv(os.path.join(d, "map.csv")) if r["converged"] == "1"]
    if not rows:
        sys.stderr.write("plot_error_study.py: map.csv has no converged rows\n")
        sys.exit(2)
    meta = {}
    if os.path.isfile(os.path.join(d, "map.json")):
        meta = json.load(open(os.path.join(d, "map.json")))
    f = lambda k: np.array([float(r[k]) for r in rows])
    az, zen = f("azimuth_deg"), f("zenith_deg")
    ei, em, ratio = f("rms_initial_mm"), f("rms_improved_mm"), 100 * f("ratio")
    rel = f("truth_released")
    has_edge = "rms_edge_mm" in rows[0]
    size = max(4.0, min(40.0, 30000.0 / len(rows)))
    grid = (2, 3) if has_edge else (2, 2)
    fig = plt.figure(figsize=(19, 11.5) if has_edge else (13, 11.5), constrained_layout=True)
    pos = lambda k: grid[0] * 100 + grid[1] * 10 + k
    polar_panel(fig, pos(1), az, zen, ei, "(a) initial method (interpolating S)\nmedian %.2f mm, max %.2f mm" % (np.median(ei), ei.max()),
                "RMS stroke error over all actuators [mm]", 0, np.percentile(ei, 99), extend="max", size=size)
    polar_panel(fig, pos(2), az, zen, em, "(b) improved method (interpolating S_C, eq. 13)\nmedian %.3f mm, max %.3f mm" % (np.median(em), em.max()),
                "RMS stroke error over all actuators [mm]", 0, np.percentile(em, 99), extend="max", size=size)
    k = 3
    if has_edge:
        ee = f("rms_edge_mm")
        polar_panel(fig, pos(3), az, zen, ee, "(c) edge-model method (gain and step of the aperture edge)\nmedian %.3f mm, max %.3f mm"
                    % (np.median(ee), ee.max()), "RMS stroke error over all actuators [mm]", 0, np.percentile(em, 99), extend="max", size=size)
        k = 4
    polar_panel(fig, pos(k), az, zen, ratio, "(%s) improved / initial\nmedian %.1f %%, 5-95 %% range %.1f-%.1f %% (paper: 10-15 %%)"
                % ("d" if has_edge else "c", np.median(ratio), np.percentile(ratio, 5), np.percentile(ratio, 95)), "ratio of the RMS errors [%]",
                0, min(100, np.percentile(ratio, 99)), cmap="magma", extend="max", size=size)
    k += 1
    if has_edge:
        re = 100 * f("ratio_edge")
        polar_panel(fig, pos(k), az, zen, re, "(e) edge-model / initial\nmedian %.1f %%, 5-95 %% range %.1f-%.1f %%"
                    % (np.median(re), np.percentile(re, 5), np.percentile(re, 95)), "ratio of the RMS errors [%]",
                    0, min(100, np.percentile(ratio, 99)), cmap="magma", extend="max", size=size)
        k += 1
    polar_panel(fig, pos(k), az, zen, rel, "(%s) released nodes in the FE truth\n(tension or stroke limit; %d of %d apexes have some)"
                % ("f" if has_edge else "d", int((rel > 0).sum()), len(rows)), "released nodes [count]", 0, max(1, rel.max()), cmap="cividis", size=size)
    fig.suptitle("Interpolation error over the cap vs FE truth at %d apexes (%s), %s degC; polar angle = source azimuth, "
                 "radius = zenith angle [deg]" % (len(rows), meta.get("apexes", "?"), meta.get("temperature_c", "?")), fontsize=11)
    out = os.path.join(d, "map.png")
    fig.savefig(out, dpi=85)
    plt.close(fig)

    prof = read_csv(os.path.join(d, "map_profile.csv"))
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.2), constrained_layout=True)
    ax = axes[0]
    off = np.array([float(r["offset_deg"]) for r in prof])
    methods = [("initial", "tab:orange"), ("improved", "tab:blue")]
    if prof and "rms_edge_mm" in prof[0]:
        methods.append(("edge", "tab:green"))
    name = {"initial": "initial", "improved": "improved", "edge": "edge-model"}
    for m, c in methods:
        v = np.array([float(r["rms_%s_mm" % m]) for r in prof])
        ax.semilogy(off, np.maximum(v, 1e-6), "-", color=c, label="RMS, " + name[m])
    for m, c in methods:
        key, lab = "max_%s_mm" % m, name[m]
        v = np.array([float(r[key]) for r in prof])
        ax.semilogy(off, np.maximum(v, 1e-6), ":", color=c, label="max |diff|, " + lab)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(-10, 10)
    ax.set_xlabel("angle of the actuator's base node to the query axis minus the aperture rim angle [deg]\n(< 0: inside the aperture)")
    ax.set_ylabel("stroke error [mm] (bins of 0.1 deg, all apexes)")
    ax.set_title("(a) error against the distance to the aperture edge\n(released actuators left out)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    # (b) against zenith: RMS per band, and the improved method's error by class.
    ax = axes[1]
    edges = np.arange(0, 42, 2.0)
    mid = 0.5 * (edges[1:] + edges[:-1])
    classes = ["inside_far", "inside_near", "crossing", "outside_near", "outside_far", "released_all", "released_some"]
    band = np.digitize(zen, edges) - 1
    def band_rms(v):
        return np.array([np.sqrt(np.mean(v[band == k] ** 2)) if np.any(band == k) else np.nan for k in range(len(mid))])
    ax.plot(mid, band_rms(ei), "o-", color="tab:orange", label="initial, all actuators")
    ax.plot(mid, band_rms(em), "s-", color="tab:blue", label="improved, all actuators")
    if has_edge:
        ax.plot(mid, band_rms(f("rms_edge_mm")), "^-", color="tab:green", label="edge-model, all actuators")
    na = sum(f("n_" + c) for c in classes)
    for c in classes:
        contrib = np.sqrt(f("n_" + c) * f("rms_improved_%s_mm" % c) ** 2 / na)  # its part of the all-actuator RMS
        col, mk = CLASS_STYLE[c]
        ax.plot(mid, band_rms(contrib), mk + "--", color=col, ms=4, lw=0.9, label="improved, part from: " + CLASS_LABELS[c])
    ax.axvline(26.4, color="0.6", ls=":", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("zenith angle of the apex [deg] (bands of 2 deg; dotted: 26.4 deg)")
    ax.set_ylabel("RMS stroke error [mm]")
    ax.set_title("(b) error against zenith angle, and the improved method's error by actuator class\n"
                 "(part of a class = sqrt(class sum of squares / all actuators))", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    out2 = os.path.join(d, "map_profile.png")
    fig.savefig(out2, dpi=110)
    plt.close(fig)
    return [out, out2]


def convergence_plot(d):
    rows = read_csv(os.path.join(d, "convergence_summary.csv"))
    orders = read_csv(os.path.join(d, "convergence_orders.csv"))
    meta = json.load(open(os.path.join(d, "convergence.json"))) if os.path.isfile(os.path.join(d, "convergence.json")) else {}
    order = {(o["class"], o["quantity"], o["method"]): float(o["order_fit"]) for o in orders}
    classes = [c for c in ["inside_far", "inside_near", "crossing", "outside_near", "outside_far", "released_all", "released_some", "all"]
               if any(r["class"] == c and float(r["actuators_per_apex"]) > 0 for r in rows)]
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.6), constrained_layout=True)
    panels = [("rms_initial_mm", "rms", "initial", "(a) initial method: RMS within each class"),
              ("rms_improved_mm", "rms", "improved", "(b) improved method: RMS within each class"),
              ("contribution_improved_mm", "contribution", "improved",
               "(c) improved method: each class's part of the all-actuator RMS")]
    hmin, hmax = 1e9, 0
    for ax, (key, q, method, title) in zip(axes, panels):
        for c in classes:
            rs = sorted((r for r in rows if r["class"] == c), key=lambda r: float(r["edge_mean_m"]))
            h = np.array([float(r["edge_mean_m"]) for r in rs])
            v = np.array([float(r[key]) for r in rs])
            hmin, hmax = min(hmin, h.min()), max(hmax, h.max())
            col, mk = CLASS_STYLE[c]
            p = order.get((c, q, method), float("nan"))
            ax.loglog(h, np.maximum(v, 1e-7), mk + "-", color=col, label="%s: p = %.2f" % (CLASS_LABELS[c], p))
        for slope, ls in ((1, "--"), (1.5, "-."), (3, ":")):
            hh = np.array([hmin, hmax])
            ax.loglog(hh, 0.5 * (hh / hmax) ** slope, ls, color="0.5", lw=0.8)
            ax.annotate("h^%g" % slope, (hmin, 0.5 * (hmin / hmax) ** slope), fontsize=8, color="0.4")
        ax.set_xlabel("mean edge length h of the triangle [m]")
        ax.set_ylabel("stroke error [mm] (7 interior apexes)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("Error against edge length, triangle %s of a SmallLayout patch at az %s, zen %s deg, %s degC "
                 "(p: least-squares order, error ~ h^p; grey: reference slopes)"
                 % (meta.get("triangle_of_small_layout", "?"), meta.get("azimuth_deg", "?"), meta.get("zenith_deg", "?"),
                    meta.get("temperature_c", "?")), fontsize=11)
    out = os.path.join(d, "convergence.png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return [out]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dir", required=True, help="output directory of fastcal error-study")
    p.add_argument("--what", default="fig7", choices=["fig7", "map", "convergence"], help="which study's plots")
    a = p.parse_args()
    if a.what == "fig7":
        outs = [fig7(a.dir), temperature(a.dir)]
    elif a.what == "map":
        outs = map_plot(a.dir)
    else:
        outs = convergence_plot(a.dir)
    for out in outs:
        if out:
            print("plot_error_study.py: wrote %s" % out)


if __name__ == "__main__":
    main()
