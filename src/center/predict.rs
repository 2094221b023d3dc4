//! The linearised least-squares prediction of one star's centring error by a given model,
//! weights and window (docs/method/bounds.md#least-squares-prediction): the sandwich
//! A^-1 (sum w^2 V J J^T) A^-1 with A = sum w J J^T, with the Jacobian taken where the fit
//! converges on the noise-free star. A model that is not the star's profile converges off the
//! true centre at most pixel phases; that offset is the method's bias at this phase, and adds
//! to the noise in its error.

use super::NoiseModel;
use crate::lsq::linalg::spd_inverse;
use crate::lsq::models::{Gaussian, Moffat, moffat_fwhm_su};
use crate::lsq::window::disc;
use crate::lsq::{Model, Weighting};
use crate::psf::Epsf;

/// The noise-free star a prediction is made for: its profile, flux and local background
/// (ADU), and the frame's noise.
#[derive(Clone, Copy)]
pub struct Star<'a> {
    pub psf: &'a dyn Epsf,
    pub flux: f64,
    pub background: f64,
    pub noise: &'a NoiseModel,
    /// Noise draws over which a 1/M-weighted fit's error is averaged, 0 to take its weights at
    /// the noise-free counts. The weights are the measured counts' own, so they move with the
    /// noise they weigh; where counts are few that costs far more than the linearised error
    /// says (docs/method/bounds.md#least-squares-prediction).
    pub weight_draws: usize,
}

impl Star<'_> {
    /// The expected count and variance of the pixel at offset (dx, dy) from the star.
    fn pixel(&self, dx: f64, dy: f64) -> (f64, f64) {
        let lambda = self.flux * self.psf.value(dx, dy);
        let sky = self.noise.sky_at(self.background);
        let var = lambda.max(0.0) / self.noise.gain_e_per_adu + self.noise.floor_adu2(sky);
        (self.background + lambda, var)
    }
}

/// The predicted error of x and y: variance (px^2) and bias (px) of each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub var: [f64; 2],
    pub bias: [f64; 2],
}

impl Prediction {
    /// Mean square error per axis, px^2.
    pub fn mse(&self) -> f64 {
        0.5 * (self.var[0] + self.bias[0].powi(2) + self.var[1] + self.bias[1].powi(2))
    }
}

/// A fit's analytic model: which one, and its start on the star.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Analytic {
    /// Sampled Gaussian + baseline, width starting at `sigma_px`.
    Gaussian { sigma_px: f64 },
    /// Moffat (free beta) + baseline.
    Moffat { sigma_px: f64 },
}

fn weight(w: Weighting, m: f64, v: f64) -> f64 {
    match w {
        Weighting::Unit => 1.0,
        Weighting::Counts => 1.0 / m.max(1.0),
        Weighting::Model => 1.0 / v.max(1e-12),
    }
}

/// Row 0 and 1 of A^-1 for the rows (w, J) of a fit.
fn position_rows<const N: usize>(a: &[[f64; N]; N]) -> Option<[[f64; N]; 2]> {
    let ai = spd_inverse(a)?;
    Some([ai[0], ai[1]])
}

/// One pixel of a predicted fit: its noise-free count and variance (ADU, ADU^2) and the model's
/// gradient there.
type Row<const N: usize> = (f64, f64, [f64; N]);

/// How a star's pixel noise is drawn for a 1/M-weighted fit.
#[derive(Clone, Copy)]
struct Draws {
    n: usize,
    /// The star's own, so that stars do not share a noise pattern, and the same for every
    /// setting, so that settings are compared on the same draws.
    seed: u64,
    /// The Poisson part of a pixel of count m is m + this (ADU): the source and the sky.
    poisson_offset_adu: f64,
    gain_e_per_adu: f64,
}

impl Draws {
    fn of(s: &Star, phase: (f64, f64)) -> Self {
        Draws {
            n: s.weight_draws,
            seed: s.flux.to_bits()
                ^ phase.0.to_bits().rotate_left(21)
                ^ phase.1.to_bits().rotate_left(42),
            poisson_offset_adu: s.noise.sky_at(s.background) - s.background,
            gain_e_per_adu: s.noise.gain_e_per_adu,
        }
    }
}

/// Var(x), Var(y) of the linearised estimator over `rows` weighted by `w`; `extra` adds a
/// variance of each row's data that is not pixel noise (an ePSF table's own error). With
/// `draws.n` > 0, 1/M weights are those of the noisy counts.
fn sandwich<const N: usize>(
    rows: &[Row<N>],
    extra: &[f64],
    w: Weighting,
    draws: Draws,
) -> Option<[f64; 2]> {
    let mut a = [[0.0; N]; N];
    for &(m, v, j) in rows {
        let wt = weight(w, m, v);
        for p in 0..N {
            for q in 0..N {
                a[p][q] += wt * j[p] * j[q];
            }
        }
    }
    let r = position_rows(&a)?;
    let mut var = [0.0; 2];
    for (k, &(m, v, j)) in rows.iter().enumerate() {
        let wt = weight(w, m, v);
        let v = v + extra.get(k).copied().unwrap_or(0.0);
        for (axis, row) in r.iter().enumerate() {
            let g: f64 = row.iter().zip(&j).map(|(a, b)| a * b).sum();
            var[axis] += wt * wt * v * g * g;
        }
    }
    if w == Weighting::Counts && draws.n > 0 {
        let ratio = drawn(rows, extra, draws, &r)?;
        var = [var[0] * ratio[0], var[1] * ratio[1]];
    }
    var.iter().all(|v| v.is_finite()).then_some(var)
}

/// How much the noise of 1/M weights adds to the linearised variance, per axis: over noise
/// draws, the mean square error of the fits weighted by 1/max(M, 1) of their own noisy counts
/// M = m + e, over that of the same draws with the weights of the noise-free counts. The
/// ratio, not the drawn variance itself, so that the draws' own scatter cancels where the
/// weights hardly move. e has the pixel's variance and the skewness of its Poisson part
/// (Cornish-Fisher: a Gaussian draw puts too many faint pixels near zero counts, where the
/// weight is largest); the table's error adds to the data, not to the weights. `r0`: the
/// position rows of the noise-free weights' inverse normal matrix.
fn drawn<const N: usize>(
    rows: &[Row<N>],
    extra: &[f64],
    draws: Draws,
    r0: &[[f64; N]; 2],
) -> Option<[f64; 2]> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    // Weights that move by under 3 % change the error by under a tenth of a per cent.
    if rows.iter().all(|&(m, v, _)| v.sqrt() < 0.03 * m.max(1.0)) {
        return Some([1.0; 2]);
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(draws.seed);
    let g2 = draws.gain_e_per_adu.powi(2);
    let skew: Vec<f64> = rows
        .iter()
        .map(|&(m, v, _)| (m + draws.poisson_offset_adu).max(0.0) / g2 / v.powf(1.5))
        .collect();
    let (mut moving, mut held) = ([0.0; 2], [0.0; 2]);
    for _ in 0..draws.n {
        let (mut a, mut b, mut b0) = ([[0.0; N]; N], [0.0; N], [0.0; N]);
        for (k, &(m, v, j)) in rows.iter().enumerate() {
            let z: f64 = StandardNormal.sample(&mut rng);
            let e_pix = v.sqrt() * (z + skew[k] / 6.0 * (z * z - 1.0));
            let e_table = extra.get(k).map_or(0.0, |t| {
                let z: f64 = StandardNormal.sample(&mut rng);
                t.sqrt() * z
            });
            let (wt, w0) = (1.0 / (m + e_pix).max(1.0), 1.0 / m.max(1.0));
            for p in 0..N {
                b[p] += wt * j[p] * (e_pix + e_table);
                b0[p] += w0 * j[p] * (e_pix + e_table);
                for q in 0..N {
                    a[p][q] += wt * j[p] * j[q];
                }
            }
        }
        let r = position_rows(&a)?;
        for axis in 0..2 {
            let d: f64 = r[axis].iter().zip(&b).map(|(a, b)| a * b).sum();
            let d0: f64 = r0[axis].iter().zip(&b0).map(|(a, b)| a * b).sum();
            moving[axis] += d * d;
            held[axis] += d0 * d0;
        }
    }
    let ratio = [moving[0] / held[0], moving[1] / held[1]];
    ratio.iter().all(|v| v.is_finite()).then_some(ratio)
}

/// A fit of the star's own profile (`epsf` with the frame's table, `true_epsf` with the
/// generating one) with the background held, at sub-pixel phase (px, py), within `r_f_px`.
/// `table_var(dx, dy)` is the variance of the table's value at that offset (0 for an exact
/// profile): the fit takes it for noise of the star's own pixels times its flux squared.
pub fn profile_fit(
    s: &Star,
    phase: (f64, f64),
    r_f_px: f64,
    w: Weighting,
    table_var: &dyn Fn(f64, f64) -> f64,
) -> Option<Prediction> {
    let (mut rows, mut extra) = (Vec::new(), Vec::new());
    for (_, _, dx, dy) in disc(phase.0, phase.1, r_f_px) {
        let (psi, gx, gy) = s.psf.value_grad(dx, dy);
        let (m, v) = s.pixel(dx, dy);
        rows.push((m, v, [-s.flux * gx, -s.flux * gy, psi]));
        extra.push(s.flux * s.flux * table_var(dx, dy));
    }
    let var = sandwich(&rows, &extra, w, Draws::of(s, phase))?;
    Some(Prediction {
        var,
        bias: [0.0; 2],
    })
}

/// Gauss-Newton of `model` on the noise-free pixels from `p`, then the sandwich at its end.
fn converge<const N: usize>(
    model: &impl Model<N>,
    mut p: [f64; N],
    pix: &[(f64, f64, f64, f64)],
    w: Weighting,
    draws: Draws,
) -> Option<([f64; N], [f64; 2])> {
    let mut g = [0.0; N];
    for _ in 0..50 {
        let (mut a, mut r) = ([[0.0; N]; N], [0.0; N]);
        for &(x, y, m, v) in pix {
            let f = model.eval(&p, x, y, &mut g);
            let wt = weight(w, m, v);
            for k in 0..N {
                r[k] += wt * g[k] * (m - f);
                for l in 0..N {
                    a[k][l] += wt * g[k] * g[l];
                }
            }
        }
        let ai = spd_inverse(&a)?;
        let mut step = 0.0f64;
        let mut next = p;
        for k in 0..N {
            let d: f64 = (0..N).map(|l| ai[k][l] * r[l]).sum();
            next[k] += d;
            step = step.max(d.abs() / next[k].abs().max(1e-3));
        }
        if !model.admissible(&next) {
            return None;
        }
        let bounds = model.bounds();
        for k in 0..N {
            next[k] = next[k].clamp(bounds[k].0, bounds[k].1);
        }
        p = next;
        if step < 1e-10 {
            break;
        }
    }
    let rows: Vec<Row<N>> = pix
        .iter()
        .map(|&(x, y, m, v)| {
            model.eval(&p, x, y, &mut g);
            (m, v, g)
        })
        .collect();
    Some((p, sandwich(&rows, &[], w, draws)?))
}

/// A fit of an analytic model (`gauss` with unit weights, `wgauss` and `moffat` with 1/M) at
/// sub-pixel phase (px, py) within `r_f_px`, background free.
pub fn analytic_fit(
    s: &Star,
    phase: (f64, f64),
    r_f_px: f64,
    w: Weighting,
    model: Analytic,
) -> Option<Prediction> {
    let (px, py) = phase;
    let pix: Vec<(f64, f64, f64, f64)> = disc(px, py, r_f_px)
        .map(|(i, j, dx, dy)| {
            let (m, v) = s.pixel(dx, dy);
            (i as f64, j as f64, m, v)
        })
        .collect();
    let amp = s.flux * s.psf.value(0.0, 0.0);
    let draws = Draws::of(s, phase);
    let (centre, var) = match model {
        Analytic::Gaussian { sigma_px } => {
            let m = Gaussian { variance: None };
            let (p, var) = converge(&m, [px, py, amp, sigma_px, s.background], &pix, w, draws)?;
            ([p[0], p[1]], var)
        }
        Analytic::Moffat { sigma_px } => {
            let m = Moffat { variance: None };
            // The production fit's start (beta 2.5 of the frame's FWHM), so that both settle
            // in the same minimum.
            let u0 = 1.0 / 2.5;
            let s0 = sigma_px * moffat_fwhm_su(1.0, 0.0) / moffat_fwhm_su(1.0, u0);
            let start = [px, py, amp, s0, u0, s.background];
            let (p, var) = converge(&m, start, &pix, w, draws)?;
            ([p[0], p[1]], var)
        }
    };
    Some(Prediction {
        var,
        bias: [centre[0] - px, centre[1] - py],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lsq::Pixel;
    use crate::simulate::profile::{Moffat as MoffatProfile, MoffatShape, PixelGaussian};

    /// A Gaussian fit of a Gaussian star has no bias at any phase; of an undersampled Moffat
    /// star it has one that vanishes at the symmetric phases 0 and 1/2 and not between.
    #[test]
    fn the_bias_is_the_model_mismatch_and_vanishes_by_symmetry() {
        let noise = NoiseModel::synthetic(5.0);
        let g = PixelGaussian::new(1.5);
        let star = Star {
            psf: &g,
            flux: 1e5,
            background: 1000.0,
            noise: &noise,
            weight_draws: 0,
        };
        let gm = Analytic::Gaussian { sigma_px: 1.5 };
        let p = analytic_fit(&star, (0.27, -0.11), 5.0, Weighting::Unit, gm).expect("fit");
        assert!(p.bias[0].abs() < 1e-5 && p.bias[1].abs() < 1e-5, "{p:?}");
        let m = MoffatProfile::new(MoffatShape::from_fwhm(1.6, 2.0));
        let star = Star { psf: &m, ..star };
        let gm = Analytic::Gaussian { sigma_px: 0.7 };
        let at = |x| analytic_fit(&star, (x, 0.0), 4.0, Weighting::Unit, gm).expect("fit");
        assert!(at(0.0).bias[0].abs() < 1e-9, "{:?}", at(0.0));
        assert!(at(0.5).bias[0].abs() < 1e-9, "{:?}", at(0.5));
        assert!(at(0.25).bias[0].abs() > 1e-3, "{:?}", at(0.25));
        // The Moffat model is the profile's family: its bias is sampling only, and smaller.
        let mm = Analytic::Moffat { sigma_px: 0.7 };
        let mo = analytic_fit(&star, (0.25, 0.0), 4.0, Weighting::Unit, mm).expect("fit");
        assert!(mo.bias[0].abs() < at(0.25).bias[0].abs(), "{mo:?}");
    }

    /// A table's own error adds to the profile fit's: with a table variance equal to each
    /// pixel's noise over F^2 the variance of a unit-weight fit doubles exactly.
    #[test]
    fn a_table_error_adds_to_the_profile_fit() {
        let noise = NoiseModel::synthetic(10.0);
        let g = PixelGaussian::new(2.0);
        let star = Star {
            psf: &g,
            flux: 1e4,
            background: 0.0,
            noise: &noise,
            weight_draws: 0,
        };
        let exact = profile_fit(&star, (0.1, 0.2), 5.0, Weighting::Unit, &|_, _| 0.0).expect("fit");
        let f2 = star.flux * star.flux;
        let same = |dx, dy| star.pixel(dx, dy).1 / f2;
        let noisy = profile_fit(&star, (0.1, 0.2), 5.0, Weighting::Unit, &same).expect("fit");
        for a in 0..2 {
            assert!(
                (noisy.var[a] / exact.var[a] - 2.0).abs() < 1e-9,
                "{noisy:?} {exact:?}"
            );
        }
    }

    /// A star's own profile fitted with the background held: (x, y, flux).
    struct Fixed<'a>(&'a dyn Epsf);

    impl Model<3> for Fixed<'_> {
        fn eval(&self, p: &[f64; 3], x: f64, y: f64, g: &mut [f64; 3]) -> f64 {
            let (v, gx, gy) = self.0.value_grad(x - p[0], y - p[1]);
            *g = [-p[2] * gx, -p[2] * gy, v];
            p[2] * v
        }
    }

    /// A faint star with no sky, fitted 4000 times with 1/M weights of its own Poisson and read
    /// noise: the linearised error is short, the drawn weights' within 10 % of the fits'
    /// scatter (its own error 1.1 %); with unit weights both agree.
    #[test]
    fn drawn_weights_predict_a_faint_one_over_m_fit() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Poisson, StandardNormal};
        let noise = NoiseModel {
            gain_e_per_adu: 1.0,
            read_noise_e: 3.15,
            sky_adu: Some(0.0),
            quantisation_adu: 0.0,
        };
        let g = PixelGaussian::new(1.8);
        let star = Star {
            psf: &g,
            flux: 3000.0,
            background: 0.0,
            noise: &noise,
            weight_draws: 0,
        };
        let (phase, r) = ((0.2, -0.1), 3.5 * 1.8);
        let no_table = |_: f64, _: f64| 0.0;
        let predict = |w, draws| {
            let s = Star {
                weight_draws: draws,
                ..star
            };
            profile_fit(&s, phase, r, w, &no_table)
                .expect("prediction")
                .var[0]
        };
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let (mut counts, mut unit, n) = (0.0, 0.0, 4000);
        for _ in 0..n {
            let mut pixels: Vec<Pixel> = disc(phase.0, phase.1, r)
                .map(|(i, j, dx, dy)| {
                    let lambda = star.flux * g.value(dx, dy);
                    let z: f64 = StandardNormal.sample(&mut rng);
                    let e = Poisson::new(lambda.max(1e-9))
                        .expect("mean")
                        .sample(&mut rng);
                    let value = e + 3.15 * z;
                    Pixel {
                        x: i as f64,
                        y: j as f64,
                        value,
                        weight: 1.0 / value.max(1.0),
                    }
                })
                .collect();
            let start = [phase.0, phase.1, star.flux];
            let fit = |px: &[Pixel]| {
                let sol = crate::lsq::solve(&Fixed(&g), px, start, &Default::default());
                (sol.expect("fit").params[0] - phase.0).powi(2)
            };
            counts += fit(&pixels) / n as f64;
            pixels.iter_mut().for_each(|p| p.weight = 1.0);
            unit += fit(&pixels) / n as f64;
        }
        let (linear, drawn) = (
            predict(Weighting::Counts, 0),
            predict(Weighting::Counts, 256),
        );
        let ratio = |a: f64, b: f64| (a / b).sqrt();
        eprintln!(
            "1/M: measured/linearised {:.3}, measured/drawn {:.3}; unit: measured/predicted {:.3}",
            ratio(counts, linear),
            ratio(counts, drawn),
            ratio(unit, predict(Weighting::Unit, 0))
        );
        assert!(ratio(counts, linear) > 1.15, "{counts} {linear}");
        assert!(
            (ratio(counts, drawn) - 1.0).abs() < 0.10,
            "{counts} {drawn}"
        );
        assert!((ratio(unit, predict(Weighting::Unit, 0)) - 1.0).abs() < 0.05);
    }
}
