#!/usr/bin/env python3
"""Independent frame FWHM of the real frames src/detect/tests_real.rs checks (no numpy needed).

Usage (from the crate root, with the shared data folder beside the repository):
    python3 tests/reference/fwhm_reference.py ../shared/data/real

Method, chosen to share nothing with src/detect/ but the definition of the number: FWHM =
2.35482 sigma of a circular Gaussian laid on the pixel grid (pixel centres, no pixel
integration: what a point-sampled Gaussian fit reports, so a star's sigma here includes the
pixel's 1/12 px^2).
  * FITS read by hand (BITPIX 16 / -32, BZERO, BSCALE, gzip).
  * Stars: pixels whose
    3 x 3 box sum is the maximum of their 7 x 7 box, at least 20 px from the edge, whose box sum
    above the local sky (median of the annulus 8-12 px) is at least SIGNIFICANCE times its noise
    (3 x 1.4826 MAD of the annulus), with no other such maximum brighter than a tenth of theirs
    within 12 px, and not a flat top within 2 % of the frame's highest pixel (saturation).
  * Each star's sigma: adaptive (Gaussian-weighted, elliptical-weight-free) second moments,
    Bernstein & Jarvis 2002 section 3: with weight w = exp(-r^2 / (2 s^2)) about the weighted
    centroid, M = sum(w I r^2) / (2 sum(w I)); for a Gaussian of sigma t, M = t^2 s^2 / (t^2 + s^2),
    and the iteration s^2 <- 2 M converges to s = t. Summed within 4 s; at most 50 iterations.
  * The frame's FWHM: 2.35482 x the median sigma of the 40 highest-peak stars that converged.
  * The M13 frames are too faint for 8 sigma one by one: the last row is the sum of frames 1-3
    (the data README: no shift between them), with stars from 3.5 sigma.
Prints one tab-separated row per file: file, stars used, median FWHM (px), and the quartiles.
"""
import gzip
import math
import struct
import sys
from pathlib import Path

# A star's 3 x 3 sum above the sky, in sigma of that sum.
SIGNIFICANCE = 8.0


def read_fits(path):
    op = gzip.open if str(path).endswith(".gz") else open
    with op(path, "rb") as f:
        raw = f.read()
    cards = {}
    off = 0
    while True:
        block = raw[off:off + 2880]
        off += 2880
        done = False
        for i in range(0, 2880, 80):
            c = block[i:i + 80].decode("ascii", "replace")
            key = c[:8].strip()
            if key == "END":
                done = True
                break
            if c[8:10] == "= ":
                v = c[10:].split("/")[0].strip()
                cards[key] = v
        if done:
            break
    bitpix = int(cards["BITPIX"])
    nx, ny = int(cards["NAXIS1"]), int(cards["NAXIS2"])
    bzero = float(cards.get("BZERO", "0"))
    bscale = float(cards.get("BSCALE", "1"))
    n = nx * ny
    fmt = {16: "h", -32: "f", 32: "i", -64: "d"}[bitpix]
    size = struct.calcsize(fmt)
    vals = struct.unpack(">" + fmt * n, raw[off:off + n * size])
    data = [bzero + bscale * v for v in vals]
    return data, nx, ny


def median(v):
    s = sorted(v)
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


def sky_of(data, nx, i, j, r0=8.0, r1=12.0):
    ann = []
    for b in range(j - int(r1), j + int(r1) + 1):
        for a in range(i - int(r1), i + int(r1) + 1):
            r2 = (a - i) ** 2 + (b - j) ** 2
            if r0 * r0 <= r2 <= r1 * r1:
                ann.append(data[b * nx + a])
    med = median(ann)
    mad = median([abs(x - med) for x in ann])
    return med, 1.4826 * mad


def adaptive_sigma(data, nx, ny, i, j, sky):
    s = 1.5
    cx, cy = float(i), float(j)
    for _ in range(50):
        h = int(math.ceil(4 * s))
        sw = swx = swy = swr = 0.0
        for b in range(max(0, int(cy) - h), min(ny, int(cy) + h + 2)):
            for a in range(max(0, int(cx) - h), min(nx, int(cx) + h + 2)):
                r2 = (a - cx) ** 2 + (b - cy) ** 2
                if r2 > (4 * s) ** 2:
                    continue
                w = math.exp(-r2 / (2 * s * s)) * (data[b * nx + a] - sky)
                sw += w
                swx += w * a
                swy += w * b
                swr += w * r2
        if sw <= 0:
            return None
        m = swr / (2 * sw)
        new_s = math.sqrt(max(2 * m, 0.01))
        cx, cy = swx / sw, swy / sw
        if abs(new_s - s) < 1e-5:
            return new_s
        s = new_s
        if s > 20:
            return None
    return None


def frame_fwhm(path, also=(), significance=SIGNIFICANCE):
    data, nx, ny = read_fits(path)
    for other in also:
        more, _, _ = read_fits(other)
        data = [a + b for a, b in zip(data, more)]
    top = max(data)
    edge = 20
    # 3 x 3 box sums: stars are chosen by them rather than by their peak pixel, which on faint
    # frames favours stars that noise made sharp.
    box = [0.0] * (nx * ny)
    for j in range(1, ny - 1):
        for i in range(1, nx - 1):
            box[j * nx + i] = sum(data[(j + b) * nx + i + a] for b in (-1, 0, 1) for a in (-1, 0, 1))
    maxima = []
    for j in range(edge, ny - edge):
        row = j * nx
        for i in range(edge, nx - edge):
            v = box[row + i]
            if v < box[row + i - 1] or v < box[row + i + 1]:
                continue
            if all(v >= box[(j + b) * nx + i + a] for b in range(-3, 4) for a in range(-3, 4)):
                maxima.append((v, i, j))
    stars = []
    for v, i, j in maxima:
        sky, noise = sky_of(data, nx, i, j)
        if noise > 0 and (v - 9 * sky) >= significance * 3 * noise:
            stars.append((v - 9 * sky, i, j, sky))
    kept = []
    for p, i, j, sky in stars:
        crowded = any((a - i) ** 2 + (b - j) ** 2 <= 144 and (a, b) != (i, j) and q > 0.1 * p
                      for q, a, b, _ in stars)
        # Saturated or clipped: within 2 % of the frame's highest pixel, with another pixel of
        # the 3 x 3 core equal to the peak.
        core = [data[(j + b) * nx + i + a] for b in (-1, 0, 1) for a in (-1, 0, 1)]
        flat = max(core) >= 0.98 * top and core.count(max(core)) > 1
        if not crowded and not flat:
            kept.append((p, i, j, sky))
    kept.sort(reverse=True)
    print(f"{path.name}: {len(maxima)} maxima, {len(stars)} stars, {len(kept)} isolated", file=sys.stderr)
    sig = []
    for p, i, j, sky in kept:
        s = adaptive_sigma(data, nx, ny, i, j, sky)
        if s is not None:
            sig.append(s)
        if len(sig) == 40:
            break
    f = sorted(2.35482 * s for s in sig)
    if not f:
        return 0, float("nan"), float("nan"), float("nan")
    q = lambda x: f[min(len(f) - 1, int(x * len(f)))]
    return len(f), median(f), q(0.25), q(0.75)


if __name__ == "__main__":
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/real")
    files = [f"m13_amateur_5frames_astropy_data/M13_blue_000{k}.fits" for k in range(1, 6)] + [
        f"2mass_m17_ks_tiles_astropy_data/aK_asky_990502s{s}.fits.gz"
        for s in ["1350080", "1350092", "1420186", "1420198", "1430080", "1430092", "1440186", "1440198"]
    ]
    for name in files:
        n, med, q1, q3 = frame_fwhm(root / name)
        print(f"{name}\t{n}\t{med:.3f}\t{q1:.3f}\t{q3:.3f}", flush=True)
    m13 = [root / f"m13_amateur_5frames_astropy_data/M13_blue_000{k}.fits" for k in range(1, 4)]
    n, med, q1, q3 = frame_fwhm(m13[0], m13[1:], 3.5)
    print(f"m13 frames 1-3 summed, 3.5 sigma\t{n}\t{med:.3f}\t{q1:.3f}\t{q3:.3f}", flush=True)
