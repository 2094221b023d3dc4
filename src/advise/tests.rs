use super::*;
use crate::detect;
use crate::testkit::{Scene, Truth, grid_positions, nearest, rng};
use rand::RngExt;

/// The case's frame and the true centres.
fn frame(c: &Case) -> (Image, Vec<(f64, f64)>) {
    let psf: Arc<dyn Epsf> = Arc::new(Moffat::new(MoffatShape::from_fwhm(c.fwhm, c.beta)));
    let (n, cell, flux, seed) = (c.n, c.cell, c.flux, c.seed);
    let mut r = rng(seed);
    let stars: Vec<Truth> = grid_positions(n, n, cell, &mut r)
        .into_iter()
        .map(|(x, y)| Truth {
            x,
            y,
            flux: flux.0 * (flux.1 / flux.0).powf(r.random_range(0.0..1.0)),
        })
        .collect();
    let field = crate::psf::Constant(psf);
    let size = (n as f64 * cell).round() as usize;
    let img = Scene::new(size, size, &stars, &field, 4.0 * cell)
        .pedestal(c.sky)
        .poisson_sky(c.read, seed + 1);
    (img, stars.iter().map(|s| (s.x, s.y)).collect())
}

/// rms per axis of `setting`'s centres about the truth over the advice's stars, weighted as the
/// advice weighs them.
fn measured(
    img: &Image,
    det: &DetectOutput,
    noise: &FrameNoise,
    truth: &[(f64, f64)],
    advice: &Advice,
    setting: &Setting,
) -> f64 {
    let p = setting.apply(&center::Params::default());
    let out = center::run(img, det, noise, &p).expect("center");
    let cs = out.centers.get(setting.method).expect("centres");
    let (mut s, mut n) = (0.0, 0.0);
    for (&id, &w) in advice.star_ids.iter().zip(&advice.star_weights) {
        let c = &cs[id];
        if c.flags & flags::FIT_FAILED != 0 {
            continue;
        }
        // A detection of noise, or of nothing the truth holds, has no error to measure.
        let Some(k) = nearest(truth, c.x, c.y, 1.0) else {
            continue;
        };
        s += w * ((c.x - truth[k].0).powi(2) + (c.y - truth[k].1).powi(2));
        n += 2.0 * w;
    }
    (s / n).sqrt()
}

/// (setting, predicted, measured, predicted loss %, measured loss %) of one setting.
type Compared = (Setting, f64, f64, f64, f64);

/// A simulated frame: Moffat stars on an n x n grid, log-uniform flux, a Poisson sky and read
/// noise (e-, gain 1).
#[derive(Debug, Clone, Copy)]
struct Case {
    fwhm: f64,
    beta: f64,
    n: usize,
    cell: f64,
    flux: (f64, f64),
    sky: f64,
    read: f64,
    seed: u64,
}

/// The case's frame, its true centres, detections and noise, and the advice on it.
struct Advised {
    img: Image,
    truth: Vec<(f64, f64)>,
    det: DetectOutput,
    noise: FrameNoise<'static>,
    advice: Advice,
}

fn advised(c: &Case) -> Advised {
    let (img, truth) = frame(c);
    let det = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let noise = FrameNoise {
        gain_e_per_adu: Some(1.0),
        read_noise_e: Some(c.read),
        truth: None,
    };
    let advice =
        super::frame(&img, &det, &noise, &center::Params::default(), None).expect("advice");
    Advised {
        img,
        truth,
        det,
        noise,
        advice,
    }
}

/// Every setting's predicted and measured error and loss on the case's frame, printed.
fn compare(c: Case) -> (Advice, Vec<Compared>) {
    let Advised {
        img,
        truth,
        det,
        noise,
        advice: a,
    } = advised(&c);
    let got: Vec<f64> = a
        .predicted
        .iter()
        .map(|p| measured(&img, &det, &noise, &truth, &a, &p.setting))
        .collect();
    let best = got.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!("{c:?}, {} stars:", a.star_ids.len());
    let rows = a
        .predicted
        .iter()
        .zip(&got)
        .map(|(p, &g)| {
            let row = (
                p.setting,
                p.std_px,
                g,
                100.0 * (p.std_px / a.choice.std_px - 1.0),
                100.0 * (g / best - 1.0),
            );
            eprintln!(
                "  {:7} {:.1} {:7?} predicted {:.5} measured {:.5} (x{:.3}), loss predicted {:5.1} % measured {:5.1} %",
                p.setting.method.name(),
                p.setting.window_sigma,
                p.setting.weights,
                row.1,
                row.2,
                row.2 / row.1,
                row.3,
                row.4
            );
            row
        })
        .collect();
    (a, rows)
}

/// The chosen setting's measured loss and the worst disagreement of predicted and measured
/// losses, percent.
fn verdict(a: &Advice, rows: &[Compared]) -> (f64, f64) {
    let chosen = rows
        .iter()
        .find(|r| r.0 == a.choice.setting)
        .expect("the choice is a setting");
    let worst = rows.iter().map(|r| (r.3 - r.4).abs()).fold(0.0, f64::max);
    (chosen.4, worst)
}

/// Three well-sampled frames the advice was not tuned on (Moffat beta 2.5, 1.8 and 5; FWHM 3,
/// 6 and 2.5 px; 100-196 stars over two decades of flux, Poisson sky 50-1000 ADU, read noise
/// 5 e-). Every prediction is within 7 % of the measured error. The measured error is weighted
/// as the advice weighs the stars (1/bound^2), so it rests on its ~40 brightest stars and is
/// itself good to about 8 %, but alike for all methods. The chosen setting's measured error is
/// within 3 % of the best one's, and the predicted losses agree with the measured within 5
/// percentage points, except the unit-weight Gaussian's on the bright beta-5 frame, 5.3 points
/// (docs/advise.md#accuracy-measured), which this test allows up to 6.
#[test]
fn the_predictions_follow_the_measured_errors_on_well_sampled_frames() {
    for (c, gauss_within) in [
        (
            Case {
                fwhm: 3.0,
                beta: 2.5,
                n: 14,
                cell: 24.0,
                flux: (3e3, 3e5),
                sky: 200.0,
                read: 5.0,
                seed: 7,
            },
            5.0,
        ),
        (
            Case {
                fwhm: 6.0,
                beta: 1.8,
                n: 10,
                cell: 40.0,
                flux: (1e4, 3e5),
                sky: 1000.0,
                read: 5.0,
                seed: 9,
            },
            5.0,
        ),
        (
            Case {
                fwhm: 2.5,
                beta: 5.0,
                n: 14,
                cell: 20.0,
                flux: (3e4, 3e6),
                sky: 50.0,
                read: 5.0,
                seed: 10,
            },
            6.0,
        ),
    ] {
        let (a, rows) = compare(c);
        assert!(a.epsf_unavailable.is_none(), "{:?}", a.epsf_unavailable);
        assert!(a.star_ids.len() >= 90, "{} stars", a.star_ids.len());
        for &(s, predicted, got, loss_p, loss_m) in &rows {
            let what = format!("{c:?} {s:?}");
            assert!(
                (got / predicted - 1.0).abs() < 0.07,
                "{what}: {predicted} vs {got}"
            );
            let within = if s.method == Method::Gauss {
                gauss_within
            } else {
                5.0
            };
            assert!(
                (loss_p - loss_m).abs() < within,
                "{what}: loss {loss_p} vs {loss_m}"
            );
        }
        let (chosen_loss, _) = verdict(&a, &rows);
        assert!(chosen_loss < 3.0, "{c:?}: the choice loses {chosen_loss} %");
    }
}

/// The acceptance sweep of docs/advise.md: frames drawn at random inside beta 1.5-5, FWHM
/// 1.5-8 px, background noise 1-100 ADU and 50-1000 stars, seeds and values used nowhere else.
/// Prints a line per frame for the docs' table; asserts nothing beyond running, since its
/// figures are the study (`cargo test --release --lib advise_sweep -- --ignored --nocapture`,
/// about 4 minutes).
#[test]
#[ignore]
fn advise_sweep() {
    let mut r = rng(2026);
    let mut lines = Vec::new();
    for k in 0..12u64 {
        let beta = r.random_range(1.5..5.0);
        let fwhm = 1.5 * (8.0f64 / 1.5).powf(r.random_range(0.0..1.0));
        let sigma_b = 100f64.powf(r.random_range(0.0..1.0));
        let stars = (50.0 * 20f64.powf(r.random_range(0.0..1.0))) as usize;
        let n = (stars as f64).sqrt().round() as usize;
        let cell = (8.0 * fwhm).max(16.0).round();
        let read = sigma_b.min(5.0);
        let sky = (sigma_b * sigma_b - read * read).max(0.0);
        // S/N from about 10 to about 1000 over the frame's stars.
        let f0 = 10.0 * sigma_b.max(3.0) * fwhm * 1.5;
        let c = Case {
            fwhm,
            beta,
            n,
            cell,
            flux: (f0, f0 * 300.0),
            sky,
            read,
            seed: 100 + k,
        };
        let (a, rows) = compare(c);
        let (chosen, worst) = verdict(&a, &rows);
        let ratio = rows.iter().map(|r| r.2 / r.1);
        let (lo, hi) = ratio.fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        lines.push(format!(
            "| {beta:.2} | {fwhm:.2} | {sigma_b:.1} | {} | {} {:.1} {} | {chosen:.1} | {worst:.1} | {lo:.2}-{hi:.2} |",
            a.star_ids.len(),
            a.choice.setting.method.name(),
            a.choice.setting.window_sigma,
            a.choice.setting.weights.name(),
        ));
    }
    eprintln!(
        "| beta | FWHM | sigma_B | stars | choice | its measured loss % | worst loss gap pp | measured / predicted |"
    );
    for l in lines {
        eprintln!("{l}");
    }
}

/// Four stars cannot carry an ePSF: the advice says why and chooses among the others.
#[test]
fn a_frame_too_poor_for_an_epsf_is_advised_among_the_others() {
    let (img, _) = frame(&Case {
        fwhm: 3.0,
        beta: 2.5,
        n: 2,
        cell: 30.0,
        flux: (1e5, 3e5),
        sky: 100.0,
        read: 5.0,
        seed: 3,
    });
    let det = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let a = super::frame(
        &img,
        &det,
        &FrameNoise::default(),
        &center::Params::default(),
        None,
    )
    .expect("advice");
    let why = a.epsf_unavailable.as_deref().expect("epsf is unavailable");
    assert!(why.contains("sampling stars"), "{why}");
    assert!(a.best_of(Method::Epsf).is_none());
    assert_ne!(a.choice.setting.method, Method::Epsf);
    assert!(
        a.choice.std_px > 0.0 && a.choice.std_px < 0.05,
        "{:?}",
        a.choice
    );
    assert_eq!(a.star_ids.len(), 4);
}

/// The run's own gauss and epsf fits, handed over, give the advice it makes without them, to
/// the bit.
#[test]
fn the_runs_own_fits_give_the_same_advice() {
    let (img, _) = frame(&Case {
        fwhm: 3.0,
        beta: 2.5,
        n: 8,
        cell: 24.0,
        flux: (3e3, 3e5),
        sky: 200.0,
        read: 5.0,
        seed: 21,
    });
    let det = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let noise = FrameNoise::default();
    let base = center::Params {
        methods: vec![Method::Gauss, Method::Wgauss, Method::Epsf],
        ..Default::default()
    };
    let known = center::run(&img, &det, &noise, &base).expect("center");
    let alone = super::frame(&img, &det, &noise, &base, None).expect("advice");
    let reused = super::frame(&img, &det, &noise, &base, Some(&known)).expect("advice");
    assert!(alone.best_of(Method::Epsf).is_some());
    for (a, b) in alone.predicted.iter().zip(&reused.predicted) {
        assert_eq!(a.std_px.to_bits(), b.std_px.to_bits(), "{:?}", a.setting);
    }
    assert_eq!(alone.measures, reused.measures);
}

/// 1/M weights where counts are few (docs/advise.md#where-it-falls-short): 144 stars of one
/// flux, no sky, read noise 3.15 e-; every setting's unweighted rms about the truth against
/// its prediction. `cargo test --release --lib advise_low_sky -- --ignored --nocapture`.
#[test]
#[ignore]
fn advise_low_sky() {
    for f in [1000.0, 3000.0, 30000.0] {
        let c = Case {
            fwhm: 4.68,
            beta: 3.9,
            n: 12,
            cell: 36.0,
            flux: (f, f * 1.0001),
            sky: 0.0,
            read: 3.15,
            seed: 5,
        };
        let Advised {
            img,
            truth,
            det,
            noise,
            advice: a,
        } = advised(&c);
        // One flux: every star weighs the same.
        let flat = Advice {
            star_weights: vec![1.0; a.star_ids.len()],
            ..a.clone()
        };
        for p in &a.predicted {
            let got = measured(&img, &det, &noise, &truth, &flat, &p.setting);
            eprintln!(
                "F {f} ({} stars) {:7} {:.1} {:7?}: predicted {:.5} measured {:.5} (x{:.3})",
                a.star_ids.len(),
                p.setting.method.name(),
                p.setting.window_sigma,
                p.setting.weights,
                p.std_px,
                got,
                got / p.std_px
            );
        }
    }
}
