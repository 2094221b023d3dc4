"""photutils EPSFBuilder + PSFPhotometry on the frame written by `cargo bench --bench epsf`.

Usage: python epsf_photutils.py DIR   (DIR holds frame.fits, truth.csv, candidates.csv, 0-based x/y)
Prints the build and fit times (one thread) and std(x - x_true) over the stars both fitted.
"""
import csv
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from astropy.io import fits
from astropy.nddata import NDData
from astropy.table import Table
from photutils.psf import EPSFBuilder, PSFPhotometry, extract_stars


def read_xy(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array([float(r["x"]) for r in rows]), np.array([float(r["y"]) for r in rows])


def main(d):
    data = fits.getdata(os.path.join(d, "frame.fits")).astype(float)
    tx, ty = read_xy(os.path.join(d, "truth.csv"))
    cx, cy = read_xy(os.path.join(d, "candidates.csv"))
    sky = 1000.0
    t0 = time.perf_counter()
    # Cutouts of 2 R_E + 1 = 23 px, the same extent as astroplate's table (R_E = 11 px).
    stars = extract_stars(NDData(data - sky), Table({"x": cx, "y": cy}), size=23)
    builder = EPSFBuilder(oversampling=4, maxiters=10, progress_bar=False)
    epsf, fitted = builder(stars)
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    # 15 x 15 box ~ the R_f = 7.5 px disc; error = sqrt(M) gives the 1/M weights of the paper.
    phot = PSFPhotometry(epsf, fit_shape=(15, 15), aperture_radius=7.5)
    init = Table({"x": cx, "y": cy})
    err = np.sqrt(np.maximum(data, 1.0))
    res = phot(data - sky, error=err, init_params=init)
    t_fit = time.perf_counter() - t1
    xf = np.asarray(res["x_fit"], dtype=float)
    # Match each fit to the nearest true star.
    dx = []
    for x, y in zip(xf, np.asarray(res["y_fit"], dtype=float)):
        k = np.argmin((tx - x) ** 2 + (ty - y) ** 2)
        if np.hypot(tx[k] - x, ty[k] - y) < 1.5:
            dx.append(x - tx[k])
    dx = np.array(dx)
    print(f"photutils {__import__('photutils').__version__}: build {t_build:.3f} s, fit {t_fit:.3f} s, "
          f"total {t_build + t_fit:.3f} s, std(x - x_true) {dx.std(ddof=1):.5f} px over {len(dx)} stars")


if __name__ == "__main__":
    main(sys.argv[1])
