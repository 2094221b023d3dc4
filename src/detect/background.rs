//! Background and noise maps (SExtractor's mesh estimate; Bertin & Arnouts 1996, docs/method/detection.md):
//! per mesh cell 3-sigma-clipped statistics, mode = 2.5 median - 1.5 mean unless the clipped
//! distribution is skewed, a median filter of the mesh, bilinear interpolation between cell
//! centres. The median and MAD come from a fine histogram of the clipped range, so each clipping
//! pass is one scan of the cell.

use crate::image::Image;
use crate::stats::median;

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

/// Histogram span: the first range is centre +- SPAN x (sample sigma); clipping at k <= 3 sigma
/// then never needs values beyond it unless the sample underestimated sigma by 40 %.
const SPAN: f64 = 5.0;
/// Pixels of the cell drawn (evenly spaced) for the first median and MAD.
const SAMPLE: usize = 256;

/// Iterative k-sigma clipping about the median with a MAD-based sigma. One scan of `values`:
/// an evenly spaced sample gives a first median and MAD, a fine histogram of centre +- 5 sigma
/// is built, and every clipping pass then runs on the histogram, with
/// linear interpolation inside the bins cut by the clipping range. None for an empty sample.
pub fn clipped_stats(values: &[f32], k: f64, max_iter: usize) -> Option<ClippedStats> {
    if values.is_empty() {
        return None;
    }
    let step = (values.len() / SAMPLE).max(1);
    let mut sample: Vec<f32> = values.iter().step_by(step).copied().collect();
    // Quantised (whole-ADU) data get 1-ADU bins centred on the integers: spreading each count
    // over its bin is then the uniform quantisation model, where finer bins would put steps in
    // the median and MAD.
    let integer = sample.iter().all(|v| v.fract() == 0.0);
    let m0 = select_median(&mut sample);
    for v in sample.iter_mut() {
        *v = (*v - m0).abs();
    }
    let s0 = select_median(&mut sample) as f64 * MAD_TO_SIGMA;
    let m0 = m0 as f64;
    if s0 <= 0.0 {
        // Quantised or constant data: at least half the sample sits on the median.
        let mean = values.iter().map(|&v| v as f64).sum::<f64>() / values.len() as f64;
        return Some(ClippedStats {
            mean,
            median: m0,
            std: 0.0,
            mode: m0,
            count: values.len(),
        });
    }
    // `width` is the histogram's extent, `span` the first clipping range within it.
    let (a, width, span) = if integer && 2.0 * SPAN * s0 < BINS as f64 - 2.0 {
        let a = (m0 - SPAN * s0).floor() - 0.5;
        (a, BINS as f64, (2.0 * SPAN * s0).ceil() + 1.0)
    } else {
        (m0 - SPAN * s0, 2.0 * SPAN * s0, 2.0 * SPAN * s0)
    };
    let scale = (BINS as f64 / width) as f32;
    let af = a as f32;
    let mut counts = [0u32; BINS];
    for &v in values {
        let t = (v - af) * scale;
        if t >= 0.0 && t < BINS as f32 {
            counts[t as usize] += 1;
        }
    }
    let bw = width / BINS as f64;
    // Bin sums from the bin centres: the mean's error is far below the bin width (sigma / 51).
    let mut sums = [0.0f64; BINS];
    for k in 0..BINS {
        sums[k] = counts[k] as f64 * (a + (k as f64 + 0.5) * bw);
    }
    let mut lo = a;
    let mut hi = a + span;
    let cum = Cumulative::new(&counts, &sums, a, bw);
    let mut last: Option<ClippedStats> = None;
    for _ in 0..max_iter.max(1) {
        let h = Truncated::new(&cum, lo, hi);
        if h.count < 1.0 {
            break;
        }
        let median = h.quantile(0.5);
        let sd = h.mad(median) * MAD_TO_SIGMA;
        let mean = h.sum / h.count;
        let stats = ClippedStats {
            mean,
            median,
            std: sd,
            mode: mode_of(mean, median, sd),
            count: h.count.round() as usize,
        };
        let (nlo, nhi) = ((median - k * sd).max(a), (median + k * sd).min(a + width));
        let done = last.is_some_and(|l| {
            (l.std - sd).abs() <= 1e-4 * sd && (l.median - median).abs() <= 1e-4 * sd
        });
        last = Some(stats);
        if done || sd <= 0.0 {
            break;
        }
        lo = nlo;
        hi = nhi;
    }
    last
}

fn select_median(v: &mut [f32]) -> f32 {
    let n = v.len();
    let (_, m, _) = v.select_nth_unstable_by(n / 2, |a, b| a.total_cmp(b));
    *m
}

/// Cumulative count and sum of a histogram as continuous functions of the value (values taken
/// as uniform within a bin), so a clipped range costs O(1) per evaluation.
struct Cumulative {
    a: f64,
    bw: f64,
    counts: Vec<f64>,
    sums: Vec<f64>,
    cum_counts: Vec<f64>,
    cum_sums: Vec<f64>,
}

impl Cumulative {
    fn new(counts: &[u32; BINS], sums: &[f64; BINS], a: f64, bw: f64) -> Self {
        let mut cc = vec![0.0; BINS + 1];
        let mut cs = vec![0.0; BINS + 1];
        for k in 0..BINS {
            cc[k + 1] = cc[k] + counts[k] as f64;
            cs[k + 1] = cs[k] + sums[k];
        }
        Cumulative {
            a,
            bw,
            counts: counts.iter().map(|&c| c as f64).collect(),
            sums: sums.to_vec(),
            cum_counts: cc,
            cum_sums: cs,
        }
    }

    fn locate(&self, x: f64) -> (usize, f64) {
        let t = ((x - self.a) / self.bw).clamp(0.0, BINS as f64);
        let k = (t.floor() as usize).min(BINS - 1);
        (k, (t - k as f64).clamp(0.0, 1.0))
    }

    /// Number of values below x.
    fn count_below(&self, x: f64) -> f64 {
        let (k, f) = self.locate(x);
        self.cum_counts[k] + f * self.counts[k]
    }

    fn sum_below(&self, x: f64) -> f64 {
        let (k, f) = self.locate(x);
        self.cum_sums[k] + f * self.sums[k]
    }
}

/// The histogram restricted to [lo, hi].
struct Truncated<'a> {
    c: &'a Cumulative,
    lo: f64,
    hi: f64,
    base: f64,
    count: f64,
    sum: f64,
}

impl<'a> Truncated<'a> {
    fn new(c: &'a Cumulative, lo: f64, hi: f64) -> Self {
        let base = c.count_below(lo);
        Truncated {
            c,
            lo,
            hi,
            base,
            count: c.count_below(hi) - base,
            sum: c.sum_below(hi) - c.sum_below(lo),
        }
    }

    /// Number of retained values below x.
    fn cdf(&self, x: f64) -> f64 {
        self.c.count_below(x.clamp(self.lo, self.hi)) - self.base
    }

    /// Inverse of the piecewise-linear CDF: a binary search over the bins, then the position
    /// inside the bin.
    fn quantile(&self, q: f64) -> f64 {
        let target = self.base + q * self.count;
        let c = self.c;
        // First bin whose upper cumulative count reaches the target.
        let k = c.cum_counts[1..]
            .partition_point(|&v| v < target)
            .min(BINS - 1);
        let inside = if c.counts[k] > 0.0 {
            ((target - c.cum_counts[k]) / c.counts[k]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (c.a + (k as f64 + inside) * c.bw).clamp(self.lo, self.hi)
    }

    /// Median absolute deviation about m: the d with half the retained values in [m - d, m + d].
    fn mad(&self, m: f64) -> f64 {
        let half = 0.5 * self.count;
        let (mut lo, mut hi) = (0.0, self.hi - self.lo);
        // 2^-32 of the range: far below the bin width.
        for _ in 0..32 {
            let d = 0.5 * (lo + hi);
            if self.cdf(m + d) - self.cdf(m - d) >= half {
                hi = d
            } else {
                lo = d
            }
        }
        0.5 * (lo + hi)
    }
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
        let c = &self.centres_x;
        let n = c.len();
        let mut k = 0;
        for i in 0..self.width {
            let x = i as f64;
            // Pixels come in increasing x: advance to the centre interval holding x.
            while k + 1 < n && c[k + 1] <= x {
                k += 1;
            }
            let (i0, i1, tx) = if n == 1 || x <= c[0] {
                (0, 0, 0.0)
            } else if k + 1 >= n {
                (n - 1, n - 1, 0.0)
            } else {
                (k, k + 1, (x - c[k]) / (c[k + 1] - c[k]))
            };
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
    if let Some(v) = reflect_axis(x, nx, |x| reflected(m, nx, ny, x, y)) {
        return v;
    }
    if let Some(v) = reflect_axis(y, ny, |y| reflected(m, nx, ny, x, y)) {
        return v;
    }
    m[y as usize * nx + x as usize]
}

/// `reflected` along one axis: `None` inside [0, n), else the reflection through the edge cell
/// of `at`, the mesh along that axis (the edge value itself when there is no mirror cell).
fn reflect_axis(k: i64, n: usize, at: impl Fn(i64) -> f64) -> Option<f64> {
    let ni = n as i64;
    if (0..ni).contains(&k) {
        return None;
    }
    let (e, mirror) = if k < 0 {
        (0, -k)
    } else {
        (ni - 1, 2 * (ni - 1) - k)
    };
    if n == 1 || mirror < 0 || mirror >= ni {
        return Some(at(e));
    }
    Some(2.0 * at(e) - at(mirror))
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
