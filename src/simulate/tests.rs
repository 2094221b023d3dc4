//! End-to-end tests of `run`: determinism over thread counts, headers read back, truth
//! consistent with the pixels, catalogue readable by the catalog module.

use std::path::Path;

use super::*;
use crate::image::read_image;

fn small_night() -> Params {
    toml::from_str(
        "preset = \"ynao-1m-m35\"\nframes = 3\nwidth = 200\nheight = 180\nn_stars = 25\n\
         seed = 42\nfwhm_px = [3.0, 4.0]\ncosmic_rays = 3\nhot_pixels = 4\npsf_variation = 0.1",
    )
    .unwrap()
}

fn small_paper() -> Params {
    toml::from_str(
        "preset = \"paper-set-4\"\nwidth = 160\nheight = 160\ngrid = [3, 3]\n\
         sigma_b = [10.0]\nlevels = [0, 3]\nframes_per_level = 2\nseed = 5",
    )
    .unwrap()
}

fn run_on(threads: usize, params: &Params, dir: &Path) -> Summary {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| run(params, dir))
        .unwrap()
}

#[test]
fn same_seed_gives_identical_files_on_1_and_2_threads() {
    for params in [small_night(), small_paper()] {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let sa = run_on(1, &params, a.path());
        let sb = run_on(2, &params, b.path());
        assert_eq!(sa.frames.len(), sb.frames.len());
        assert!(sa.frames.len() >= 3);
        let mut files: Vec<_> = sa.frames.clone();
        files.push(sa.truth.clone());
        files.extend(sa.catalog.clone());
        for f in files {
            let name = f.file_name().unwrap();
            let x = std::fs::read(&f).unwrap();
            let y = std::fs::read(b.path().join(name)).unwrap();
            assert!(x == y, "{} differs between 1 and 2 threads", f.display());
        }
        // A different seed changes the pixels.
        let mut other = params.clone();
        other.seed = Some(params.seed.unwrap() + 1);
        let c = tempfile::tempdir().unwrap();
        let sc = run_on(1, &other, c.path());
        assert_ne!(
            std::fs::read(&sa.frames[0]).unwrap(),
            std::fs::read(&sc.frames[0]).unwrap()
        );
    }
}

#[test]
fn night_frames_carry_the_header_values_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let params = small_night();
    let s = run(&params, dir.path()).unwrap();
    let Resolved::Night(cfg) = params.resolve().unwrap() else {
        panic!()
    };
    let night = night::Night::new(&cfg).unwrap();
    assert_eq!(s.frames.len(), 3);
    for (k, path) in s.frames.iter().enumerate() {
        let (img, hdr) = read_image(path, None).unwrap();
        assert_eq!((img.width, img.height), (200, 180));
        assert_eq!(hdr.bitpix(), -32);
        let (start, _) = night.times(k);
        assert_eq!(
            hdr.get_str("DATE-OBS"),
            Some(night::time::format_utc(start).as_str())
        );
        assert_eq!(hdr.get_f64("EXPTIME"), Some(24.0));
        assert_eq!(hdr.get_f64("GAIN"), Some(1.6));
        assert_eq!(hdr.get_f64("RDNOISE"), Some(6.0));
        assert_eq!(hdr.get_f64("SATURATE"), Some(63000.0));
        assert_eq!(hdr.get_str("OBJECT"), Some("M35"));
        assert_eq!(hdr.get_str("TELESCOP"), Some("YNAO 1-m"));
        assert_eq!(hdr.get_i64("SIMSEED"), Some(42));
        // The rough pointing is within a few pointing errors of the field centre.
        let (ra, dec) = (hdr.get_f64("RA").unwrap(), hdr.get_f64("DEC").unwrap());
        assert!(((ra - 92.225) * 24.333f64.to_radians().cos()).abs() * 3600.0 < 100.0);
        assert!((dec - 24.333).abs() * 3600.0 < 100.0);
        // The profile rebuilt from the header is the generating one.
        let spec = ProfileSpec::from_header("SIMPSF", |key| hdr.get_str(key).map(str::to_string))
            .unwrap()
            .unwrap();
        assert_eq!(spec, night.profile(k));
        // Float32 storage of the integer-valued pixels is exact.
        let f = night.frame(k).unwrap();
        assert!(img.data.iter().zip(&f.image.data).all(|(a, b)| a == b));
    }
    // The catalogue reads back with the catalog module's default filters.
    let cat = crate::catalog::read(s.catalog.as_ref().unwrap(), &Default::default()).unwrap();
    assert_eq!(cat.stars.len(), night.sky.len());
    assert_eq!(cat.ref_epoch_jyear, Some(2015.5));
}

#[test]
fn paper_frames_carry_profile_flux_and_noise_keywords() {
    let dir = tempfile::tempdir().unwrap();
    let s = run(&small_paper(), dir.path()).unwrap();
    // Levels 0 and 3 x 2 repeats + one sampling frame; 9 stars each (the sampling frame 60).
    assert_eq!(s.frames.len(), 5);
    assert_eq!(s.truth_rows, 4 * 9 + 60);
    let (_, hdr) = read_image(&s.frames[0], None).unwrap();
    let spec = ProfileSpec::from_header("SIMPSF", |key| hdr.get_str(key).map(str::to_string))
        .unwrap()
        .unwrap();
    assert_eq!(spec, paper_run::set4_spec());
    let pmax = paper_run::spec_psi_max(&spec, 160, 160).unwrap();
    let flux = hdr.get_f64("SIMFLUX").unwrap();
    assert!((flux * pmax - 60000.0).abs() < 1e-6);
    assert_eq!(hdr.get_f64("SIGMAB"), Some(10.0));
    assert_eq!(hdr.get_f64("PEDESTAL"), Some(1000.0));
    let truth = std::fs::read_to_string(&s.truth).unwrap();
    assert!(truth.starts_with("frame,source_id,x,y,flux,g,"));
    assert_eq!(truth.lines().count(), 1 + s.truth_rows);
}

#[test]
fn night_truth_matches_the_pixels() {
    // One frame without cosmic rays and hot pixels: the brightest unsaturated truth star's
    // background-subtracted pixel sum equals its flux (to the noise and the truncated wings),
    // and its centroid is within 0.05 px of the truth.
    let p: Params = toml::from_str(
        "preset = \"ynao-1m-m35\"\nframes = 1\nwidth = 256\nheight = 256\nn_stars = 30\n\
         seed = 3\nfwhm_px = [4.0]\ncosmic_rays = 0\nhot_pixels = 0\nimage_motion_mas = 0.0",
    )
    .unwrap();
    let Resolved::Night(cfg) = p.resolve().unwrap() else {
        panic!()
    };
    let night = night::Night::new(&cfg).unwrap();
    let f = night.frame(0).unwrap();
    let img = &f.image;
    let peak_limit = 0.5 * cfg.saturation_adu;
    let star = f
        .truth
        .iter()
        .filter(|t| t.x > 30.0 && t.y > 30.0 && t.x < 226.0 && t.y < 226.0)
        .filter(|t| t.flux * 0.02 < peak_limit)
        .max_by(|a, b| a.flux.total_cmp(&b.flux))
        .unwrap();
    let (xc, yc) = (star.x - 1.0, star.y - 1.0);
    let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
    let r = 20i64;
    for j in (yc.round() as i64 - r)..=(yc.round() as i64 + r) {
        for i in (xc.round() as i64 - r)..=(xc.round() as i64 + r) {
            let v = img.get(i as usize, j as usize) - cfg.sky_adu;
            s += v;
            sx += v * i as f64;
            sy += v * j as f64;
        }
    }
    let npix = ((2 * r + 1) * (2 * r + 1)) as f64;
    let sky_std = (cfg.sky_adu / cfg.gain + (cfg.read_noise_e / cfg.gain).powi(2)).sqrt();
    let tol = 4.0 * (npix * sky_std * sky_std + star.flux / cfg.gain).sqrt() + 0.01 * star.flux;
    assert!((s - star.flux).abs() < tol, "sum {s} flux {}", star.flux);
    assert!((sx / s - xc).abs() < 0.05 && (sy / s - yc).abs() < 0.05);
    // The sky level and noise of the frame: median and MAD of all pixels near the model.
    let mut v = img.data.clone();
    v.sort_by(f64::total_cmp);
    let med = v[v.len() / 2];
    assert!((med - cfg.sky_adu).abs() < 1.0, "median {med}");
}

#[test]
fn night_from_a_gaia_csv_file() {
    // A catalogue written by one night drives another: the frames show its stars.
    let dir = tempfile::tempdir().unwrap();
    let first = run(&small_night(), dir.path()).unwrap();
    let cat_path = first.catalog.unwrap();
    let ids: std::collections::BTreeSet<i64> = crate::catalog::read(&cat_path, &Default::default())
        .unwrap()
        .stars
        .iter()
        .map(|s| s.source_id)
        .collect();
    let mut p = small_night();
    p.catalog = Some(cat_path.clone());
    p.n_stars = None;
    let out = tempfile::tempdir().unwrap();
    let s = run(&p, out.path()).unwrap();
    let truth = std::fs::read_to_string(&s.truth).unwrap();
    let rows: Vec<&str> = truth.lines().skip(1).collect();
    assert!(rows.len() > 30, "{} rows", rows.len());
    for r in rows {
        let id: i64 = r.split(',').nth(1).unwrap().parse().unwrap();
        assert!(ids.contains(&id), "{id} not in the input catalogue");
    }
}

/// The header WCS a night frame carries (docs/simulate.md#files) is the observatory's
/// approximation: without a pointing error it puts every star of a 2.4-m frame (rotated,
/// mirrored) within the field distortion it leaves out (1 px = 0.29" at the corners; 0.22"
/// measured) and the image motion of its true position; with the error, off by about that.
#[test]
fn night_frames_carry_the_approximate_wcs_an_observatory_writes() {
    for (error, max_arcsec) in [(0.0, 0.30), (20.0, 150.0)] {
        let p: Params = toml::from_str(&format!(
            "preset = \"ynao-2.4m-ngc1664\"\nframes = 1\nwidth = 600\nheight = 500\nn_stars = 40\n\
             seed = 4\npointing_error_arcsec = {error}\nrotation_deg = 20.0"
        ))
        .unwrap();
        let Resolved::Night(cfg) = p.resolve().unwrap() else {
            panic!()
        };
        let f = night::Night::new(&cfg).unwrap().frame(0).unwrap();
        let wcs = crate::image::Wcs::from_header(&crate::image::Header::from_cards(f.cards))
            .unwrap()
            .expect("a WCS");
        let mut worst: f64 = 0.0;
        for t in &f.truth {
            let (ra, dec) = wcs.pixel_to_world(t.x - 1.0, t.y - 1.0);
            let (tra, tdec) = t.ra_dec_deg.expect("a night star has a sky position");
            let d = (((ra - tra) * tdec.to_radians().cos()).hypot(dec - tdec)) * 3600.0;
            worst = worst.max(d);
        }
        assert!(worst < max_arcsec, "error {error}: worst {worst}\"");
        if error > 0.0 {
            assert!(
                worst > 1.0,
                "the pointing error is in the WCS: worst {worst}\""
            );
        }
    }
    let p: Params = toml::from_str(
        "preset = \"ynao-1m-m35\"\nframes = 1\nwidth = 64\nheight = 64\nheader_wcs = false",
    )
    .unwrap();
    let Resolved::Night(cfg) = p.resolve().unwrap() else {
        panic!()
    };
    let f = night::Night::new(&cfg).unwrap().frame(0).unwrap();
    assert!(f.cards.iter().all(|c| c.key != "CTYPE1"));
}
