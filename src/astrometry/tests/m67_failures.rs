//! A frame that does not overlap the catalogue fails with one line that says so.

use super::m67::m67;

#[test]
fn m67_frame1_without_overlap_fails_with_one_line() {
    let data = m67();
    let f = data.frame("1");
    let (ra, dec) = f.pointing_deg;
    // 0.45 deg away the catalogue (a 0.72 deg cone) has stars but not these, and 2 deg away it
    // has none.
    for (shift, what) in [(0.45, "no overlap"), (2.0, "no catalogue star")] {
        let err = data
            .solve(&f, &data.info((ra, dec + shift)))
            .unwrap_err()
            .to_string();
        assert!(err.contains(what) && !err.contains('\n'), "{err}");
        eprintln!("M67 frame 1 moved by {shift} deg: {err}");
    }
}
