//! Real undersampled data: an ePSF built from the Spitzer IRAC channel-2 GLIMPSE mosaic
//! (FWHM ~1.9 px, so ovs 6), compared with the in-flight IRAC channel-2 PSF shipped beside it.

use super::{Candidate, FrameEpsf, Params, run_frame};
use crate::center::{self, Method, NoiseModel};
use crate::image::read_image;
use crate::psf::Epsf;
use crate::simulate::profile::sigma_p;
use crate::testkit::shared_real;
use crate::{detect, flags};

/// The in-flight PSF (81 x 81 samples at `secpix` arcsec) as an ePSF on pixels of `pix` arcsec:
/// bilinear interpolation of the samples, integrated over each pixel by 8 x 8 midpoints.
struct FlightEpsf {
    n: usize,
    v: Vec<f64>,
    /// Samples per detector pixel.
    scale: f64,
    norm: f64,
}

impl FlightEpsf {
    fn new(n: usize, v: Vec<f64>, secpix: f64, pix: f64) -> Self {
        let mut f = FlightEpsf {
            n,
            v,
            scale: pix / secpix,
            norm: 1.0,
        };
        let r = (n as f64 / 2.0 / f.scale).floor() as i64;
        let mut s = 0.0;
        for j in -r..=r {
            for i in -r..=r {
                s += f.value(i as f64, j as f64);
            }
        }
        f.norm = 1.0 / s;
        f
    }
    fn sample(&self, x: f64, y: f64) -> f64 {
        let c = (self.n / 2) as f64;
        let (u, w) = (c + x * self.scale, c + y * self.scale);
        if u < 0.0 || w < 0.0 || u >= (self.n - 1) as f64 || w >= (self.n - 1) as f64 {
            return 0.0;
        }
        let (i, j) = (u.floor() as usize, w.floor() as usize);
        let (a, b) = (u - i as f64, w - j as f64);
        let at = |i: usize, j: usize| self.v[j * self.n + i];
        (1.0 - a) * (1.0 - b) * at(i, j)
            + a * (1.0 - b) * at(i + 1, j)
            + (1.0 - a) * b * at(i, j + 1)
            + a * b * at(i + 1, j + 1)
    }
}

impl Epsf for FlightEpsf {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        let mut s = 0.0;
        for p in 0..8 {
            for q in 0..8 {
                s += self.sample(
                    dx - 0.5 + (p as f64 + 0.5) / 8.0,
                    dy - 0.5 + (q as f64 + 0.5) / 8.0,
                );
            }
        }
        self.norm * s / 64.0
    }
    fn support_radius(&self) -> f64 {
        self.n as f64 / 2.0 / self.scale
    }
}

fn encircled(psf: &dyn Epsf, r: f64) -> f64 {
    let k = r.ceil() as i64;
    let mut s = 0.0;
    for j in -k..=k {
        for i in -k..=k {
            if ((i * i + j * j) as f64) <= r * r {
                s += psf.value(i as f64, j as f64);
            }
        }
    }
    s
}

/// The IRAC mosaic, its detections, the noise model for its MJy/sr values and the G centres
/// that did not fail as ePSF candidates.
struct Irac {
    dir: std::path::PathBuf,
    img: crate::image::Image,
    det: detect::DetectOutput,
    fwhm: f64,
    sigma: f64,
    noise: NoiseModel,
    cands: Vec<Candidate>,
}

fn irac() -> Irac {
    let dir = shared_real().join("spitzer_irac_glimpse_photutils_datasets");
    let (img, hdr) =
        read_image(&dir.join("spitzer_example_image.fits"), None).expect("IRAC mosaic");
    assert_eq!(hdr.get_i64("CHNLNUM"), Some(2));
    let det = detect::run(
        &img,
        None,
        &detect::Params {
            fwhm_px: 1.9,
            ..Default::default()
        },
    )
    .expect("detect");
    let fwhm = det.fwhm_px;
    let sigma = fwhm / 2.354_820_045_030_949;
    // MJy/sr, not counts: no photon model, so the 1/M weights of the paper are used as they are.
    let noise = NoiseModel {
        gain_e_per_adu: 1.0,
        read_noise_e: det.background.sigma_bg,
        sky_adu: Some(0.0),
        quantisation_adu: 0.0,
    };
    let cp = center::Params {
        methods: vec![Method::Gauss],
        ..Default::default()
    };
    let g = center::run_analytic(&img, &det.detections, sigma, &noise, &cp).expect("gauss");
    let cands: Vec<Candidate> = g
        .iter()
        .zip(&det.detections)
        .filter(|(c, _)| c.flags & flags::FIT_FAILED == 0)
        .map(|(c, d)| Candidate {
            x: c.x,
            y: c.y,
            flags: d.flags,
            background: None,
        })
        .collect();
    Irac {
        dir,
        img,
        det,
        fwhm,
        sigma,
        noise,
        cands,
    }
}

#[test]
fn irac_ch2_epsf_against_the_flight_psf() {
    let r = irac();
    let fwhm = r.fwhm;
    let (fits, field) = run_frame(
        &r.img,
        &r.cands,
        fwhm,
        r.sigma,
        r.det.background.sigma_bg,
        &r.noise,
        &Params::default(),
    )
    .expect("IRAC ePSF");
    let FrameEpsf::Single(b) = &field else {
        panic!("one ePSF")
    };
    let used = b
        .stars
        .iter()
        .filter(|s| s.status == super::StarStatus::Used)
        .count();
    let ok = fits.iter().filter(|f| f.ok()).count();
    eprintln!("{}", b.log_text());

    let (fl, fh) = read_image(&r.dir.join("irac_ch2_flight.fits"), None).expect("flight PSF");
    let secpix = fh.get_f64("SECPIX").expect("SECPIX");
    let mut flight = FlightEpsf::new(fl.width, fl.data.clone(), secpix, 1.2);
    // The built table is normalised over its own square of half-size R_E: compare like with like.
    let re = b.half_size_px() as i64;
    let box_sum: f64 = (-re..=re)
        .flat_map(|j| (-re..=re).map(move |i| (i, j)))
        .map(|(i, j)| flight.value(i as f64, j as f64))
        .sum();
    flight.norm /= box_sum;
    let built: &dyn Epsf = b.grid.as_ref();
    let (sb, sf) = (sigma_p(built, fwhm), sigma_p(&flight, fwhm));
    let ee = |p: &dyn Epsf| [1.0, 2.0, 3.0].map(|r| encircled(p, r));
    let (eb, ef) = (ee(built), ee(&flight));
    let (pb, pf) = (built.value(0.0, 0.0), flight.value(0.0, 0.0));
    eprintln!(
        "IRAC ch2: frame FWHM {fwhm:.3} px, {} candidates, {used} sampling stars, ovs {}, R_E {}, kernel {} ({:?}), {} iterations, converged {}, {ok} fits ok\n\
         sigma_P built {sb:.4} px vs flight ePSF {sf:.4} px ({:+.1} %); peak {pb:.4} vs {pf:.4} ({:+.1} %); \
         encircled r=1,2,3 px built {eb:.3?} flight {ef:.3?}",
        r.cands.len(),
        b.ovs(),
        b.half_size_px(),
        b.kernel_size,
        b.kernel,
        b.log.len(),
        b.converged,
        100.0 * (sb / sf - 1.0),
        100.0 * (pb / pf - 1.0)
    );
    assert_eq!(b.ovs(), 6, "FWHM {fwhm} < 2.5 px gives ovs 6");
    assert!(used >= 30, "{used} sampling stars");
    assert!(ok > r.cands.len() / 2, "{ok} of {} fits", r.cands.len());
    // The mosaic is resampled (Montage), which broadens the PSF a little: the built core is no
    // narrower than the flight ePSF and within 20 % of it.
    assert!(sb > 0.97 * sf && sb < 1.2 * sf, "sigma_P {sb} vs {sf}");
    assert!(
        (eb[2] / ef[2] - 1.0).abs() < 0.1,
        "EE(3 px) {} vs {}",
        eb[2],
        ef[2]
    );
}

#[test]
#[ignore]
fn diag_irac_convergence() {
    let r = irac();
    let p = Params::default();
    let bp = p.build_params(r.fwhm, r.sigma, &r.noise);
    let (stars, _) = super::select_sampling_stars(
        &r.img,
        &r.cands,
        bp.half_size_px,
        bp.fit.fit_radius_px,
        r.det.background.sigma_bg,
        &p,
    );
    let mut b9 = bp.clone();
    b9.max_iter = 9;
    b9.tol_px = 0.0;
    let mut b10 = bp.clone();
    b10.max_iter = 10;
    b10.tol_px = 0.0;
    let r9 = super::build(&r.img, &stars, &b9).unwrap();
    let r10 = super::build(&r.img, &stars, &b10).unwrap();
    let mut v: Vec<(f64, usize)> = r9
        .stars
        .iter()
        .zip(&r10.stars)
        .enumerate()
        .map(|(k, (a, b))| ((a.x - b.x).hypot(a.y - b.y), k))
        .collect();
    v.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(d, k) in v.iter().take(8) {
        let s = &r10.stars[k];
        let f = s.fit.unwrap();
        eprintln!(
            "shift {d:.4} star ({:.2},{:.2}) flux {:.1} chi2r {:.2} npix {} windows {} iters {} status {:?}",
            s.x, s.y, s.flux, f.reduced_chi2, f.n_pixels, f.windows, f.iterations, s.status
        );
    }
}
