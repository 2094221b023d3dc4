use super::*;
use crate::detect;
use crate::testkit::{Scene, Truth, grid_positions, nearest, rng};
use rand::RngExt;

/// A Poisson-sky frame of `n` x `n` stars `cell` px apart of log-uniform flux in [f0, f1].
fn frame(
    psf: Arc<dyn Epsf>,
    n: usize,
    cell: f64,
    flux: (f64, f64),
    sky: f64,
    read: f64,
    seed: u64,
) -> (Image, Vec<(f64, f64)>) {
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
        .pedestal(sky)
        .poisson_sky(read, seed + 1);
    (img, stars.iter().map(|s| (s.x, s.y)).collect())
}

/// rms per axis of `setting`'s centres about the truth over the advice's stars.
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
    let (mut s, mut n) = (0.0, 0usize);
    for &id in &advice.star_ids {
        let c = &cs[id];
        if c.flags & flags::FIT_FAILED != 0 {
            continue;
        }
        let k = nearest(truth, c.x, c.y, 1.0).expect("a true star");
        s += (c.x - truth[k].0).powi(2) + (c.y - truth[k].1).powi(2);
        n += 2;
    }
    (s / n as f64).sqrt()
}

/// (setting, predicted, measured, predicted loss %, measured loss %) of one setting.
type Compared = (Setting, f64, f64, f64, f64);

/// Reports every setting's predicted and measured error and loss.
fn compare(
    fwhm: f64,
    beta: f64,
    n: usize,
    cell: f64,
    flux: (f64, f64),
    sky: f64,
    seed: u64,
) -> (Advice, Vec<Compared>) {
    let m: Arc<dyn Epsf> = Arc::new(Moffat::new(MoffatShape::from_fwhm(fwhm, beta)));
    let (img, truth) = frame(m, n, cell, flux, sky, 5.0, seed);
    let det = detect::run(&img, None, &detect::Params::default()).expect("detect");
    let noise = FrameNoise {
        gain_e_per_adu: Some(1.0),
        read_noise_e: Some(5.0),
        truth: None,
    };
    let a = super::frame(&img, &det, &noise, &center::Params::default(), None).expect("advice");
    let got: Vec<f64> = a
        .predicted
        .iter()
        .map(|p| measured(&img, &det, &noise, &truth, &a, &p.setting))
        .collect();
    let best = got.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!("FWHM {fwhm} beta {beta}, {} stars:", a.star_ids.len());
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

/// Three well-sampled frames the advice was not tuned on (Moffat beta 2.5, 1.8 and 5; FWHM 3,
/// 6 and 2.5 px; 100-196 stars over two decades of flux, Poisson sky 50-1000 ADU, read noise
/// 5 e-): every gauss, wgauss and epsf prediction is within 12 % of the measured rms error
/// (the measured rms of ~400 axis errors is itself good to 4 %), and the chosen setting's
/// measured error is within 3 % of the best one's. On the first two the predicted losses agree
/// with the measured within 5 percentage points; on the bright beta-5 frame the Gaussian fits'
/// loss is under-predicted by 8 points (docs/advise.md#accuracy), which this test records.
#[test]
fn the_predictions_follow_the_measured_errors_on_well_sampled_frames() {
    for (fwhm, beta, n, cell, flux, sky, seed, losses_within) in [
        (3.0, 2.5, 14, 24.0, (3e3, 3e5), 200.0, 7, 5.0),
        (6.0, 1.8, 10, 40.0, (1e4, 3e5), 1000.0, 9, 5.0),
        (2.5, 5.0, 14, 20.0, (3e4, 3e6), 50.0, 10, 10.0),
    ] {
        let (a, rows) = compare(fwhm, beta, n, cell, flux, sky, seed);
        assert!(a.epsf_unavailable.is_none(), "{:?}", a.epsf_unavailable);
        assert!(a.star_ids.len() >= 90, "{} stars", a.star_ids.len());
        for &(s, predicted, got, loss_p, loss_m) in &rows {
            if s.method == Method::Moffat {
                continue;
            }
            let what = format!("FWHM {fwhm} beta {beta} {s:?}");
            assert!(
                (got / predicted - 1.0).abs() < 0.12,
                "{what}: {predicted} vs {got}"
            );
            assert!(
                (loss_p - loss_m).abs() < losses_within,
                "{what}: loss {loss_p} vs {loss_m}"
            );
        }
        let chosen = rows
            .iter()
            .find(|r| r.0 == a.choice.setting)
            .expect("the choice is a setting");
        assert!(
            chosen.4 < 3.0,
            "FWHM {fwhm} beta {beta}: the choice loses {} %",
            chosen.4
        );
    }
}

/// Four stars cannot carry an ePSF: the advice says why and chooses among the others.
#[test]
fn a_frame_too_poor_for_an_epsf_is_advised_among_the_others() {
    let m: Arc<dyn Epsf> = Arc::new(Moffat::new(MoffatShape::from_fwhm(3.0, 2.5)));
    let (img, _) = frame(m, 2, 30.0, (1e5, 3e5), 100.0, 5.0, 3);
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
    let m: Arc<dyn Epsf> = Arc::new(Moffat::new(MoffatShape::from_fwhm(3.0, 2.5)));
    let (img, _) = frame(m, 8, 24.0, (3e3, 3e5), 200.0, 5.0, 21);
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
