//! Pixels of a fitting window hit by a cosmic ray or a hot pixel (docs/method/centering.md#hit-pixels):
//! found on the residuals of a finished fit and left out of the refit, so that one hit on a
//! star no longer moves its centre by a large fraction of a pixel.
//!
//! A pixel is a hit when its residual is (1) more than `k_sigma` noise sigmas above the model,
//! (2) as far above the median residual of its four neighbours (sharper than any PSF: a
//! neighbouring star or a model too flat in the core raise the neighbours too), and (3) at
//! least `min_excess` of the star's own light there (a slightly wrong model of a bright core
//! is many sigmas off but a small fraction of the light). Where more than `max_fraction` of
//! the window would go, the model is wrong rather than the pixels and none is taken.

use super::Pixel;
use super::models::VarianceModel;
use crate::stats::median;

/// Leaves the pixels whose centres are in `hits` out of `pixels`.
pub fn drop_hits(pixels: &mut Vec<Pixel>, hits: &[(f64, f64)]) {
    if !hits.is_empty() {
        pixels.retain(|p| !hits.contains(&(p.x, p.y)));
    }
}

/// How many of `hits` lie within `radius` of (x, y): those of the final window (it may have
/// moved since they were found).
pub fn within(hits: &[(f64, f64)], x: f64, y: f64, radius: f64) -> usize {
    let r2 = radius * radius;
    hits.iter()
        .filter(|h| (h.0 - x).powi(2) + (h.1 - y).powi(2) <= r2)
        .count()
}

/// Passes of the test per star: a second catches a hit that the first fit's pull had hidden.
pub const PASSES: usize = 2;

/// The test's settings and the noise it measures residuals against.
#[derive(Debug, Clone, Copy)]
pub struct HitTest {
    pub variance: VarianceModel,
    pub k_sigma: f64,
    pub min_excess: f64,
    pub max_fraction: f64,
}

impl HitTest {
    pub fn new(variance: VarianceModel) -> Self {
        HitTest {
            variance,
            k_sigma: 5.0,
            min_excess: 0.5,
            max_fraction: 0.05,
        }
    }

    /// Appends to `hits` the pixel centres of `pixels` that the test rejects against the model
    /// values `model` (aligned with `pixels`); returns how many it appended.
    pub fn find(&self, pixels: &[Pixel], model: &[f64], hits: &mut Vec<(f64, f64)>) -> usize {
        let n = pixels.len();
        if n < 9 {
            return 0;
        }
        let resid = |i: usize| pixels[i].value - model[i];
        let excess = |i: usize, scale: f64| {
            let r = resid(i);
            let source = (model[i] - self.variance.background_adu).max(0.0);
            r > self.k_sigma * scale * self.variance.variance(model[i]).sqrt()
                && r >= self.min_excess * source
        };
        // The scale below is at least 1, so a window without a pixel over the limit at scale 1
        // (nearly every star) has no hit: no allocation for it.
        if !(0..n).any(|i| excess(i, 1.0)) {
            return 0;
        }
        // The noise model may be off by a factor (an unknown gain): rescale it by the window's
        // own scatter, never below the model.
        let z: Vec<f64> = (0..n)
            .map(|i| (resid(i) / self.variance.variance(model[i]).sqrt()).abs())
            .collect();
        let scale = (1.4826 * median(&z)).max(1.0);
        let (x0, y0) = pixels
            .iter()
            .fold((f64::INFINITY, f64::INFINITY), |(a, b), p| {
                (a.min(p.x), b.min(p.y))
            });
        let x1 = pixels.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
        let w = (x1 - x0) as usize + 1;
        let h = pixels
            .iter()
            .map(|p| (p.y - y0) as usize)
            .max()
            .unwrap_or(0)
            + 1;
        let mut grid = vec![f64::NAN; w * h];
        let at = |p: &Pixel| (p.y - y0) as usize * w + (p.x - x0) as usize;
        for (i, p) in pixels.iter().enumerate() {
            grid[at(p)] = resid(i);
        }
        let before = hits.len();
        for (i, p) in pixels.iter().enumerate() {
            if !excess(i, scale) {
                continue;
            }
            let limit = self.k_sigma * scale * self.variance.variance(model[i]).sqrt();
            let (ix, iy) = ((p.x - x0) as usize, (p.y - y0) as usize);
            let around: Vec<f64> = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .filter_map(|&(dx, dy)| {
                    let (qx, qy) = (ix as i64 + dx, iy as i64 + dy);
                    (qx >= 0 && qy >= 0 && (qx as usize) < w && (qy as usize) < h)
                        .then(|| grid[qy as usize * w + qx as usize])
                        .filter(|r| !r.is_nan())
                })
                .collect();
            if around.len() < 2 {
                continue;
            }
            if resid(i) - median(&around) > limit {
                hits.push((p.x, p.y));
            }
        }
        let found = hits.len() - before;
        // At least one hit may go, however small the window (13 pixels at FWHM 2 px).
        if found as f64 > (self.max_fraction * n as f64).floor().max(1.0) {
            hits.truncate(before);
            return 0;
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn star(amp: f64, sigma: f64) -> (Vec<Pixel>, Vec<f64>) {
        let mut px = Vec::new();
        let mut m = Vec::new();
        for j in 0..21 {
            for i in 0..21 {
                let (dx, dy) = (i as f64 - 10.0, j as f64 - 10.0);
                let v = 100.0 + amp * (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
                px.push(Pixel {
                    x: i as f64,
                    y: j as f64,
                    value: v,
                    weight: 1.0,
                });
                m.push(v);
            }
        }
        (px, m)
    }

    fn test() -> HitTest {
        HitTest::new(VarianceModel {
            gain_e_per_adu: 1.0,
            background_adu: 100.0,
            floor_adu2: 100.0,
        })
    }

    #[test]
    fn a_sharp_hit_on_the_wing_is_found_and_nothing_else() {
        let (mut px, m) = star(5000.0, 2.0);
        // 13, 10 is 3 px (1.5 sigma) from the centre: the star gives 1620 ADU there.
        px[10 * 21 + 13].value += 3000.0;
        let mut hits = Vec::new();
        assert_eq!(test().find(&px, &m, &mut hits), 1);
        assert_eq!(hits, vec![(13.0, 10.0)]);
    }

    #[test]
    fn a_smooth_excess_or_a_small_core_misfit_is_not_a_hit() {
        // A model 10 % too faint everywhere (a width error) is many sigmas off in the core of a
        // bright star, but smooth and a small fraction of its light.
        let (px, m) = star(2e5, 2.0);
        let low: Vec<f64> = m.iter().map(|v| 100.0 + (v - 100.0) * 0.9).collect();
        let mut hits = Vec::new();
        assert_eq!(test().find(&px, &low, &mut hits), 0);
        // An undetected neighbour 4 px away, as bright as the star: not sharp.
        let (mut px, m) = star(5000.0, 2.0);
        for p in px.iter_mut() {
            let (dx, dy) = (p.x - 14.0, p.y - 10.0);
            p.value += 5000.0 * (-(dx * dx + dy * dy) / 8.0).exp();
        }
        assert_eq!(test().find(&px, &m, &mut hits), 0);
        assert!(hits.is_empty());
    }
}
