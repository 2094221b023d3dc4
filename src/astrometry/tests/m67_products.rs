//! M67 frame 1's products: the check plots are written, and the plate's TAN-SIP WCS gives the
//! plate's positions.

use std::path::PathBuf;

use super::m67::{m67, sep_mas};
use super::*;

#[test]
fn m67_frame1_check_plots_and_wcs_agree_with_the_plate() {
    let data = m67();
    let f = data.frame("1");
    let s = data.solve(&f, &data.info(f.pointing_deg)).expect("solve");
    let p = &s.plates[0];
    // Kept when ASTROPLATE_KEEP_PLOTS names a folder.
    let tmp = tempfile::tempdir().expect("tmp");
    let dir =
        std::env::var_os("ASTROPLATE_KEEP_PLOTS").map_or(tmp.path().to_path_buf(), PathBuf::from);
    let stars: Vec<crate::report::plate_plots::PlotStar> = p
        .fitted
        .iter()
        .zip(&p.solution.residuals)
        .map(|(fs, r)| crate::report::plate_plots::PlotStar {
            x: f.centers[fs.star].x,
            y: f.centers[fs.star].y,
            mag: data.catalogue[fs.catalog_index].g_mag.unwrap_or(f64::NAN),
            dxi_mas: r.dxi_mas,
            deta_mas: r.deta_mas,
            used: r.used,
        })
        .collect();
    let out = crate::report::plate_plots::check_plots(
        &dir.join("m67_frame1"),
        "M67 frame 1",
        &stars,
        2048.0,
        2048.0,
    )
    .expect("plots");
    assert!(out.iter().all(|p| p.is_file()));
    let (ra, dec) = s.matched.tangent_deg();
    let sw = plate::to_wcs(&p.solution, ra, dec).expect("wcs");
    assert!(
        sw.inverse_max_error_px < 0.01,
        "{}",
        sw.inverse_max_error_px
    );
    for fs in p.fitted.iter().take(50) {
        let c = &f.centers[fs.star];
        let sep = sep_mas(sw.wcs.pixel_to_world(c.x, c.y), (fs.ra_deg, fs.dec_deg));
        assert!(sep < 1e-3, "WCS vs plate solution: {sep} mas");
    }
}
