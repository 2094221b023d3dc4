//! M67 frame 1 solves to the same stars and positions whatever start it is given: a known
//! orientation, a pointing a quarter of the field off, no pointing at all (the catalogue's
//! centre), or the detector turned and flipped.

use super::m67::{m67, sep_mas};
use super::*;

#[test]
fn m67_frame1_a_known_orientation_finds_the_same_pairs_by_the_offset_vote() {
    let data = m67();
    let f = data.frame("1");
    let free = data.solve(&f, &data.info(f.pointing_deg)).expect("solve");
    eprintln!("M67 frame 1: {}", free.matched.matching.summary());
    let oriented = FrameInfo {
        orientation: Some((180.6, Parity::Mirrored)),
        ..data.info(f.pointing_deg)
    };
    let h = data.solve(&f, &oriented).expect("oriented hint");
    assert_eq!(h.matched.matching.found, Found::OffsetVote);
    assert_eq!(h.matched.matching.pairs, free.matched.matching.pairs);
}

#[test]
fn m67_frame1_a_pointing_5_arcmin_off_or_none_gives_the_same_positions() {
    let data = m67();
    let f = data.frame("1");
    let (ra, dec) = f.pointing_deg;
    let base = data.solve(&f, &data.info(f.pointing_deg)).expect("solve");
    let n = base.matched.pairs.len() as f64;
    // A quarter of the field (5') off in both axes.
    let off = 5.0 / 60.0;
    let moved = data
        .solve(
            &f,
            &data.info((ra + off / dec.to_radians().cos(), dec - off)),
        )
        .expect("offset pointing");
    assert!(moved.matched.pairs.len() as f64 >= 0.98 * n);
    assert_same_positions(&moved, &base, "offset pointing");
    // No pointing at all: the catalogue's centre (about 1' away) serves.
    let (rc, dc) = crate::catalog::centre_deg(&data.catalogue).expect("centre");
    assert!(
        (rc - 132.82).abs() < 0.05 && (dc - 11.80).abs() < 0.05,
        "{rc} {dc}"
    );
    let nop = data.solve(&f, &data.info((rc, dc))).expect("no pointing");
    assert_eq!(nop.matched.pairs.len(), base.matched.pairs.len());
}

#[test]
fn m67_frame1_a_turned_and_flipped_detector_gives_the_same_positions() {
    let data = m67();
    let f = data.frame("1");
    let base = data.solve(&f, &data.info(f.pointing_deg)).expect("solve");
    // (x, y) -> (y, x): turned by 90 deg and flipped back; the program finds the new
    // orientation and the direct parity.
    let mut turned = data.frame("1");
    for d in &mut turned.detected {
        (d.x, d.y) = (d.y, d.x);
    }
    for c in &mut turned.centers {
        (c.x, c.y) = (c.y, c.x);
    }
    let t = data
        .solve(&turned, &data.info(f.pointing_deg))
        .expect("turned detector");
    assert_eq!(t.matched.matching.parity, Parity::Direct);
    assert!(t.matched.pairs.len() as f64 >= 0.98 * base.matched.pairs.len() as f64);
    assert_same_positions(&t, &base, "turned detector");
}

/// The first 100 stars of `got`'s first plate lie within 2 mas of `base`'s.
fn assert_same_positions(got: &FrameSolution<'_>, base: &FrameSolution<'_>, what: &str) {
    for (a, b) in got.plates[0]
        .sky_deg
        .iter()
        .zip(&base.plates[0].sky_deg)
        .take(100)
    {
        let sep = sep_mas(*a, *b);
        assert!(sep < 2.0, "{what} moved a star by {sep} mas");
    }
}
