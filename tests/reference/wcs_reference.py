#!/usr/bin/env python3
"""Regenerates tests/reference/wcs_astropy.tsv, the astropy sky positions src/image/tests_real.rs checks.

Usage (from the crate root, with the shared data folder beside the repository):
    python3 -m venv /tmp/venv-astropy && /tmp/venv-astropy/bin/pip install astropy
    /tmp/venv-astropy/bin/python tests/reference/wcs_reference.py ../shared/data/real \
        > tests/reference/wcs_astropy.tsv

For every file it prints, as tab-separated rows (file, x0, y0, ra_deg, dec_deg), the result of
`WCS(header).all_pix2world(x, y, 0)` (0-based pixels) at the four corner pixels, the centre and
one off-centre pixel.
"""
import sys
import warnings
from pathlib import Path

import astropy
import numpy as np
from astropy.io import fits
from astropy.wcs import WCS

warnings.simplefilter("ignore")

root = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/real")
files = [
    (f"2mass_m17_ks_tiles_astropy_data/aK_asky_990502s{s}.fits.gz", 0)
    for s in ["1350080", "1350092", "1420186", "1420198", "1430080", "1430092", "1440186", "1440198"]
] + [("legacysurvey_decam_cutout_gaia_dr2/c4d_171113_060340_ooi_r_ls9.N6.fits", "N6")]

print(f"# astropy {astropy.__version__} (numpy {np.__version__}) WCS(header).all_pix2world(x, y, 0), "
      "written by tests/reference/wcs_reference.py")
print("# file\tx0\ty0\tra_deg\tdec_deg")


def rows(name, x, y, ra, dec):
    for xi, yi, r, d in zip(x, y, ra, dec):
        print(f"{name}\t{float(xi)!r}\t{float(yi)!r}\t{float(r)!r}\t{float(d)!r}")


for name, hdu in files:
    with fits.open(root / name) as hdul:
        h = hdul[hdu].header
        w = WCS(h)
        nx, ny = h.get("ZNAXIS1", h["NAXIS1"]), h.get("ZNAXIS2", h["NAXIS2"])
    pix = [(0, 0), (nx - 1, 0), (0, ny - 1), (nx - 1, ny - 1), ((nx - 1) / 2, (ny - 1) / 2), (0.3 * nx, 0.7 * ny)]
    x = np.array([p[0] for p in pix], dtype=float)
    y = np.array([p[1] for p in pix], dtype=float)
    ra, dec = w.all_pix2world(x, y, 0)
    rows(name, x, y, ra, dec)

# A synthetic TAN-SIP WCS (order-3 A/B, order-3 AP/BP), the kind the plate stage writes; the same
# numbers are in sip_wcs_agrees_with_astropy_and_survives_a_file (src/image/tests_real.rs).
sip = {
    "CTYPE1": "RA---TAN-SIP", "CTYPE2": "DEC--TAN-SIP",
    "CRVAL1": 92.225, "CRVAL2": 24.333, "CRPIX1": 1024.5, "CRPIX2": 1000.25,
    "CD1_1": -5.8e-05, "CD1_2": 1.2e-07, "CD2_1": 2.1e-07, "CD2_2": 5.79e-05,
    "A_ORDER": 3, "A_2_0": 2.0e-06, "A_1_1": -1.0e-06, "A_0_2": 5.0e-07, "A_3_0": 4.0e-10, "A_0_3": 3.0e-09,
    "B_ORDER": 3, "B_2_0": -7.0e-07, "B_0_2": 1.5e-06, "B_2_1": -2.0e-09, "B_1_2": 1.0e-10,
    "AP_ORDER": 3, "AP_2_0": -2.0e-06, "AP_1_1": 1.0e-06, "AP_0_2": -5.0e-07,
    "BP_ORDER": 3, "BP_2_0": 7.0e-07, "BP_0_2": -1.5e-06,
}
h = fits.Header()
for k, v in sip.items():
    h[k] = v
w = WCS(h)
pix = [(0.0, 0.0), (2047.0, 0.0), (0.0, 2047.0), (2047.0, 2047.0), (1023.5, 999.25), (300.7, 1800.2)]
x = np.array([p[0] for p in pix])
y = np.array([p[1] for p in pix])
ra, dec = w.all_pix2world(x, y, 0)
rows("synthetic TAN-SIP", x, y, ra, dec)
