#!/usr/bin/env python3
"""Compares the stroke tables of two fastcal databases of the same layout to a tolerance.

For databases built by two versions of the calibration (whose strokes agree to the
calibration tolerance, not bit for bit; scripts/compare_databases.py checks bit
identity). Reports the largest stroke difference and where (temperature, apex,
actuator), how many entries differ by more than the tolerance, the entries whose
active set (/entries/actuator_status) differs with their largest stroke difference,
and entries converged in one file and not in the other.

Needs Debian's python3-h5py and python3-numpy (run with /usr/bin/python3).
Usage: compare_stroke_tables.py OLD.h5 NEW.h5 [--tolerance-m 1e-6] [--list N]
Exit 0 if every entry converged in both, no stroke differs by more than the tolerance
in an entry with the same active set, else 1.
"""
import argparse
import sys

try:
    import h5py
    import numpy as np
except ImportError as e:
    sys.exit(f"compare_stroke_tables.py needs python3-h5py and python3-numpy ({e}); run it with /usr/bin/python3")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--tolerance-m", type=float, default=1e-6, help="stroke tolerance [m] (default 1e-6)")
    p.add_argument("--list", type=int, default=20, help="entries listed per category (default 20)")
    a = p.parse_args()
    fa, fb = h5py.File(a.old, "r"), h5py.File(a.new, "r")
    for name in ("layout/temperatures_c", "layout/azimuth_deg", "layout/zenith_deg"):
        if not np.array_equal(np.asarray(fa[name]), np.asarray(fb[name])):
            sys.exit(f"{name} differs: not the same layout")
    temps = np.asarray(fa["layout/temperatures_c"])
    az, zen = np.asarray(fa["layout/azimuth_deg"]), np.asarray(fa["layout/zenith_deg"])
    ids = [x.decode() if isinstance(x, bytes) else str(x) for x in fa["base/actuator_ids"]]
    ea, eb = np.asarray(fa["entries/status"]), np.asarray(fb["entries/status"])
    both = (ea == 1) & (eb == 1)
    print(f"entries: {ea.size}; converged in both {int(both.sum())}; old only {int(((ea == 1) & (eb != 1)).sum())}; "
          f"new only {int(((ea != 1) & (eb == 1)).sum())}")
    sa, sb = fa["strokes_m"], fb["strokes_m"]
    worst, where = 0.0, None
    over = []      # (diff, t, p) with the same active set
    differing = []  # (t, p, n actuators, diff)
    for t in range(sa.shape[0]):
        x, y = np.asarray(sa[t]), np.asarray(sb[t])
        xa, ya = np.asarray(fa["entries/actuator_status"][t]), np.asarray(fb["entries/actuator_status"][t])
        d = np.abs(x - y)
        d[~both[t]] = 0
        per_entry = d.max(axis=1)
        same_set = (xa == ya).all(axis=1)
        for q in np.nonzero(both[t] & ~same_set)[0]:
            differing.append((t, q, int((xa[q] != ya[q]).sum()), float(per_entry[q])))
        for q in np.nonzero(both[t] & same_set & (per_entry > a.tolerance_m))[0]:
            over.append((float(per_entry[q]), t, q))
        sd = np.where(same_set[:, None], d, 0)
        if sd.max() > worst:
            worst = float(sd.max())
            q, i = np.unravel_index(np.argmax(sd), sd.shape)
            where = (t, q, i)

    def entry(t, q):
        return f"T {temps[t]:g} C, apex {q} (az {az[q]:.3f}, zen {zen[q]:.3f})"

    if where:
        t, q, i = where
        print(f"largest stroke difference (same active set): {worst:.3e} m at {entry(t, q)}, actuator {ids[i]}")
    else:
        print("largest stroke difference (same active set): 0")
    print(f"entries with the same active set differing by more than {a.tolerance_m:g} m: {len(over)}")
    for dmax, t, q in sorted(over, reverse=True)[: a.list]:
        print(f"  {entry(t, q)}: {dmax:.3e} m")
    print(f"entries whose active set differs: {len(differing)}")
    for t, q, k, dmax in sorted(differing, key=lambda e: -e[3])[: a.list]:
        print(f"  {entry(t, q)}: {k} actuators differ in status; largest stroke difference {dmax:.3e} m")
    ok = not over and bool(both.all())
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
