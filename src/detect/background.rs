//! Background and noise maps (SExtractor's mesh estimate; Bertin & Arnouts 1996, science.md 4):
//! per mesh cell 3-sigma-clipped statistics, mode = 2.5 median - 1.5 mean unless the clipped
//! distribution is skewed, a median filter of the mesh, bilinear interpolation between cell
//! centres. The median and MAD come from a fine histogram of the clipped range, so each clipping
//! pass is one scan of the cell.

use crate::image::Image;

/// MAD of a normal distribution times this is its sigma.
const MAD_TO_SIGMA: f64 = 1.482_602_218_505_602;
/// Histogram bins over the clipping range [centre - k s, centre + k s].
const BINS: usize = 512;
/// Fewer unmasked pixels than this fraction of a full cell: the cell gets its neighbours' value.
const MIN_CELL_FILL: f64 = 0.25;

/// The background of a frame: mesh of levels and noise, their interpolation, the global sigma.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    pub width: usize,
    pub height: usize,
    pub mesh_px: usize,
    /// Cell centres along x and y (0-based px).
    pub centres_x: Vec<f64>,
    pub centres_y: Vec<f64>,
    /// Mesh cells across and down.
    pub nx: usize,
    pub ny: usize,
    /// Filtered mesh levels (ADU), row-major nx x ny.
    pub level: Vec<f64>,
    /// Filtered mesh noise (ADU rms), row-major nx x ny.
    pub rms: Vec<f64>,
    /// Global sigma_bg: the median of the mesh stds (ADU).
    pub sigma_bg: f64,
    /// The median of the mesh levels (ADU).
    pub global_level: f64,
    /// The frame is flat: level and rms are the global values everywhere.
    pub flat: bool,
}

/// Clipped statistics of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClippedStats {
    pub mean: f64,
    pub median: f64,
    /// MAD-based sigma of the clipped sample.
    pub std: f64,
    /// SExtractor's background value: the mode estimate, or the median when skewed.
    pub mode: f64,
    pub count: usize,
}

/// Iterative k-sigma clipping about the median with a MAD-based sigma, computed by histogram.
/// `values` is scanned once per pass; returns None for an empty sample.
pub fn clipped_stats(values: &[f32], k: f64, max_iter: usize) -> Option<ClippedStats> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values {
        let v = v as f64;
        s1 += v;
        s2 += v * v;
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let mean = s1 / n;
    let std = ((s2 / n - mean * mean).max(0.0)).sqrt();
    if hi <= lo {
        return Some(ClippedStats {
            mean,
            median: mean,
            std: 0.0,
            mode: mean,
            count: values.len(),
        });
    }
    // First range: the whole sample when it is narrow, else mean +- (k+2) std (stars make the
    // raw std large, so this range never loses background pixels).
    let (mut a, mut b) = (
        lo.max(mean - (k + 2.0) * std),
        hi.min(mean + (k + 2.0) * std),
    );
    let mut hist = [0u32; BINS];
    let mut last = None;
    for _ in 0..max_iter.max(1) {
        let width = (b - a).max(1e-12);
        let scale = BINS as f64 / width;
        hist.iter_mut().for_each(|h| *h = 0);
        let (mut cnt, mut sum) = (0usize, 0.0f64);
        for &v in values {
            let v = v as f64;
            if v >= a && v <= b {
                let bin = (((v - a) * scale) as usize).min(BINS - 1);
                hist[bin] += 1;
                cnt += 1;
                sum += v;
            }
        }
        if cnt == 0 {
            break;
        }
        let median = hist_quantile(&hist, cnt, 0.5, a, width);
        let mad = hist_mad(&hist, cnt, median, a, width);
        let sd = mad * MAD_TO_SIGMA;
        let mean = sum / cnt as f64;
        let stats = ClippedStats {
            mean,
            median,
            std: sd,
            mode: mode_of(mean, median, sd),
            count: cnt,
        };
        let (na, nb) = (median - k * sd, median + k * sd);
        let done = last.is_some_and(|l: ClippedStats| l.count == cnt) || sd <= 0.0;
        last = Some(stats);
        if done {
            break;
        }
        a = na;
        b = nb;
    }
    last
}

/// SExtractor: mode = 2.5 median - 1.5 mean, unless |mean - median| > 0.3 sigma (crowded or
/// skewed), where the median is the safer value.
fn mode_of(mean: f64, median: f64, std: f64) -> f64 {
    if std > 0.0 && (mean - median).abs() / std < 0.3 {
        2.5 * median - 1.5 * mean
    } else {
        median
    }
}

/// Quantile of a histogram with linear interpolation inside a bin.
fn hist_quantile(hist: &[u32; BINS], count: usize, q: f64, a: f64, width: f64) -> f64 {
    let target = q * count as f64;
    let bw = width / BINS as f64;
    let mut cum = 0.0;
    for (k, &h) in hist.iter().enumerate() {
        let next = cum + h as f64;
        if next >= target && h > 0 {
            return a + bw * (k as f64 + (target - cum) / h as f64);
        }
        cum = next;
    }
    a + width
}

/// Median absolute deviation from `m`: the smallest d with half the sample in [m - d, m + d],
/// read from the interpolated cumulative histogram by bisection.
fn hist_mad(hist: &[u32; BINS], count: usize, m: f64, a: f64, width: f64) -> f64 {
    let bw = width / BINS as f64;
    let mut cum = [0u32; BINS + 1];
    for k in 0..BINS {
        cum[k + 1] = cum[k] + hist[k];
    }
    let cdf = |x: f64| -> f64 {
        let t = (x - a) / bw;
        if t <= 0.0 {
            return 0.0;
        }
        let k = t.floor() as usize;
        if k >= BINS {
            return count as f64;
        }
        cum[k] as f64 + hist[k] as f64 * (t - k as f64)
    };
    let half = 0.5 * count as f64;
    let (mut lo, mut hi) = (0.0, width);
    for _ in 0..40 {
        let d = 0.5 * (lo + hi);
        if cdf(m + d) - cdf(m - d) >= half {
            hi = d;
        } else {
            lo = d;
        }
    }
    0.5 * (lo + hi)
}

/// Cell boundaries along one axis: n = ceil(size / mesh) cells; a last partial cell narrower than
/// half a mesh is merged into its neighbour.
fn cell_edges(size: usize, mesh: usize) -> Vec<usize> {
    let mut n = size.div_ceil(mesh).max(1);
    if n > 1 && size - (n - 1) * mesh < mesh / 2 {
        n -= 1;
    }
    let mut e: Vec<usize> = (0..n).map(|k| k * mesh).collect();
    e.push(size);
    e
}

impl Background {
    /// Estimates the background of `image`. `flat_tolerance_sigma`: when every filtered mesh level
    /// lies within this many sigma_bg of the global level, the frame is declared flat.
    pub fn estimate(
        image: &Image,
        mesh_px: usize,
        clip_sigma: f64,
        clip_iter: usize,
        filter_size: usize,
        flat_tolerance_sigma: f64,
    ) -> Option<Background> {
        let (w, h) = (image.width, image.height);
        let ex = cell_edges(w, mesh_px);
        let ey = cell_edges(h, mesh_px);
        let (nx, ny) = (ex.len() - 1, ey.len() - 1);
        let mut level = vec![f64::NAN; nx * ny];
        let mut rms = vec![f64::NAN; nx * ny];
        let mut buf: Vec<f32> = Vec::with_capacity(mesh_px * mesh_px * 2);
        for cy in 0..ny {
            for cx in 0..nx {
                buf.clear();
                for j in ey[cy]..ey[cy + 1] {
                    let row = &image.data[j * w + ex[cx]..j * w + ex[cx + 1]];
                    if image.mask.is_empty() {
                        buf.extend(row.iter().map(|&v| v as f32));
                    } else {
                        let mrow = &image.mask[j * w + ex[cx]..j * w + ex[cx + 1]];
                        buf.extend(
                            row.iter()
                                .zip(mrow)
                                .filter(|(_, m)| !**m)
                                .map(|(&v, _)| v as f32),
                        );
                    }
                }
                let full = (ex[cx + 1] - ex[cx]) * (ey[cy + 1] - ey[cy]);
                if (buf.len() as f64) < MIN_CELL_FILL * full as f64 {
                    continue;
                }
                if let Some(s) = clipped_stats(&buf, clip_sigma, clip_iter) {
                    level[cy * nx + cx] = s.mode;
                    rms[cy * nx + cx] = s.std;
                }
            }
        }
        if level.iter().all(|v| v.is_nan()) {
            return None;
        }
        fill_missing(&mut level, nx, ny);
        fill_missing(&mut rms, nx, ny);
        let level = median_filter(&level, nx, ny, filter_size);
        let rms = median_filter(&rms, nx, ny, filter_size);
        let sigma_bg = median(&rms);
        let global_level = median(&level);
        let flat = level
            .iter()
            .all(|&l| (l - global_level).abs() <= flat_tolerance_sigma * sigma_bg);
        Some(Background {
            width: w,
            height: h,
            mesh_px,
            centres_x: centres(&ex),
            centres_y: centres(&ey),
            nx,
            ny,
            level,
            rms,
            sigma_bg,
            global_level,
            flat,
        })
    }

    /// Interpolation weights along one axis: (k0, k1, t) with value = (1-t) m[k0] + t m[k1];
    /// constant beyond the outermost centres.
    fn axis_weights(c: &[f64], v: f64) -> (usize, usize, f64) {
        let n = c.len();
        if n == 1 || v <= c[0] {
            return (0, 0, 0.0);
        }
        if v >= c[n - 1] {
            return (n - 1, n - 1, 0.0);
        }
        // c is increasing: the first centre above v.
        let k1 = c.partition_point(|&ck| ck <= v);
        let k0 = k1 - 1;
        (k0, k1, (v - c[k0]) / (c[k1] - c[k0]))
    }

    fn interp(&self, mesh: &[f64], x: f64, y: f64) -> f64 {
        let (i0, i1, tx) = Self::axis_weights(&self.centres_x, x);
        let (j0, j1, ty) = Self::axis_weights(&self.centres_y, y);
        let row = |j: usize| (1.0 - tx) * mesh[j * self.nx + i0] + tx * mesh[j * self.nx + i1];
        (1.0 - ty) * row(j0) + ty * row(j1)
    }

    /// Background level at (x, y) (0-based px).
    pub fn level_at(&self, x: f64, y: f64) -> f64 {
        if self.flat {
            self.global_level
        } else {
            self.interp(&self.level, x, y)
        }
    }

    /// Background noise (rms, ADU) at (x, y).
    pub fn rms_at(&self, x: f64, y: f64) -> f64 {
        if self.flat {
            self.sigma_bg
        } else {
            self.interp(&self.rms, x, y)
        }
    }

    /// Fills the level and rms of every pixel of row `j` (each of length `width`): one vertical
    /// interpolation of the mesh per row, then linear pieces along the row.
    pub fn fill_row(&self, j: usize, level: &mut [f64], rms: &mut [f64]) {
        if self.flat {
            level.fill(self.global_level);
            rms.fill(self.sigma_bg);
            return;
        }
        let (j0, j1, ty) = Self::axis_weights(&self.centres_y, j as f64);
        let col = |m: &[f64], k: usize| (1.0 - ty) * m[j0 * self.nx + k] + ty * m[j1 * self.nx + k];
        let lv: Vec<f64> = (0..self.nx).map(|k| col(&self.level, k)).collect();
        let rv: Vec<f64> = (0..self.nx).map(|k| col(&self.rms, k)).collect();
        for i in 0..self.width {
            let (i0, i1, tx) = Self::axis_weights(&self.centres_x, i as f64);
            level[i] = (1.0 - tx) * lv[i0] + tx * lv[i1];
            rms[i] = (1.0 - tx) * rv[i0] + tx * rv[i1];
        }
    }
}

fn centres(edges: &[usize]) -> Vec<f64> {
    edges
        .windows(2)
        .map(|e| (e[0] + e[1] - 1) as f64 / 2.0)
        .collect()
}

fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Cells without a value take the median of the valid cells within growing square rings.
fn fill_missing(m: &mut [f64], nx: usize, ny: usize) {
    let src = m.to_vec();
    for cy in 0..ny {
        for cx in 0..nx {
            if src[cy * nx + cx].is_finite() {
                continue;
            }
            for r in 1..nx.max(ny) as i64 {
                let mut vals = Vec::new();
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                        if x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny {
                            let v = src[y as usize * nx + x as usize];
                            if v.is_finite() {
                                vals.push(v);
                            }
                        }
                    }
                }
                if !vals.is_empty() {
                    m[cy * nx + cx] = median(&vals);
                    break;
                }
            }
        }
    }
}

/// Mesh value with point reflection beyond the edges (m[-k] = 2 m[0] - m[k]), which keeps a linear
/// trend linear, so the median filter does not bend a gradient at the frame edges.
fn reflected(m: &[f64], nx: usize, ny: usize, x: i64, y: i64) -> f64 {
    let (nxi, nyi) = (nx as i64, ny as i64);
    if x < 0 || x >= nxi {
        let (e, mirror) = if x < 0 {
            (0, -x)
        } else {
            (nxi - 1, 2 * (nxi - 1) - x)
        };
        if nx == 1 || mirror < 0 || mirror >= nxi {
            return reflected(m, nx, ny, e, y);
        }
        return 2.0 * reflected(m, nx, ny, e, y) - reflected(m, nx, ny, mirror, y);
    }
    if y < 0 || y >= nyi {
        let (e, mirror) = if y < 0 {
            (0, -y)
        } else {
            (nyi - 1, 2 * (nyi - 1) - y)
        };
        if ny == 1 || mirror < 0 || mirror >= nyi {
            return reflected(m, nx, ny, x, e);
        }
        return 2.0 * reflected(m, nx, ny, x, e) - reflected(m, nx, ny, x, mirror);
    }
    m[y as usize * nx + x as usize]
}

/// size x size median filter of the mesh, reflected at the edges.
fn median_filter(m: &[f64], nx: usize, ny: usize, size: usize) -> Vec<f64> {
    if size <= 1 {
        return m.to_vec();
    }
    let h = (size / 2) as i64;
    let mut out = vec![0.0; m.len()];
    let mut vals = Vec::with_capacity(size * size);
    for cy in 0..ny as i64 {
        for cx in 0..nx as i64 {
            vals.clear();
            for y in cy - h..=cy + h {
                for x in cx - h..=cx + h {
                    vals.push(reflected(m, nx, ny, x, y));
                }
            }
            out[cy as usize * nx + cx as usize] = median(&vals);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    #[test]
    fn clipped_stats_of_normal_sample_with_outliers() {
        let mut rng = Pcg64::seed_from_u64(7);
        let nd = Normal::new(100.0, 5.0).unwrap();
        let mut v: Vec<f32> = (0..20000).map(|_| nd.sample(&mut rng) as f32).collect();
        // 5 % bright outliers (stars) must not move the estimate much.
        for k in 0..1000 {
            v[k * 20] = 1000.0 + k as f32;
        }
        let s = clipped_stats(&v, 3.0, 10).unwrap();
        assert!((s.median - 100.0).abs() < 0.3, "{s:?}");
        assert!((s.mode - 100.0).abs() < 0.4, "{s:?}");
        assert!((s.std / 5.0 - 1.0).abs() < 0.03, "{s:?}");
    }

    #[test]
    fn gradient_is_followed_and_flat_frame_is_global() {
        let mut rng = Pcg64::seed_from_u64(11);
        let nd = Normal::new(0.0, 10.0).unwrap();
        let (w, h) = (256, 192);
        let mut img = Image::filled(w, h, 0.0);
        for j in 0..h {
            for i in 0..w {
                img.set(i, j, 500.0 + 0.1 * i as f64 + nd.sample(&mut rng));
            }
        }
        let bg = Background::estimate(&img, 64, 3.0, 10, 3, 0.2).unwrap();
        assert!(!bg.flat);
        assert!((bg.sigma_bg / 10.0 - 1.0).abs() < 0.05, "{}", bg.sigma_bg);
        // A ramp of 6.4 ADU per cell widens each cell's distribution by 6.4/sqrt(12) in
        // quadrature: sigma 10.2, still within 5 %.
        // Inside the outer cell centres the bilinear map follows a linear ramp (the 3x3 median
        // of a monotone ramp is the ramp itself).
        for &(x, y) in &[(40.0, 40.0), (128.0, 100.0), (200.0, 150.0)] {
            let want = 500.0 + 0.1 * x;
            assert!(
                (bg.level_at(x, y) - want).abs() < 0.6,
                "at {x}: {}",
                bg.level_at(x, y)
            );
        }
        let mut flat = Image::filled(w, h, 0.0);
        for v in flat.data.iter_mut() {
            *v = 1000.0 + nd.sample(&mut rng);
        }
        let bg = Background::estimate(&flat, 64, 3.0, 10, 3, 0.2).unwrap();
        assert!(bg.flat);
        assert!((bg.level_at(3.0, 190.0) - 1000.0).abs() < 0.5);
    }
}
