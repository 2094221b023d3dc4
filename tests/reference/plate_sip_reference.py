#!/usr/bin/env python3
"""Regenerates the astropy sky positions hard-coded in src/plate/wcs.rs (ASTROPY).

Usage (from the crate root):
    cargo test --lib plate::wcs::tests::write_reference_fits -- --ignored   # writes /tmp/astroplate_plate_sip.fits
    python3 -m venv /tmp/venv-astropy && /tmp/venv-astropy/bin/pip install astropy
    /tmp/venv-astropy/bin/python tests/reference/plate_sip_reference.py /tmp/astroplate_plate_sip.fits

The file holds the TAN-SIP WCS (A/B order 4, AP/BP order 5) of an M67-like order-4 plate
solution. For 12 random pixels (numpy seed 2024) and the four corners it prints, as Rust
tuples (x0, y0, ra_deg, dec_deg), `WCS(header).all_pix2world(x, y, 0)` (0-based pixels), and
it reports how far astropy's all_world2pix (which uses AP/BP as its start) lands from the pixels.
"""
import sys
import warnings

import astropy
import numpy as np
from astropy.io import fits
from astropy.wcs import WCS

warnings.simplefilter("ignore")
path = sys.argv[1] if len(sys.argv) > 1 else "/tmp/astroplate_plate_sip.fits"
with fits.open(path) as hdul:
    w = WCS(hdul[0].header)
rng = np.random.default_rng(2024)
x = np.concatenate([rng.uniform(0, 2047, 12), [0.0, 2047.0, 0.0, 2047.0]])
y = np.concatenate([rng.uniform(0, 2047, 12), [0.0, 0.0, 2047.0, 2047.0]])
ra, dec = w.all_pix2world(x, y, 0)
bx, by = w.all_world2pix(ra, dec, 0, tolerance=1e-10)
print(f"    // astropy {astropy.__version__}, numpy {np.__version__}: WCS(header).all_pix2world(x, y, 0);")
print(f"    // all_world2pix round trip max {np.max(np.hypot(bx - x, by - y)):.2e} px")
for xi, yi, r, d in zip(x, y, ra, dec):
    print(f"    ({float(xi)!r}, {float(yi)!r}, {float(r)!r}, {float(d)!r}),")
