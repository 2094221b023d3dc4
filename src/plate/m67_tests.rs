//! The real 72-frame M67 centroid set against Gaia DR3 (shared/data/real): every frame must
//! solve from the approximate scale alone (orientation and the mirror parity are found by the
//! pattern match), with the rms figures per order that docs/plate.md records.

use std::path::{Path, PathBuf};

use super::*;
use crate::catalog::{self, projection::project};
use crate::crossmatch::{
    self, Detection, FrameGeometry, Hint, LoadCentersParams, Parity, load_centers,
};

/// shared/data/real, found by walking up from the crate root.
fn real_data() -> PathBuf {
    let mut dir = Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf();
    loop {
        let cand = dir.join("shared/data/real");
        if cand.is_dir() {
            return cand;
        }
        if !dir.pop() {
            panic!("no shared/data/real above {}", env!("CARGO_MANIFEST_DIR"));
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn m67_all_72_frames_solve_with_the_expected_rms_per_order() {
    let real = real_data();
    let dir = real.join("m67_72frame_centroids_vancky");
    let lp: LoadCentersParams = toml::from_str(
        r#"path = "centroids_cleaned.csv"
columns = { frame = "frame", x = "x_pix", y = "y_pix", flux = "flux_gauss" }
frames_path = "frames.csv"
frame_columns = { frame = "frame", ra = "ra_center_deg", dec = "dec_center_deg" }"#,
    )
    .expect("params");
    let loaded = load_centers(&lp, &dir).expect("load_centers");
    assert_eq!(loaded.frames.len(), 72);
    assert_eq!((loaded.width_px, loaded.height_px), (2048.0, 2048.0));
    let cat = catalog::read(
        &real.join("m67_gaia_dr3_djk272/NGC2682_M67-result.csv"),
        &catalog::Params::default(),
    )
    .expect("catalogue");
    // 2015-04-24, the night of the file names; the hour is unknown, and a day moves a
    // 10 mas/yr star by 0.03 mas.
    let epoch = crossmatch::load_centers::parse_epoch("2015-04-24T16:00:00").expect("epoch");
    let sky: Vec<SkyStar> = cat
        .stars
        .iter()
        .map(|s| {
            let (ra, dec) = s.at_epoch(epoch);
            SkyStar {
                ra_deg: ra,
                dec_deg: dec,
                mag: s.g_mag.unwrap_or(25.0),
                source_id: s.source_id,
            }
        })
        .collect();
    let frame = FrameGeometry {
        width_px: loaded.width_px,
        height_px: loaded.height_px,
    };
    let hint = Hint::scale_only(0.58);
    // rms[passes][order - 1][axis]: the default 5 clipping passes, and 2.
    let mut rms: Vec<Vec<[Vec<f64>; 2]>> = vec![vec![[Vec::new(), Vec::new()]; 4]; 2];
    let mut n_matches = Vec::new();
    let mut scales = Vec::new();
    let mut rotations = Vec::new();
    for f in &loaded.frames {
        let dets: Vec<Detection> = f
            .stars
            .iter()
            .map(|s| Detection {
                x: s.x,
                y: s.y,
                flux: s.flux,
            })
            .collect();
        let (ra, dec) = (f.ra_deg.expect("ra"), f.dec_deg.expect("dec"));
        let red = reduce_frame(
            &dets,
            &sky,
            ra,
            dec,
            &frame,
            &hint,
            &crossmatch::Params::default(),
            &Params::default(),
        )
        .unwrap_or_else(|e| panic!("frame {}: {e}", f.name));
        assert_eq!(red.matching.parity, Parity::Mirrored, "frame {}", f.name);
        if f.name == "1" {
            eprintln!("M67 frame 1: {}", red.matching.summary());
            // With the orientation known the hint path (offset vote) finds the same pairs.
            let oriented = Hint {
                scale_arcsec_per_px: 0.58,
                rotation_deg: Some(180.6),
                parity: Some(Parity::Mirrored),
                wcs: None,
            };
            let h = reduce_frame(
                &dets,
                &sky,
                ra,
                dec,
                &frame,
                &oriented,
                &crossmatch::Params::default(),
                &Params::default(),
            )
            .expect("oriented hint");
            assert_eq!(h.matching.found, crossmatch::Found::OffsetVote);
            assert_eq!(h.matching.pairs, red.matching.pairs);
            // A pointing a quarter of the field (5') off in both axes still solves, to the same
            // positions.
            let off = 5.0 / 60.0;
            let moved = reduce_frame(
                &dets,
                &sky,
                ra + off / dec.to_radians().cos(),
                dec - off,
                &frame,
                &hint,
                &crossmatch::Params::default(),
                &Params::default(),
            )
            .expect("offset pointing");
            assert!(moved.matching.pairs.len() as f64 >= 0.98 * red.matching.pairs.len() as f64);
            for (a, b) in moved.stars.iter().zip(&red.stars).take(100) {
                let sep = ((a.ra_deg - b.ra_deg) * dec.to_radians().cos())
                    .hypot(a.dec_deg - b.dec_deg)
                    * 3.6e6;
                assert!(sep < 2.0, "offset pointing moved a star by {sep} mas");
            }
            // No pointing at all: the catalogue's centre (about 1' away) serves.
            let (rc, dc) = catalogue_centre(&sky).expect("centre");
            assert!(
                (rc - 132.82).abs() < 0.05 && (dc - 11.80).abs() < 0.05,
                "{rc} {dc}"
            );
            let nop = reduce_frame(
                &dets,
                &sky,
                rc,
                dc,
                &frame,
                &hint,
                &crossmatch::Params::default(),
                &Params::default(),
            )
            .expect("no pointing");
            assert_eq!(nop.matching.pairs.len(), red.matching.pairs.len());
            // The detector turned by 90 deg and flipped back (x, y) -> (y, x): the program finds
            // the new orientation and the direct parity, and the same sky positions.
            let turned: Vec<Detection> = dets
                .iter()
                .map(|d| Detection {
                    x: d.y,
                    y: d.x,
                    flux: d.flux,
                })
                .collect();
            let t = reduce_frame(
                &turned,
                &sky,
                ra,
                dec,
                &frame,
                &hint,
                &crossmatch::Params::default(),
                &Params::default(),
            )
            .expect("turned detector");
            assert_eq!(t.matching.parity, Parity::Direct);
            assert!(t.matching.pairs.len() as f64 >= 0.98 * red.matching.pairs.len() as f64);
            for (a, b) in t.stars.iter().zip(&red.stars).take(100) {
                let sep = ((a.ra_deg - b.ra_deg) * dec.to_radians().cos())
                    .hypot(a.dec_deg - b.dec_deg)
                    * 3.6e6;
                assert!(sep < 2.0, "turned detector moved a star by {sep} mas");
            }
            // No overlap: 0.45 deg away the catalogue (a 0.72 deg cone) has stars but not these,
            // and 2 deg away it has none; each fails with one line.
            for (shift, what) in [(0.45, "no overlap"), (2.0, "no catalogue star")] {
                let err = reduce_frame(
                    &dets,
                    &sky,
                    ra,
                    dec + shift,
                    &frame,
                    &hint,
                    &crossmatch::Params::default(),
                    &Params::default(),
                )
                .unwrap_err()
                .to_string();
                assert!(err.contains(what) && !err.contains('\n'), "{err}");
                eprintln!("M67 frame 1 moved by {shift} deg: {err}");
            }
            // Check plots and the WCS of one frame (kept when ASTROPLATE_KEEP_PLOTS names a folder).
            let tmp = tempfile::tempdir().expect("tmp");
            let dir = std::env::var_os("ASTROPLATE_KEEP_PLOTS")
                .map_or(tmp.path().to_path_buf(), PathBuf::from);
            let out = plot::check_plots(
                &dir.join("m67_frame1"),
                "M67 frame 1",
                &red.plot_stars(&dets, &sky),
                2048.0,
                2048.0,
            )
            .expect("plots");
            assert!(out.iter().all(|p| p.is_file()));
            let sw = red.wcs().expect("wcs");
            assert!(
                sw.inverse_max_error_px < 0.01,
                "{}",
                sw.inverse_max_error_px
            );
            for p in red.matching.pairs.iter().take(50) {
                let d = &dets[p.det];
                let (ra, dec) = sw.wcs.pixel_to_world(d.x, d.y);
                let want = red.stars[p.det];
                let sep =
                    ((ra - want.ra_deg) * dec.to_radians().cos()).hypot(dec - want.dec_deg) * 3.6e6;
                assert!(sep < 1e-3, "WCS vs plate solution: {sep} mas");
            }
        }
        assert_eq!(red.solution.order, 4);
        n_matches.push(red.matching.pairs.len() as f64);
        scales.push(red.matching.scale_arcsec_per_px);
        rotations.push(red.matching.rotation_deg);
        // Every order on the same pairs, about the same tangent point.
        let (a1, d1) = (
            red.tangent_ra_deg.to_radians(),
            red.tangent_dec_deg.to_radians(),
        );
        let inputs: Vec<PlateInput> = red
            .matching
            .pairs
            .iter()
            .map(|p| {
                let s = &sky[p.ref_index];
                let (xi, eta) = project(s.ra_deg.to_radians(), s.dec_deg.to_radians(), a1, d1)
                    .expect("project");
                PlateInput {
                    x: dets[p.det].x,
                    y: dets[p.det].y,
                    xi_rad: xi,
                    eta_rad: eta,
                    mag: s.mag,
                    weight: None,
                }
            })
            .collect();
        for (k, passes) in [5u32, 2].into_iter().enumerate() {
            for order in 1..=4u8 {
                let p = Params {
                    order,
                    max_passes: passes,
                    ..Params::default()
                };
                let sol = fit(&inputs, frame.width_px, frame.height_px, &p).expect("fit");
                rms[k][order as usize - 1][0].push(sol.rms_xi_mas);
                rms[k][order as usize - 1][1].push(sol.rms_eta_mas);
            }
        }
        // Measured positions of matched stars agree with Gaia to the O-C.
        for (p, r) in red.matching.pairs.iter().zip(&red.solution.residuals) {
            let st = red.stars[p.det];
            let s = &sky[p.ref_index];
            let dra = (st.ra_deg - s.ra_deg) * s.dec_deg.to_radians().cos() * 3.6e6;
            let ddec = (st.dec_deg - s.dec_deg) * 3.6e6;
            assert!(
                (dra - r.dxi_mas).abs() < 1.0 && (ddec - r.deta_mas).abs() < 1.0,
                "{dra} {}",
                r.dxi_mas
            );
        }
    }
    let mut med = [[[0.0; 2]; 4]; 2];
    for (k, passes) in [5, 2].into_iter().enumerate() {
        for o in 0..4 {
            let r = &rms[k][o];
            med[k][o] = [median(r[0].clone()), median(r[1].clone())];
            let lo = r[0]
                .iter()
                .chain(&r[1])
                .copied()
                .fold(f64::INFINITY, f64::min);
            let hi = r[0].iter().chain(&r[1]).copied().fold(0.0, f64::max);
            eprintln!(
                "M67 order {} ({passes} clipping passes): median rms xi {:.1} mas, eta {:.1} mas (frames {lo:.1}-{hi:.1})",
                o + 1,
                med[k][o][0],
                med[k][o][1]
            );
        }
    }
    eprintln!(
        "M67 matches per frame: median {}, min {}, max {}; scale {:.5}-{:.5} \"/px; rotation {:.3} to {:.3} deg",
        median(n_matches.clone()),
        n_matches.iter().copied().fold(f64::INFINITY, f64::min),
        n_matches.iter().copied().fold(0.0, f64::max),
        scales.iter().copied().fold(f64::INFINITY, f64::min),
        scales.iter().copied().fold(0.0, f64::max),
        rotations.iter().copied().fold(f64::INFINITY, f64::min),
        rotations.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let within = |v: [f64; 2], lo: f64, hi: f64| v.iter().all(|x| (lo..=hi).contains(x));
    // Order 4 at the defaults: <= 18 mas (README: median 17, range 12-28).
    assert!(within(med[0][3], 10.0, 18.0), "order 4: {:?}", med[0][3]);
    // Orders 1-2 carry the field's 3rd/4th-order distortion, so their residuals are not
    // Gaussian and each clipping pass trims the field edge: 50-65 mas (README: 55-60) holds
    // with 2 passes, while the 5 default passes give ~47 mas (docs/plate.md).
    for o in 0..2 {
        assert!(
            within(med[1][o], 50.0, 65.0),
            "order {} (2 passes): {:?}",
            o + 1,
            med[1][o]
        );
        assert!(
            within(med[0][o], 40.0, 55.0),
            "order {} (5 passes): {:?}",
            o + 1,
            med[0][o]
        );
    }
    assert!(
        within(med[1][3], 10.0, 18.0),
        "order 4 (2 passes): {:?}",
        med[1][3]
    );
    // Every frame at the same scale and orientation: 0.5797-0.5800 "/px and an x-reflection
    // with 0.57-0.62 deg rotation in the README, i.e. a y-reflection rotated by 180.6 deg here.
    for (&s, &r) in scales.iter().zip(&rotations) {
        assert!((0.5795..=0.5802).contains(&s), "scale {s}");
        let r180 = (r + 360.0).rem_euclid(360.0) - 180.0;
        assert!((0.3..=0.9).contains(&r180), "rotation {r}");
    }
    // README: 196-406 Gaia matches per frame, median 369.
    assert!(median(n_matches) >= 300.0);
}
