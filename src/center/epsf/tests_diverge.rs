//! A build that wanders off keeps its best table (docs/method/epsf.md#builder): the 1-m night
//! frame on which the ePSF of R_f = 3.5 sigma, from 36 sampling stars, went from a median
//! reduced chi2 of 4.4 at iteration 1 to 24-35 and left its bright stars 0.27 px off.

use crate::center::{self, FrameNoise, Method, SimulatedTruth};
use crate::detect;
use crate::image::Header;
use crate::simulate::night::Night;
use crate::simulate::params::night_preset;

#[test]
fn a_diverging_build_keeps_its_best_iteration() {
    // benches/centering_z.rs's `1m` case, frame 4.
    let mut cfg = night_preset("ynao-1m-m35").expect("preset");
    cfg.seed = 11;
    cfg.width = 1024;
    cfg.height = 1024;
    cfg.cluster.n_stars /= 4;
    let night = Night::new(&cfg).expect("night");
    let fr = night.frame(4).expect("frame");
    let truth = SimulatedTruth::from_header(&Header::from_cards(fr.cards.clone())).expect("truth");
    let det = detect::run(
        &fr.image,
        Some(cfg.saturation_adu),
        &detect::Params::default(),
    )
    .expect("detect");
    let mut params = center::Params {
        methods: vec![Method::Gauss, Method::Epsf],
        ..Default::default()
    };
    params.epsf.fit_radius_sigma = Some(3.5);
    let frame = FrameNoise {
        gain_e_per_adu: Some(cfg.gain),
        read_noise_e: Some(cfg.read_noise_e),
        truth: Some(&truth),
    };
    let out = center::run(&fr.image, &det, &frame, &params).expect("center");
    // The bright stars' offsets from the truth, each axis's mean removed (an ePSF's centre is a
    // convention): 0.272 px per axis from the wandered table, 0.062 px from the kept one. The
    // kept one is no good ePSF either (36 stars for a 129 x 129 table): see docs/epsf.md.
    let epsf = out.centers.get(Method::Epsf).expect("epsf centres");
    let mut d = Vec::new();
    for (c, dt) in epsf.iter().zip(&det.detections) {
        if c.x.is_nan() || dt.snr < 300.0 || c.flags & crate::flags::UNUSABLE != 0 {
            continue;
        }
        let near = fr
            .truth
            .iter()
            .map(|t| (c.x - (t.x - 1.0), c.y - (t.y - 1.0)))
            .min_by(|a, b| a.0.hypot(a.1).total_cmp(&b.0.hypot(b.1)));
        if let Some(o) = near.filter(|(dx, dy)| dx.hypot(*dy) < 1.0) {
            d.push(o);
        }
    }
    assert!(d.len() >= 10, "{} bright stars", d.len());
    let n = d.len() as f64;
    let (mx, my) = d
        .iter()
        .fold((0.0, 0.0), |a, o| (a.0 + o.0 / n, a.1 + o.1 / n));
    let rms = (d
        .iter()
        .map(|o| (o.0 - mx).powi(2) + (o.1 - my).powi(2))
        .sum::<f64>()
        / (2.0 * n))
        .sqrt();
    eprintln!("{} bright stars: rms {rms:.4} px per axis", d.len());
    let warnings = &out.reports[1].warnings;
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("that iteration's table kept")),
        "{warnings:?}"
    );
    let built = out.epsf.as_ref().expect("epsf");
    let log = &built.tables()[0].log;
    let best = log
        .iter()
        .map(|l| l.median_reduced_chi2)
        .fold(f64::INFINITY, f64::min);
    let last = log.last().expect("log").median_reduced_chi2;
    assert!(last > 1.5 * best, "best {best}, last {last}");
    assert!(
        rms < 0.1,
        "rms {rms:.4} px per axis over {} bright stars",
        d.len()
    );
}
