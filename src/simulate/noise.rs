//! The noise model (docs/method/simulation.md#noise-model): Merline & Howell S/N, and the pixel draw
//! M = pedestal + Poisson(gain * (lambda + sky)) / gain + Normal(0, read^2), optionally clipped
//! and quantised.

use rand::RngExt;
use rand_distr::{Distribution, Poisson, StandardNormal};
use rand_pcg::Pcg64;

/// The terms of the Merline & Howell (1995) S/N besides the star's own electrons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnrTerms {
    /// Pixels in the aperture.
    pub n_pix: f64,
    /// Pixels used to estimate the background (`f64::INFINITY`: known exactly).
    pub n_b: f64,
    /// Sky electrons per pixel.
    pub sky_e: f64,
    /// Dark electrons per pixel.
    pub dark_e: f64,
    /// Read noise, electrons rms.
    pub read_e: f64,
    /// Gain, e-/ADU.
    pub gain: f64,
    /// Quantisation noise, ADU rms (about 0.289).
    pub sigma_f_adu: f64,
}

/// S/N = N / sqrt(N + n_pix (1 + n_pix/n_B) (N_S + N_D + N_R^2 + G^2 sigma_f^2)), N the star's
/// electrons in the aperture.
pub fn merline_howell_snr(n_star_e: f64, t: &SnrTerms) -> f64 {
    let per_pix = t.sky_e + t.dark_e + t.read_e * t.read_e + (t.gain * t.sigma_f_adu).powi(2);
    n_star_e / (n_star_e + t.n_pix * (1.0 + t.n_pix / t.n_b) * per_pix).sqrt()
}

/// How expected counts become recorded pixel values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelNoise {
    /// Noiseless offset added to every pixel (ADU): the paper's pedestal B0, or a CCD bias.
    pub pedestal_adu: f64,
    /// Sky level (ADU), Poisson-distributed together with the source.
    pub sky_adu: f64,
    /// e-/ADU.
    pub gain: f64,
    /// Gaussian noise (ADU rms): the paper's sigma_B, or the read noise.
    pub read_noise_adu: f64,
    /// Draw the source (and sky) electrons from a Poisson distribution; false gives the
    /// expected values (noise-free stars).
    pub poisson: bool,
    /// Clip at this value (ADU), e.g. 65535 or the saturation level.
    pub clip_adu: Option<f64>,
    /// Round to whole ADU.
    pub quantise: bool,
}

impl PixelNoise {
    /// Expected variance of a pixel with expected source counts `lambda` (ADU^2):
    /// V = (lambda + sky)/G + sigma_R^2 (docs/method/simulation.md#noise-model), unclipped and unquantised.
    pub fn variance(&self, lambda: f64) -> f64 {
        let p = if self.poisson {
            (lambda + self.sky_adu) / self.gain
        } else {
            0.0
        };
        p + self.read_noise_adu * self.read_noise_adu
    }

    /// Replaces every expected source count of `pixels` by a recorded value, drawing from `rng`
    /// in pixel order (so a frame depends only on its seed).
    pub fn apply(&self, pixels: &mut [f64], rng: &mut Pcg64) {
        let g = self.gain;
        // Most pixels are sky only: one alias table serves them all.
        let sky_e = self.sky_adu * g;
        let sky_dist = if self.poisson && sky_e > 0.0 {
            PoissonTable::new(sky_e)
        } else {
            None
        };
        for p in pixels.iter_mut() {
            let lam = *p;
            let mut v = if !self.poisson {
                lam + self.sky_adu
            } else if lam > 0.0 {
                let e = (lam + self.sky_adu) * g;
                match Poisson::new(e) {
                    Ok(d) => d.sample(rng) / g,
                    Err(_) => lam + self.sky_adu,
                }
            } else if let Some(d) = &sky_dist {
                d.sample(rng) / g
            } else {
                0.0
            };
            if self.read_noise_adu > 0.0 {
                let z: f64 = StandardNormal.sample(rng);
                v += self.read_noise_adu * z;
            }
            v += self.pedestal_adu;
            if let Some(c) = self.clip_adu {
                v = v.min(c);
            }
            if self.quantise {
                v = round_fast(v);
            }
            *p = v;
        }
    }
}

/// Round half to even; the add-and-subtract of 1.5 * 2^52 avoids a libm call on targets without
/// a rounding instruction (baseline x86-64).
#[inline]
pub fn round_fast(v: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    if v.abs() < 1e15 {
        (v + MAGIC) - MAGIC
    } else {
        v.round()
    }
}

/// Poisson(lambda) by Walker's alias method over k within lambda +- (12 sqrt(lambda) + 12): two
/// uniform draws per sample instead of a rejection loop. The mass left out is below 1e-30.
pub struct PoissonTable {
    k0: u64,
    prob: Vec<f64>,
    alias: Vec<u32>,
}

impl PoissonTable {
    /// None for lambda <= 0, non-finite or above 1e8 (use `rand_distr::Poisson` there).
    pub fn new(lambda: f64) -> Option<PoissonTable> {
        if !(lambda > 0.0 && lambda <= 1e8) {
            return None;
        }
        let half = 12.0 * lambda.sqrt() + 12.0;
        let k0 = (lambda - half).floor().max(0.0) as u64;
        let k1 = (lambda + half).ceil() as u64;
        let n = (k1 - k0 + 1) as usize;
        let ln_l = lambda.ln();
        let mut p: Vec<f64> = (0..n)
            .map(|i| {
                let k = (k0 + i as u64) as f64;
                (k * ln_l - lambda - libm::lgamma(k + 1.0)).exp()
            })
            .collect();
        let total: f64 = p.iter().sum();
        // Vose's construction on probabilities scaled by n.
        for v in p.iter_mut() {
            *v *= n as f64 / total;
        }
        let mut alias = vec![0u32; n];
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| p[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            alias[s] = l as u32;
            p[l] -= 1.0 - p[s];
            if p[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        for i in large.into_iter().chain(small) {
            p[i] = 1.0;
        }
        Some(PoissonTable { k0, prob: p, alias })
    }

    #[inline]
    pub fn sample(&self, rng: &mut Pcg64) -> f64 {
        let n = self.prob.len();
        let i = rng.random_range(0..n);
        let u: f64 = rng.random();
        let j = if u < self.prob[i] {
            i
        } else {
            self.alias[i] as usize
        };
        (self.k0 + j as u64) as f64
    }
}

/// A seed for stream `index` of a run seeded with `master` (SplitMix64 finaliser of both), so
/// that frame k's noise depends on (master, k) only, never on which thread made it.
pub fn derive_seed(master: u64, index: u64) -> u64 {
    let mut z = master ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The RNG of stream `index`.
pub fn rng_for(master: u64, index: u64) -> Pcg64 {
    use rand::SeedableRng;
    Pcg64::seed_from_u64(derive_seed(master, index))
}

/// Uniform draw in [lo, hi).
pub fn uniform(rng: &mut Pcg64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// Standard normal draw.
pub fn normal(rng: &mut Pcg64) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_var(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (
            m,
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0),
        )
    }

    /// Mean and variance of pure-sky pixels within 3 standard errors of the model, for the
    /// paper's Gaussian mode and for Poisson sky with gain and read noise.
    #[test]
    fn sky_mean_and_variance_match_the_model() {
        let n = 200_000;
        let cases = [
            (1000.0, 0.0, 1.0, 10.0, false),
            (1000.0, 0.0, 1.0, 100.0, true),
            (0.0, 1000.0, 1.0, 0.0, true),
            (300.0, 40.0, 2.5, 3.0, true),
        ];
        for (k, &(ped, sky, gain, rn, poisson)) in cases.iter().enumerate() {
            let noise = PixelNoise {
                pedestal_adu: ped,
                sky_adu: sky,
                gain,
                read_noise_adu: rn,
                poisson,
                clip_adu: None,
                quantise: false,
            };
            let mut px = vec![0.0; n];
            noise.apply(&mut px, &mut rng_for(7, k as u64));
            let (m, v) = mean_var(&px);
            let want_m = ped + if poisson { sky } else { 0.0 };
            let want_v = noise.variance(0.0);
            let se_m = (want_v / n as f64).sqrt();
            // Var of the sample variance ~ 2 V^2/(n-1) (plus a small Poisson excess kurtosis).
            let se_v = want_v * (2.0 / (n as f64 - 1.0)).sqrt() * 1.05;
            assert!(
                (m - want_m).abs() < 3.0 * se_m,
                "case {k}: mean {m} vs {want_m}"
            );
            assert!(
                (v - want_v).abs() < 3.0 * se_v,
                "case {k}: var {v} vs {want_v}"
            );
        }
    }

    #[test]
    fn alias_table_reproduces_the_poisson_pmf() {
        for lambda in [0.7, 69.6, 2588.0] {
            let t = PoissonTable::new(lambda).unwrap();
            let n = 400_000;
            let mut rng = rng_for(11, 0);
            let v: Vec<f64> = (0..n).map(|_| t.sample(&mut rng)).collect();
            let (m, var) = mean_var(&v);
            assert!(
                (m - lambda).abs() < 3.0 * (lambda / n as f64).sqrt(),
                "{lambda}: {m}"
            );
            let se_v = lambda * (2.0 / n as f64 + 1.0 / (lambda * n as f64)).sqrt();
            assert!((var - lambda).abs() < 3.0 * se_v, "{lambda}: var {var}");
            // The mode's frequency against the pmf.
            let mode = lambda.floor();
            let f = v.iter().filter(|&&x| x == mode).count() as f64 / n as f64;
            let p = (mode * lambda.ln() - lambda - libm::lgamma(mode + 1.0)).exp();
            assert!(
                (f - p).abs() < 4.0 * (p / n as f64).sqrt(),
                "{lambda}: {f} vs {p}"
            );
        }
        assert!(PoissonTable::new(0.0).is_none());
    }

    #[test]
    fn source_pixels_have_poisson_variance() {
        let noise = PixelNoise {
            pedestal_adu: 1000.0,
            sky_adu: 0.0,
            gain: 1.0,
            read_noise_adu: 10.0,
            poisson: true,
            clip_adu: None,
            quantise: false,
        };
        let n = 100_000;
        let mut px = vec![500.0; n];
        noise.apply(&mut px, &mut rng_for(3, 0));
        let (m, v) = mean_var(&px);
        let want_v = 600.0;
        assert!((m - 1500.0).abs() < 3.0 * (want_v / n as f64).sqrt(), "{m}");
        assert!(
            (v - want_v).abs() < 3.0 * want_v * (2.0 / n as f64).sqrt() * 1.05,
            "{v}"
        );
    }

    #[test]
    fn clip_and_quantise() {
        let noise = PixelNoise {
            pedestal_adu: 1000.0,
            sky_adu: 0.0,
            gain: 1.0,
            read_noise_adu: 1.0,
            poisson: true,
            clip_adu: Some(65535.0),
            quantise: true,
        };
        let mut px = vec![1e6, 3.3, 0.0];
        noise.apply(&mut px, &mut rng_for(1, 0));
        assert_eq!(px[0], 65535.0);
        assert!(px.iter().all(|v| v.fract() == 0.0));
    }

    #[test]
    fn snr_formula() {
        // Pure read noise, n_B infinite: N / sqrt(N + n sigma^2).
        let t = SnrTerms {
            n_pix: 177.0,
            n_b: f64::INFINITY,
            sky_e: 0.0,
            dark_e: 0.0,
            read_e: 10.0,
            gain: 1.0,
            sigma_f_adu: 0.0,
        };
        let s = merline_howell_snr(1000.0, &t);
        assert!((s - 1000.0 / (1000.0f64 + 17700.0).sqrt()).abs() < 1e-12);
        // Finite n_B inflates the background term by 1 + n_pix/n_B.
        let t2 = SnrTerms {
            n_b: 177.0,
            sky_e: 50.0,
            dark_e: 5.0,
            sigma_f_adu: 0.289,
            gain: 2.0,
            ..t
        };
        let per = 50.0 + 5.0 + 100.0 + (2.0f64 * 0.289).powi(2);
        let want = 1000.0 / (1000.0 + 177.0 * 2.0 * per).sqrt();
        assert!((merline_howell_snr(1000.0, &t2) - want).abs() < 1e-12);
    }

    #[test]
    fn seeds_differ_by_stream() {
        assert_ne!(derive_seed(1, 0), derive_seed(1, 1));
        assert_ne!(derive_seed(1, 0), derive_seed(2, 0));
        assert_eq!(derive_seed(5, 9), derive_seed(5, 9));
    }
}
