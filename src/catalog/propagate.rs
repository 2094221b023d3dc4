//! Proper-motion propagation from the catalogue epoch to the observation epoch (docs/method/catalogue.md).
//!
//! Only proper motion is applied. Parallax, aberration and refraction are common-mode or low order over a
//! < 10' field and are absorbed by the plate model; a parallax term would enter [`propagate_rad`] as an
//! extra displacement of `r` along the Earth's barycentric position, which is why the vector form is kept.

use std::f64::consts::TAU;

/// Milliarcseconds to radians.
pub const MAS_TO_RAD: f64 = std::f64::consts::PI / (180.0 * 3600.0 * 1000.0);

/// Julian epoch of a TT Julian date: J = 2000.0 + (JD_TT - 2451545.0) / 365.25 (docs/method/catalogue.md#observation-epoch).
pub fn julian_epoch(jd_tt: f64) -> f64 {
    2000.0 + (jd_tt - 2_451_545.0) / 365.25
}

/// Rigorous propagation on the unit sphere, radians and radians per year.
///
/// `pmra_rad_yr` includes the cos(dec) factor (Gaia's `pmra`). The position moves along the tangent vector
/// `pmra * p + pmdec * q` and is renormalised, so it stays valid at the poles. Returns (a, d) with a in
/// [0, 2 pi).
pub fn propagate_rad(
    a: f64,
    d: f64,
    pmra_rad_yr: f64,
    pmdec_rad_yr: f64,
    dt_yr: f64,
) -> (f64, f64) {
    let (sa, ca) = a.sin_cos();
    let (sd, cd) = d.sin_cos();
    let r0 = [cd * ca, cd * sa, sd];
    let p = [-sa, ca, 0.0];
    let q = [-sd * ca, -sd * sa, cd];
    let mut r = [0.0; 3];
    for k in 0..3 {
        r[k] = r0[k] + dt_yr * (pmra_rad_yr * p[k] + pmdec_rad_yr * q[k]);
    }
    // atan2 on the unnormalised vector gives the same angles as after normalisation.
    let a1 = r[1].atan2(r[0]).rem_euclid(TAU);
    let a1 = if a1 >= TAU { 0.0 } else { a1 };
    let d1 = r[2].atan2(r[0].hypot(r[1]));
    (a1, d1)
}

/// Rigorous propagation in catalogue units: degrees, mas/yr (pmra with cos dec), years.
pub fn propagate(
    ra_deg: f64,
    dec_deg: f64,
    pmra_mas_yr: f64,
    pmdec_mas_yr: f64,
    dt_yr: f64,
) -> (f64, f64) {
    let (a, d) = propagate_rad(
        ra_deg.to_radians(),
        dec_deg.to_radians(),
        pmra_mas_yr * MAS_TO_RAD,
        pmdec_mas_yr * MAS_TO_RAD,
        dt_yr,
    );
    (a.to_degrees(), d.to_degrees())
}

/// The linear form a' = a + pmra dt / cos d, d' = d + pmdec dt, degrees and mas/yr.
///
/// Kept as the reference the rigorous form must agree with on small fields; not valid near the poles.
pub fn propagate_linear(
    ra_deg: f64,
    dec_deg: f64,
    pmra_mas_yr: f64,
    pmdec_mas_yr: f64,
    dt_yr: f64,
) -> (f64, f64) {
    let mas_to_deg = 1.0 / 3.6e6;
    let ra = ra_deg + pmra_mas_yr * dt_yr * mas_to_deg / dec_deg.to_radians().cos();
    let dec = dec_deg + pmdec_mas_yr * dt_yr * mas_to_deg;
    (ra.rem_euclid(360.0), dec)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Offsets (east, north) in mas of (ra, dec) from (ra0, dec0), in the tangent plane.
    fn offset_mas(ra: f64, dec: f64, ra0: f64, dec0: f64) -> (f64, f64) {
        let (xi, eta) = crate::catalog::projection::project(
            ra.to_radians(),
            dec.to_radians(),
            ra0.to_radians(),
            dec0.to_radians(),
        )
        .expect("close");
        (xi / MAS_TO_RAD, eta / MAS_TO_RAD)
    }

    #[test]
    fn rigorous_agrees_with_linear_below_0p01_mas_for_these_fields() {
        let mut worst = 0.0_f64;
        // The two fields, with a wide margin: |dec| <= 45 deg, |pm| <= 100 mas/yr, |dt| <= 5 yr.
        for &dec in &[-45.0, -10.0, 0.0, 24.333, 43.68, 45.0] {
            for &ra in &[0.0001, 72.77, 92.225, 359.9999] {
                for &(pmra, pmdec) in &[(100.0, 0.0), (0.0, -100.0), (-70.0, 70.0), (3.1, -5.7)] {
                    for &dt in &[-5.0, -4.4, 0.5, 5.0] {
                        let (r1, d1) = propagate(ra, dec, pmra, pmdec, dt);
                        let (r2, d2) = propagate_linear(ra, dec, pmra, pmdec, dt);
                        let (dx, dy) = offset_mas(r1, d1, r2, d2);
                        worst = worst.max(dx.hypot(dy));
                    }
                }
            }
        }
        assert!(worst < 0.01, "rigorous - linear = {worst} mas");
    }

    #[test]
    fn rigorous_moves_along_the_great_circle_by_atan_mu_dt() {
        // Independent check: the displacement is a rotation by atan(mu dt) towards position angle
        // atan2(pmra, pmdec); valid for any epoch gap, including across the pole.
        let cases = [
            (92.225, 24.333, 1500.0, -800.0, 200.0),
            (10.0, 89.9999, 5000.0, 2000.0, 300.0),
            (300.0, -60.0, -3000.0, 1000.0, -1000.0),
        ];
        for (ra, dec, pmra, pmdec, dt) in cases {
            let (r1, d1) = propagate(ra, dec, pmra, pmdec, dt);
            let mu = f64::hypot(pmra, pmdec) * MAS_TO_RAD;
            let expected_sep = (mu * dt).abs().atan();
            let v0 = unit(ra, dec);
            let v1 = unit(r1, d1);
            let sep = norm(cross(v0, v1)).atan2(dot(v0, v1));
            assert!(
                (sep - expected_sep).abs() < 1e-14,
                "sep {sep} vs {expected_sep}"
            );
            // Position angle of the motion (north through east) matches the pm direction.
            let (sa, ca) = ra.to_radians().sin_cos();
            let (sd, cd) = dec.to_radians().sin_cos();
            let east = [-sa, ca, 0.0];
            let north = [-sd * ca, -sd * sa, cd];
            let s = dt.signum();
            let pa = (s * dot(v1, east)).atan2(s * dot(v1, north));
            assert!((pa - pmra.atan2(pmdec)).abs() < 1e-9, "pa {pa}");
        }
        // High proper motion near the pole: the linear form is visibly wrong there, so the rigorous
        // and linear forms must differ (guards against the rigorous form degenerating to the linear one).
        let (r1, d1) = propagate(0.0, 89.99, 5000.0, 0.0, 20.0);
        let (r2, d2) = propagate_linear(0.0, 89.99, 5000.0, 0.0, 20.0);
        let v1 = unit(r1, d1);
        let v2 = unit(r2, d2);
        let diff_mas = norm(cross(v1, v2)).atan2(dot(v1, v2)) / MAS_TO_RAD;
        assert!(
            diff_mas > 1000.0,
            "near-pole difference only {diff_mas} mas"
        );
    }

    #[test]
    fn julian_epochs() {
        assert_eq!(julian_epoch(2_451_545.0), 2000.0);
        // J2016.0 is JD 2457389.0 (TCB in Gaia; the TT/TCB offset is negligible here).
        assert!((julian_epoch(2_457_389.0) - 2016.0).abs() < 1e-12);
        // 2011-02-24 00:00 TT is JD 2455616.5: about -4.35 yr from DR2's J2015.5 (docs/method/catalogue.md#observation-epoch: "about -4.4").
        let dt = julian_epoch(2_455_616.5) - 2015.5;
        assert!((dt + 4.3532).abs() < 1e-3, "{dt}");
    }

    #[test]
    fn zero_motion_or_zero_dt_is_identity_and_ra_stays_in_range() {
        let (r, d) = propagate(359.99999999, -12.5, 0.0, 0.0, 10.0);
        assert!((r - 359.99999999).abs() < 1e-9 && (d + 12.5).abs() < 1e-12);
        let (r, _) = propagate(0.0, 10.0, -1000.0, 0.0, 1.0);
        assert!((0.0..360.0).contains(&r) && r > 359.9);
    }

    fn unit(ra: f64, dec: f64) -> [f64; 3] {
        let (sa, ca) = ra.to_radians().sin_cos();
        let (sd, cd) = dec.to_radians().sin_cos();
        [cd * ca, cd * sa, sd]
    }
    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }
    fn norm(a: [f64; 3]) -> f64 {
        a[0].hypot(a[1]).hypot(a[2])
    }
}
