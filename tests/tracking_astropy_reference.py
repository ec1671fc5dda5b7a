#!/usr/bin/python3
"""Observed azimuth and zenith angle by astropy (an implementation independent of
fastcal's ERFA calls), for tests/tracking_astrometry_test.cc.

Input CSV:  utc,ra_deg,dec_deg,pm_ra_cosdec_mas_yr,pm_dec_mas_yr,parallax_mas
            plus a first line "site,<lon_deg>,<lat_deg>,<height_m>".
Output CSV: compass_azimuth_deg,zenith_deg,dut1_s,xp_arcsec,yp_arcsec (one per row).

IERS settings: no downloads (auto_download False); the IERS-B table bundled with
astropy gives UT1-UTC and polar motion, which are written out so that the C++ side
uses the same values. AltAz with pressure 0 (no refraction). Proper motion is applied
by SkyCoord.apply_space_motion (astropy's frame transforms ignore it).
"""
import csv
import sys
import warnings

from astropy.utils import iers

iers.conf.auto_download = False
iers.conf.auto_max_age = None

import astropy.units as u  # noqa: E402
from astropy.coordinates import AltAz, EarthLocation, SkyCoord, Distance  # noqa: E402
from astropy.time import Time  # noqa: E402


def main(inp, out):
    with open(inp) as f:
        rows = list(csv.reader(f))
    _, lon, lat, height = rows[0]
    loc = EarthLocation.from_geodetic(float(lon) * u.deg, float(lat) * u.deg, float(height) * u.m, ellipsoid="WGS84")
    table = iers.earth_orientation_table.get()
    res = []
    for r in rows[2:]:
        utc, ra, dec, pmra, pmdec, plx = r[0], *map(float, r[1:])
        t = Time(utc, scale="utc", location=loc)
        dut1 = float(table.ut1_utc(t).to_value(u.s))
        xp, yp = (float(q.to_value(u.arcsec)) for q in table.pm_xy(t))
        if pmra != 0 or pmdec != 0:
            c = SkyCoord(ra=ra * u.deg, dec=dec * u.deg, pm_ra_cosdec=pmra * u.mas / u.yr, pm_dec=pmdec * u.mas / u.yr,
                         distance=Distance(parallax=plx * u.mas), radial_velocity=0 * u.km / u.s, frame="icrs",
                         obstime=Time("J2000", scale="tt"))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                c = c.apply_space_motion(new_obstime=t)
        else:
            c = SkyCoord(ra=ra * u.deg, dec=dec * u.deg, frame="icrs")
        aa = c.transform_to(AltAz(obstime=t, location=loc, pressure=0 * u.hPa))
        res.append((aa.az.to_value(u.deg), 90.0 - aa.alt.to_value(u.deg), dut1, xp, yp))
    with open(out, "w") as f:
        f.write("compass_azimuth_deg,zenith_deg,dut1_s,xp_arcsec,yp_arcsec\n")
        for a in res:
            f.write(",".join(repr(x) for x in a) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
