"""astroplate against the Python peers on the same simulated 1-m frames, in one run
(docs/performance.md#peers). Run through benches/peers/run.sh, which makes the environment.

Per stage, both programs on one thread, CPU seconds per frame:
- detection: astroplate `detect` / sep 1.4 background + extract (threshold 5 sigma);
- Gaussian centroids: astroplate `gauss` / photutils `centroid_2dg` in a box of +-2.5 sigma;
- ePSF: astroplate `epsf` (build + fit) / photutils EPSFBuilder (ovs 4) + PSFPhotometry;
- plate: astroplate `match` + order-4 `plate` / nearest-neighbour match through the header WCS and
  astropy `fit_wcs_from_points` (TAN, SIP degree 4).
astroplate's stage times are its own (ASTROPLATE_STAGE_TIMES, docs/performance.md), the peers' are
timed around their calls; both include reading the frame in detection. Precision is against the
simulation's truth on the stars both programs measured: rms of the centre error (px) and of the
(ra cos dec, dec) error through the plate (mas), stars of G 12-17.
"""
import argparse
import csv
import math
import os
import subprocess
import sys
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import sep
from astropy.coordinates import SkyCoord
from astropy.io import fits
from astropy.nddata import NDData
from astropy.table import Table
from astropy.time import Time
from astropy.wcs import WCS
from astropy.wcs.utils import fit_wcs_from_points
from photutils.centroids import centroid_2dg
from photutils.psf import EPSFBuilder, PSFPhotometry, extract_stars
from scipy.spatial import cKDTree

G_RANGE = (12.0, 17.0)
PIPELINE = """[run]
name = "peers"
[input]
frames = ["sim/*.fits"]
catalog = "sim/catalog_gaia.csv"
[[stage]]
stage = "detect"
[[stage]]
stage = "center"
methods = ["gauss", "epsf"]
[[stage]]
stage = "match"
[[stage]]
stage = "plate"
order = 4
[instrument]
scale_arcsec_per_px = 0.209
"""
# astroplate's stage spans (ASTROPLATE_STAGE_TIMES) that make each compared stage.
SPANS = {
    "detection": ["read", "checkpoint hash", "detect"],
    "gauss centroids": ["center: gauss"],
    "ePSF build + fit": ["center: epsf"],
    "match + plate": ["match + plate"],
}


def read_rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def astroplate(exe, work, frames):
    """CPU s per frame of each stage, from the stage times of one run on one thread (the median
    of three runs per stage)."""
    with open(os.path.join(work, "peers.toml"), "w") as f:
        f.write(PIPELINE)
    runs = []
    for _ in range(3):
        env = dict(os.environ, ASTROPLATE_STAGE_TIMES="1")
        p = subprocess.run([exe, "run", "peers.toml", "--out", "ap", "--threads", "1", "--force"], cwd=work,
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        spans = {}
        for line in p.stderr.splitlines():
            if line.startswith("  ") and ": " in line and " s in " in line:
                name, rest = line.strip().rsplit(": ", 1)
                spans[name] = float(rest.split()[0])
        runs.append({k: sum(spans.get(n, 0.0) for n in names) / frames for k, names in SPANS.items()})
    return {k: sorted(r[k] for r in runs)[1] for k in SPANS}


def truth_by_frame(work):
    t = {}
    for r in read_rows(os.path.join(work, "sim", "truth.csv")):
        t.setdefault(r["frame"], []).append(r)
    return t


def nearest(truth, x, y, radius=1.0):
    """Index into truth of each (x, y) within radius px, else -1 (FITS 1-based both)."""
    tx = np.array([[float(r["x"]), float(r["y"])] for r in truth])
    d, i = cKDTree(tx).query(np.column_stack([x, y]), distance_upper_bound=radius)
    return np.where(np.isfinite(d), i, -1)


def catalogue(work):
    rows = read_rows(os.path.join(work, "sim", "catalog_gaia.csv"))
    col = lambda k: np.array([float(r[k]) for r in rows])
    return {k: col(k) for k in ["ra", "dec", "pmra", "pmdec", "phot_g_mean_mag", "ref_epoch"]} | {
        "source_id": [r["source_id"] for r in rows]
    }


def peers_on_frame(path, cat):
    hdr = fits.getheader(path)
    t0 = time.process_time()
    data = fits.getdata(path).astype(np.float64)
    bkg = sep.Background(data)
    sub = data - bkg.back()
    objs = sep.extract(sub, 5.0, err=bkg.globalrms, minarea=5)
    t_detect = time.process_time() - t0

    sigma = float(np.median(np.sqrt(objs["a"] * objs["b"])))
    half = max(2, int(round(2.5 * sigma)))
    h, w = data.shape
    keep = (objs["x"] > half) & (objs["x"] < w - 1 - half) & (objs["y"] > half) & (objs["y"] < h - 1 - half)
    objs = objs[keep]
    t0 = time.process_time()
    cx, cy = [], []
    for o in objs:
        ix, iy = int(round(o["x"])), int(round(o["y"]))
        box = sub[iy - half : iy + half + 1, ix - half : ix + half + 1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            x, y = centroid_2dg(box)
        cx.append(ix - half + x)
        cy.append(iy - half + y)
    t_gauss = time.process_time() - t0
    cx, cy = np.array(cx), np.array(cy)

    t0 = time.process_time()
    size = 2 * int(math.ceil(4 * sigma)) + 1
    bright = np.argsort(-objs["flux"])[:100]
    bright = bright[(objs["peak"][bright] < 0.8 * float(hdr.get("SATURATE", 6e4))) & (objs["flag"][bright] == 0)]
    stars = extract_stars(NDData(sub), Table({"x": cx[bright], "y": cy[bright]}), size=size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        epsf, _ = EPSFBuilder(oversampling=4, maxiters=10, progress_bar=False)(stars)
        phot = PSFPhotometry(epsf, fit_shape=(2 * half + 1, 2 * half + 1), aperture_radius=half)
        res = phot(sub, init_params=Table({"x": cx, "y": cy}))
    t_epsf = time.process_time() - t0
    ex, ey = np.array(res["x_fit"]), np.array(res["y_fit"])

    t0 = time.process_time()
    wcs = WCS(hdr)
    epoch = Time(hdr["DATE-OBS"], scale="utc").jyear + float(hdr.get("EXPTIME", 0.0)) / 2 / 86400 / 365.25
    dt = epoch - cat["ref_epoch"]
    dec = cat["dec"] + cat["pmdec"] * dt / 3.6e6
    ra = cat["ra"] + cat["pmra"] * dt / 3.6e6 / np.cos(np.radians(cat["dec"]))
    px, py = wcs.all_world2pix(ra, dec, 0)
    # The header's pointing is approximate (arcminutes): the offset by a vote over the
    # differences of the brightest stars, as astroplate's offset vote, before the nearest match.
    bd = np.argsort(-objs["flux"])[:80]
    bc = np.argsort(cat["phot_g_mean_mag"])[:200]
    ddx = (px[bc][None, :] - cx[bd][:, None]).ravel()
    ddy = (py[bc][None, :] - cy[bd][:, None]).ravel()
    hist, xe, ye = np.histogram2d(ddx, ddy, bins=[np.arange(-1000, 1001, 4.0)] * 2)
    kx, ky = np.unravel_index(np.argmax(hist), hist.shape)
    near = (np.abs(ddx - xe[kx] - 2) < 6) & (np.abs(ddy - ye[ky] - 2) < 6)
    px, py = px - np.median(ddx[near]), py - np.median(ddy[near])
    d, i = cKDTree(np.column_stack([px, py])).query(np.column_stack([cx, cy]), distance_upper_bound=3.0)
    ok = np.isfinite(d)
    fitted = fit_wcs_from_points(
        (cx[ok], cy[ok]), SkyCoord(ra[i[ok]], dec[i[ok]], unit="deg"), projection="TAN", sip_degree=4
    )
    t_plate = time.process_time() - t0
    pra, pdec = fitted.all_pix2world(cx, cy, 0)
    times = {"detection": t_detect, "gauss centroids": t_gauss, "ePSF build + fit": t_epsf, "match + plate": t_plate}
    # FITS 1-based, as truth.csv.
    return times, {"gauss": (cx + 1, cy + 1), "epsf": (ex + 1, ey + 1)}, (pra, pdec)


def rms(v):
    v = np.asarray(v)
    return float(np.sqrt(np.mean(v**2))) if len(v) else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--astroplate", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--frames", type=int, default=4)
    a = ap.parse_args()
    work = os.path.abspath(a.work)
    os.makedirs(work, exist_ok=True)
    with open(os.path.join(work, "sim.toml"), "w") as f:
        f.write(f'[[stage]]\nstage = "simulate"\npreset = "ynao-1m-m35"\nframes = {a.frames}\nseed = 7\n')
    subprocess.run([a.astroplate, "simulate", "sim.toml", "--out", "sim", "--force"], cwd=work, check=True,
                   stderr=subprocess.DEVNULL)
    ap_stage = astroplate(a.astroplate, work, a.frames)
    truth = truth_by_frame(work)
    cat = catalogue(work)
    names = sorted(truth)

    peer_t = {k: 0.0 for k in ap_stage}
    err = {("peer", m): [] for m in ["gauss", "epsf"]} | {("astroplate", m): [] for m in ["gauss", "epsf"]}
    sky = {"peer": [], "astroplate": []}
    centers = {}
    for name in ["gauss", "epsf"]:
        for r in read_rows(os.path.join(work, "ap", "centers.csv")):
            if r["method"] != name:
                continue
            centers.setdefault((r["frame"], name), []).append(r)
    astrometry = {}
    for r in read_rows(os.path.join(work, "ap", "astrometry.csv")):
        if r["method"] == "gauss":
            astrometry[(r["frame"], r["source_id"])] = r
    for frame in names:
        t = truth[frame]
        times, pos, (pra, pdec) = peers_on_frame(os.path.join(work, "sim", frame), cat)
        for k in peer_t:
            peer_t[k] += times[k] / a.frames
        g = np.array([float(r["g"]) for r in t])
        good = (g >= G_RANGE[0]) & (g <= G_RANGE[1])
        for m in ["gauss", "epsf"]:
            px, py = pos[m]
            ip = nearest(t, px, py)
            rows = [r for r in centers.get((frame, m), []) if r["x"] not in ("", "NaN")]
            ax = np.array([float(r["x"]) for r in rows])
            ay = np.array([float(r["y"]) for r in rows])
            ia = nearest(t, ax, ay)
            both = set(ip[(ip >= 0)]) & set(ia[ia >= 0])
            both = {k for k in both if good[k]}
            for who, idx, x, y in [("peer", ip, px, py), ("astroplate", ia, ax, ay)]:
                for j, k in enumerate(idx):
                    if k in both:
                        err[(who, m)] += [x[j] - float(t[k]["x"]), y[j] - float(t[k]["y"])]
        ip = nearest(t, *pos["gauss"])
        for j, k in enumerate(ip):
            if k < 0 or not good[k]:
                continue
            r = astrometry.get((frame, t[k]["source_id"]))
            if r is None:
                continue
            tra, tdec = float(t[k]["ra"]), float(t[k]["dec"])
            c = math.cos(math.radians(tdec)) * 3.6e6
            sky["peer"] += [(pra[j] - tra) * c, (pdec[j] - tdec) * 3.6e6]
            sky["astroplate"] += [(float(r["ra"]) - tra) * c, (float(r["dec"]) - tdec) * 3.6e6]

    prec = {
        "detection": ("", ""),
        "gauss centroids": (f"{rms(err[('astroplate', 'gauss')]):.4f} px", f"{rms(err[('peer', 'gauss')]):.4f} px"),
        "ePSF build + fit": (f"{rms(err[('astroplate', 'epsf')]):.4f} px", f"{rms(err[('peer', 'epsf')]):.4f} px"),
        "match + plate": (f"{rms(sky['astroplate']):.2f} mas", f"{rms(sky['peer']):.2f} mas"),
    }
    print(f"{a.frames} frames of ynao-1m-m35 (2048^2), one thread, CPU s per frame; precision: rms per axis "
          f"against the truth, G {G_RANGE[0]:g}-{G_RANGE[1]:g}, stars both measured "
          f"({len(err[('peer', 'gauss')]) // 2} centre pairs, {len(sky['peer']) // 2} sky pairs)")
    print("| stage | astroplate s | peer s | peer / astroplate | astroplate precision | peer precision |")
    print("|---|---|---|---|---|---|")
    tot_a = tot_p = 0.0
    for k in ap_stage:
        tot_a += ap_stage[k]
        tot_p += peer_t[k]
        print(f"| {k} | {ap_stage[k]:.4f} | {peer_t[k]:.3f} | {peer_t[k] / max(ap_stage[k], 1e-9):.0f}x | "
              f"{prec[k][0]} | {prec[k][1]} |")
    print(f"| all four | {tot_a:.4f} | {tot_p:.3f} | {tot_p / tot_a:.0f}x | | |")


if __name__ == "__main__":
    sys.exit(main())
