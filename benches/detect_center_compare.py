#!/usr/bin/env python3
"""Times sep (background + extraction) and photutils' centroid_2dg on the frame written by
`cargo bench --bench detect_center`, one thread, and compares their positions with astroplate's
gauss fits.

Usage: python3 benches/detect_center_compare.py
It makes (once) a virtual environment under target/bench_venv and pip-installs numpy, sep,
astropy and photutils there; tests never run this.
"""
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "target", "bench_detect_center")
VENV = os.path.join(ROOT, "target", "bench_venv")
SIZE = 2048
PACKAGES = ["numpy", "sep", "astropy", "photutils"]


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
        subprocess.check_call([py, "-m", "pip", "install", "-q", *PACKAGES])
    return py


def median_time(f, runs=7):
    ts = []
    out = None
    for _ in range(runs):
        t0 = time.process_time()
        out = f()
        ts.append((time.process_time() - t0) * 1e3)
    ts.sort()
    return ts[len(ts) // 2], out


def main():
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import numpy as np
    import sep
    from photutils.centroids import centroid_2dg

    frame = np.fromfile(os.path.join(OUT, "frame.f32"), dtype="<f4").reshape(SIZE, SIZE)
    frame = frame.astype(np.float64)
    dets = np.loadtxt(os.path.join(OUT, "detections.csv"), delimiter=",", skiprows=1, ndmin=2)
    sep.set_extract_pixstack(10_000_000)
    fwhm = 3.0
    sig = fwhm / 2.35482
    r = int(np.ceil(3 * sig))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    kernel = np.exp(-(xx**2 + yy**2) / (2 * sig**2))

    def run_sep():
        bkg = sep.Background(frame, bw=64, bh=64, fw=3, fh=3)
        data = frame - bkg
        return sep.extract(data, 5.0, err=bkg.globalrms, filter_kernel=kernel, minarea=5)

    t_sep, objs = median_time(run_sep)

    half = int(np.ceil(2.5 * sig))

    def run_2dg():
        res = []
        for x, y in dets[:, :2]:
            ix, iy = int(round(x)), int(round(y))
            cut = frame[iy - half : iy + half + 1, ix - half : ix + half + 1]
            if cut.shape != (2 * half + 1, 2 * half + 1):
                res.append((np.nan, np.nan))
                continue
            cx, cy = centroid_2dg(cut - np.median(frame))
            res.append((ix - half + cx, iy - half + cy))
        return np.array(res)

    t_2dg, c2dg = median_time(run_2dg, runs=3)
    ours = dets[:, 3:5]
    ok = np.isfinite(ours).all(axis=1) & np.isfinite(c2dg).all(axis=1)
    d = c2dg[ok] - ours[ok]
    # sep positions matched to ours by nearest neighbour within 1 px.
    sx, sy = objs["x"], objs["y"]
    dd = []
    for x, y in ours[np.isfinite(ours).all(axis=1)]:
        k = np.argmin((sx - x) ** 2 + (sy - y) ** 2)
        if (sx[k] - x) ** 2 + (sy[k] - y) ** 2 < 1.0:
            dd.append((sx[k] - x, sy[k] - y))
    dd = np.array(dd)
    print(f"sep {sep.__version__}: background + extract {t_sep:8.2f} ms CPU, {len(objs)} objects")
    print(f"photutils centroid_2dg on {len(dets)} stars ({2*half+1} px boxes): {t_2dg:8.2f} ms CPU")
    good = (np.abs(d) < 0.5).all(axis=1)
    print(
        f"centroid_2dg - gauss: median |dx| {np.median(np.abs(d[:,0])):.4f} px, rms "
        f"{np.sqrt((d[good]**2).mean()):.4f} px over {good.sum()} stars, {(~good).sum()} differ by > 0.5 px"
    )
    print(f"sep windowless centroid - gauss: rms {np.sqrt((dd**2).mean()):.4f} px over {len(dd)} stars")


if __name__ == "__main__":
    if os.environ.get("ASTROPLATE_BENCH_VENV") != "1":
        py = ensure_venv()
        env = dict(os.environ, ASTROPLATE_BENCH_VENV="1", OMP_NUM_THREADS="1")
        sys.exit(subprocess.call([py, os.path.abspath(__file__)], env=env))
    main()
