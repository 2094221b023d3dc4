//! Gnomonic (tangent-plane) projection about (a0, d0), docs/method/catalogue.md#tangent-projection. Radians throughout.

use std::f64::consts::TAU;

/// Standard coordinates (xi, eta) in radians of the direction (a, d) about the tangent point (a0, d0).
///
/// Returns `None` when the direction is 90 degrees or more from the tangent point (D <= 0), where the
/// projection is undefined or maps the far hemisphere onto the near one.
pub fn project(a: f64, d: f64, a0: f64, d0: f64) -> Option<(f64, f64)> {
    let (sd, cd) = d.sin_cos();
    let (sd0, cd0) = d0.sin_cos();
    let (sda, cda) = (a - a0).sin_cos();
    let den = sd * sd0 + cd * cd0 * cda;
    if den <= 0.0 {
        return None;
    }
    let xi = cd * sda / den;
    let eta = (sd * cd0 - cd * sd0 * cda) / den;
    Some((xi, eta))
}

/// Inverse of [`project`]: (a, d) in radians with a in [0, 2 pi).
///
/// The atan2 form stays accurate near the pole and when the pole lies inside the field.
pub fn deproject(xi: f64, eta: f64, a0: f64, d0: f64) -> (f64, f64) {
    let (sd0, cd0) = d0.sin_cos();
    let t = cd0 - eta * sd0;
    let a = (a0 + xi.atan2(t)).rem_euclid(TAU);
    // rem_euclid can return TAU itself for tiny negative inputs.
    let a = if a >= TAU { 0.0 } else { a };
    let d = (sd0 + eta * cd0).atan2(xi.hypot(t));
    (a, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Angular separation by the haversine-free vector form, accurate at all scales.
    fn separation(a1: f64, d1: f64, a2: f64, d2: f64) -> f64 {
        let v1 = [d1.cos() * a1.cos(), d1.cos() * a1.sin(), d1.sin()];
        let v2 = [d2.cos() * a2.cos(), d2.cos() * a2.sin(), d2.sin()];
        let cross = [
            v1[1] * v2[2] - v1[2] * v2[1],
            v1[2] * v2[0] - v1[0] * v2[2],
            v1[0] * v2[1] - v1[1] * v2[0],
        ];
        let dot = v1[0] * v2[0] + v1[1] * v2[1] + v1[2] * v2[2];
        (cross[0].hypot(cross[1]).hypot(cross[2])).atan2(dot)
    }

    fn round_trip_worst(a0: f64, d0: f64, half_field: f64) -> f64 {
        let mut worst = 0.0_f64;
        let n = 21;
        for i in 0..n {
            for j in 0..n {
                let xi = half_field * (2.0 * i as f64 / (n - 1) as f64 - 1.0);
                let eta = half_field * (2.0 * j as f64 / (n - 1) as f64 - 1.0);
                let (a, d) = deproject(xi, eta, a0, d0);
                assert!((0.0..TAU).contains(&a), "a = {a} outside [0, 2pi)");
                let (xi2, eta2) = project(a, d, a0, d0).expect("near tangent point");
                worst = worst.max((xi2 - xi).abs()).max((eta2 - eta).abs());
                // And sky -> plane -> sky, measured as a true angle.
                let (a3, d3) = deproject(xi2, eta2, a0, d0);
                worst = worst.max(separation(a, d, a3, d3));
            }
        }
        worst
    }

    #[test]
    fn round_trip_below_1e_12_rad() {
        let deg = std::f64::consts::PI / 180.0;
        // M35, NGC 1664, RA near 0 (wrap), the equator, a near-pole field and a field containing the pole.
        let cases = [
            (92.225 * deg, 24.333 * deg, 0.25 * deg),
            (72.77 * deg, 43.68 * deg, 0.25 * deg),
            (0.01 * deg, -30.0 * deg, 1.0 * deg),
            (180.0 * deg, 0.0, 2.0 * deg),
            (10.0 * deg, 89.99 * deg, 0.2 * deg),
            (250.0 * deg, -89.95 * deg, 0.2 * deg),
        ];
        for (a0, d0, h) in cases {
            let w = round_trip_worst(a0, d0, h);
            assert!(w < 1e-12, "round trip {w:e} rad at ({a0}, {d0})");
        }
    }

    #[test]
    fn tangent_point_and_axes() {
        let deg = std::f64::consts::PI / 180.0;
        let (a0, d0) = (92.225 * deg, 24.333 * deg);
        let (xi, eta) = project(a0, d0, a0, d0).unwrap();
        assert!(xi.abs() < 1e-16 && eta.abs() < 1e-16);
        // A star due north by 0.1 deg: xi = 0, eta = tan(0.1 deg).
        let (xi, eta) = project(a0, d0 + 0.1 * deg, a0, d0).unwrap();
        assert!(xi.abs() < 1e-16);
        assert!((eta - (0.1 * deg).tan()).abs() < 1e-15);
        // East (increasing RA) is +xi.
        let (xi, _) = project(a0 + 0.1 * deg, d0, a0, d0).unwrap();
        assert!(xi > 0.0);
        // The pole seen from d0 = 89.9 deg lies at eta = tan(0.1 deg) and deprojects to d = 90 deg.
        let (a0, d0) = (33.0 * deg, 89.9 * deg);
        let (xi, eta) = project(1.234, 90.0 * deg, a0, d0).unwrap();
        assert!(xi.abs() < 1e-15 && (eta - (0.1 * deg).tan()).abs() < 1e-14);
        let (_, d) = deproject(0.0, (0.1 * deg).tan(), a0, d0);
        assert!((d - 90.0 * deg).abs() < 1e-14);
        // Far hemisphere is rejected.
        assert!(project(a0 + std::f64::consts::PI, -d0, a0, d0).is_none());
    }
}
