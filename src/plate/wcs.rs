//! The plate solution as a FITS TAN-SIP WCS (Shupe et al. 2005): the polynomial re-expanded
//! about the pixel where it gives the tangent point, its linear part as CD, its higher orders
//! as the SIP A/B polynomial of the same order, and a fitted inverse AP/BP of one order more.

use super::{Error, PlateSolution, exponents};
use crate::image::{Projection, Sip, Wcs};
use crate::lsq::linalg::{Matrix, lstsq_svd};

const R2D: f64 = 180.0 / std::f64::consts::PI;

/// A WCS and how well its AP/BP inverse does.
#[derive(Debug, Clone, PartialEq)]
pub struct SipWcs {
    pub wcs: Wcs,
    /// Largest |pixel - AP/BP(forward(pixel))| over a 41 x 41 grid on the frame, pixels.
    pub inverse_max_error_px: f64,
}

/// Coefficients c[p][q] of u^p v^q, (order + 1) x (order + 1).
type Poly = Vec<Vec<f64>>;

fn eval(c: &Poly, u: f64, v: f64) -> f64 {
    let n = c.len();
    let mut s = 0.0;
    let mut up = 1.0;
    for p in 0..n {
        let mut vq = 1.0;
        for q in 0..n - p {
            s += c[p][q] * up * vq;
            vq *= v;
        }
        up *= u;
    }
    s
}

fn binom(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// Coefficients of P(u + u0, v + v0).
fn shift(c: &Poly, u0: f64, v0: f64) -> Poly {
    let n = c.len();
    let mut out = vec![vec![0.0; n]; n];
    for p in 0..n {
        for q in 0..n - p {
            if c[p][q] == 0.0 {
                continue;
            }
            for i in 0..=p {
                for j in 0..=q {
                    out[i][j] += c[p][q]
                        * binom(p, i)
                        * binom(q, j)
                        * u0.powi((p - i) as i32)
                        * v0.powi((q - j) as i32);
                }
            }
        }
    }
    out
}

/// The WCS of `sol` with tangent point (ra, dec) in degrees. The magnitude term, which no WCS
/// can hold, is taken at the reference magnitude (where it vanishes).
pub fn to_wcs(
    sol: &PlateSolution,
    tangent_ra_deg: f64,
    tangent_dec_deg: f64,
) -> Result<SipWcs, Error> {
    let n = sol.order as usize + 1;
    let l = sol.norm.half_size_px;
    // xi, eta in degrees as polynomials of pixel offsets (u, v) from the normalisation centre.
    let mut pxi: Poly = vec![vec![0.0; n]; n];
    let mut peta: Poly = vec![vec![0.0; n]; n];
    for (k, &(p, q)) in exponents(sol.order).iter().enumerate() {
        let f = R2D / l.powi((p + q) as i32);
        pxi[p as usize][q as usize] = sol.xi_coeffs_rad[k] * f;
        peta[p as usize][q as usize] = sol.eta_coeffs_rad[k] * f;
    }
    // The pixel (u0, v0) that maps to (0, 0), by Newton from the linear solution.
    let (mut u0, mut v0) = (0.0, 0.0);
    for _ in 0..50 {
        let (fx, fy) = (eval(&pxi, u0, v0), eval(&peta, u0, v0));
        let h = 1.0;
        let j = [
            [
                (eval(&pxi, u0 + h, v0) - eval(&pxi, u0 - h, v0)) / (2.0 * h),
                (eval(&pxi, u0, v0 + h) - eval(&pxi, u0, v0 - h)) / (2.0 * h),
            ],
            [
                (eval(&peta, u0 + h, v0) - eval(&peta, u0 - h, v0)) / (2.0 * h),
                (eval(&peta, u0, v0 + h) - eval(&peta, u0, v0 - h)) / (2.0 * h),
            ],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !(det.is_finite() && det != 0.0) {
            return Err(Error::Singular);
        }
        let du = (j[1][1] * fx - j[0][1] * fy) / det;
        let dv = (-j[1][0] * fx + j[0][0] * fy) / det;
        u0 -= du;
        v0 -= dv;
        if du.abs() < 1e-12 && dv.abs() < 1e-12 {
            break;
        }
    }
    let sxi = shift(&pxi, u0, v0);
    let seta = shift(&peta, u0, v0);
    let cd = [[sxi[1][0], sxi[0][1]], [seta[1][0], seta[0][1]]];
    let det = cd[0][0] * cd[1][1] - cd[0][1] * cd[1][0];
    if !(det.is_finite() && det != 0.0) {
        return Err(Error::Singular);
    }
    let inv = [
        [cd[1][1] / det, -cd[0][1] / det],
        [-cd[1][0] / det, cd[0][0] / det],
    ];
    let crpix = [sol.norm.x0_px + u0 + 1.0, sol.norm.y0_px + v0 + 1.0];
    let mut wcs = Wcs::tan([tangent_ra_deg, tangent_dec_deg], crpix, cd);
    wcs.projection = Projection::Tan;
    if sol.order < 2 {
        return Ok(SipWcs {
            wcs,
            inverse_max_error_px: 0.0,
        });
    }
    // SIP: CD (u + f, v + g) = linear + higher, so (f, g) = CD^-1 higher.
    let mut a: Poly = vec![vec![0.0; n]; n];
    let mut b: Poly = vec![vec![0.0; n]; n];
    for p in 0..n {
        for q in 0..n - p {
            if p + q >= 2 {
                a[p][q] = inv[0][0] * sxi[p][q] + inv[0][1] * seta[p][q];
                b[p][q] = inv[1][0] * sxi[p][q] + inv[1][1] * seta[p][q];
            }
        }
    }
    let forward = |u: f64, v: f64| (u + eval(&a, u, v), v + eval(&b, u, v));
    // Inverse: u = U + AP(U, V), v = V + BP(U, V), least squares on a grid over the frame,
    // in units of L so the powers stay O(1).
    let ap_order = n; // one more than the forward order
    let nt = (ap_order + 1) * (ap_order + 2) / 2;
    let w = 2.0 * sol.norm.x0_px + 1.0;
    let hgt = 2.0 * sol.norm.y0_px + 1.0;
    let grid = 41;
    let (c1, c2) = (crpix[0] - 1.0, crpix[1] - 1.0);
    let pts: Vec<(f64, f64)> = (0..grid * grid)
        .map(|k| {
            let x = (w - 1.0) * (k % grid) as f64 / (grid - 1) as f64;
            let y = (hgt - 1.0) * (k / grid) as f64 / (grid - 1) as f64;
            (x - c1, y - c2)
        })
        .collect();
    let terms: Vec<(usize, usize)> = (0..=ap_order)
        .flat_map(|d| (0..=d).map(move |q| (d - q, q)))
        .collect();
    let mut m = Matrix::zeros(pts.len(), nt);
    let mut rhs = Matrix::zeros(pts.len(), 2);
    for (r, &(u, v)) in pts.iter().enumerate() {
        let (uu, vv) = forward(u, v);
        for (k, &(p, q)) in terms.iter().enumerate() {
            m[(r, k)] = (uu / l).powi(p as i32) * (vv / l).powi(q as i32);
        }
        rhs[(r, 0)] = u - uu;
        rhs[(r, 1)] = v - vv;
    }
    let x = lstsq_svd(m, rhs, 1e-14).map_err(|_| Error::Singular)?;
    let mut ap: Poly = vec![vec![0.0; ap_order + 1]; ap_order + 1];
    let mut bp: Poly = vec![vec![0.0; ap_order + 1]; ap_order + 1];
    for (k, &(p, q)) in terms.iter().enumerate() {
        let f = l.powi((p + q) as i32);
        ap[p][q] = x[(k, 0)] / f;
        bp[p][q] = x[(k, 1)] / f;
    }
    let mut inverse_max_error_px: f64 = 0.0;
    for &(u, v) in &pts {
        let (uu, vv) = forward(u, v);
        let (ui, vi) = (uu + eval(&ap, uu, vv), vv + eval(&bp, uu, vv));
        inverse_max_error_px = inverse_max_error_px.max((ui - u).hypot(vi - v));
    }
    wcs.sip = Some(Sip {
        a_order: sol.order as usize,
        a,
        b,
        ap_order,
        ap,
        bp,
    });
    Ok(SipWcs {
        wcs,
        inverse_max_error_px,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{PlateInput, fit};
    use super::*;
    use crate::catalog::projection::deproject;
    use crate::image::{Header, Image, read_image, write_image};
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    const AS: f64 = std::f64::consts::PI / 180.0 / 3600.0;
    const TANGENT: (f64, f64) = (132.8251, 11.8003);

    /// An M67-like order-4 solution: 0.58"/px, mirrored, rotated 0.6 deg, with a few arcsec of
    /// 2nd-4th order distortion, fitted from exact data so its coefficients are the model's.
    fn solution(order: u8) -> PlateSolution {
        let mut rng = Pcg64::seed_from_u64(67);
        let (s, r) = (0.58 * AS, 0.6f64.to_radians());
        let stars: Vec<PlateInput> = (0..400)
            .map(|_| {
                let x: f64 = rng.random_range(0.0..2047.0);
                let y: f64 = rng.random_range(0.0..2047.0);
                let (u, v) = (x - 1023.5, -(y - 1023.5));
                let (xn, yn) = ((x - 1023.5) / 1024.0, (y - 1023.5) / 1024.0);
                let xi = 3.0 * AS + s * (r.cos() * u - r.sin() * v) + 2.0 * AS * xn * xn
                    - 1.0 * AS * xn * yn * yn
                    + 0.7 * AS * xn.powi(4);
                let eta = -2.0 * AS + s * (r.sin() * u + r.cos() * v) + 1.5 * AS * yn * yn
                    - 0.8 * AS * xn * xn * yn
                    + 0.4 * AS * xn * xn * yn * yn;
                PlateInput::new(x, y, xi, eta, 0.0)
            })
            .collect();
        let p = super::super::Params {
            order,
            ..super::super::Params::default()
        };
        fit(&stars, 2048.0, 2048.0, &p).expect("fit")
    }

    fn truth_radec(sol: &PlateSolution, x: f64, y: f64) -> (f64, f64) {
        let (xi, eta) = sol.apply(x, y, sol.mag_ref);
        let (a, d) = deproject(xi, eta, TANGENT.0.to_radians(), TANGENT.1.to_radians());
        (a.to_degrees(), d.to_degrees())
    }

    fn sep_mas(a: (f64, f64), b: (f64, f64)) -> f64 {
        let dra = (a.0 - b.0) * b.1.to_radians().cos();
        dra.hypot(a.1 - b.1) * 3.6e6
    }

    #[test]
    fn the_wcs_reproduces_the_plate_solution_for_every_order() {
        let mut rng = Pcg64::seed_from_u64(5);
        for order in 1..=4u8 {
            let sol = solution(order);
            let sw = to_wcs(&sol, TANGENT.0, TANGENT.1).expect("wcs");
            assert!(
                sw.inverse_max_error_px < 0.01,
                "order {order}: {}",
                sw.inverse_max_error_px
            );
            for _ in 0..200 {
                let (x, y) = (rng.random_range(0.0..2047.0), rng.random_range(0.0..2047.0));
                let want = truth_radec(&sol, x, y);
                let got = sw.wcs.pixel_to_world(x, y);
                assert!(
                    sep_mas(got, want) < 1e-3,
                    "order {order} at ({x}, {y}): {} mas",
                    sep_mas(got, want)
                );
                let (bx, by) = sw.wcs.world_to_pixel(want.0, want.1);
                assert!((bx - x).hypot(by - y) < 1e-6);
            }
        }
    }

    /// Pixels (0-based) and the sky positions astropy 8.0.3 gives for them from the FITS file
    /// that `write_reference_fits` writes: tests/reference/plate_sip_reference.py prints them.
    const ASTROPY: &[(f64, f64, f64, f64)] = &[
        // astropy 8.0.3, numpy 2.4.6: WCS(header).all_pix2world(x, y, 0);
        // all_world2pix round trip max 1.88e-10 px
        (
            1383.426748847684,
            215.72448644492496,
            132.8838350048044,
            11.930769324652493,
        ),
        (
            438.71959293471343,
            1158.0514614498752,
            132.73015694087582,
            11.77706388290776,
        ),
        (
            633.4483072148229,
            9.476879893205691,
            132.76016277154895,
            11.962896239865865,
        ),
        (
            1636.5071000980836,
            952.0990011898592,
            132.9269496811652,
            11.812271158621437,
        ),
        (
            2038.4068963776106,
            1997.0986385456165,
            132.9950613453349,
            11.644826080698513,
        ),
        (
            291.148525878266,
            1636.4300135102142,
            132.70693541054607,
            11.699841974340139,
        ),
        (
            161.1511676108119,
            1221.6953846433307,
            132.68489615117477,
            11.766313645927212,
        ),
        (
            370.1463466374614,
            665.990743954333,
            132.71807018837148,
            11.85630548060968,
        ),
        (
            736.1971872881014,
            422.38598660618055,
            132.77768761217138,
            11.896253385469732,
        ),
        (
            347.2106041503279,
            906.2592358390339,
            132.71472624310474,
            11.817487100473036,
        ),
        (
            1205.1903189098277,
            569.1507452719052,
            132.85508704592158,
            11.873331880006614,
        ),
        (
            1262.6049807972738,
            1791.0386987383804,
            132.86660182245595,
            11.67672123909868,
        ),
        (0.0, 0.0, 132.65668794879377, 11.963604273197108),
        (2047.0, 0.0, 132.99321904959893, 11.967057941659267),
        (0.0, 2047.0, 132.6604165278336, 11.633388480105783),
        (2047.0, 2047.0, 132.99654270948838, 11.636838057553952),
    ];

    #[test]
    fn astropy_reads_the_same_sky_positions() {
        let sol = solution(4);
        let sw = to_wcs(&sol, TANGENT.0, TANGENT.1).expect("wcs");
        // Through a real file: what astropy read is what the crate writes and reads back.
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("sip.fits");
        write_image(&path, &Image::filled(8, 8, 0.0), &sw.wcs.to_cards()).expect("write");
        let (_, h): (Image, Header) = read_image(&path, None).expect("read");
        let back = Wcs::from_header(&h).expect("wcs").expect("some wcs");
        let mut worst: f64 = 0.0;
        for &(x, y, ra, dec) in ASTROPY {
            let want = truth_radec(&sol, x, y);
            worst = worst.max(sep_mas((ra, dec), want));
            assert!(
                sep_mas((ra, dec), want) < 1.0,
                "astropy at ({x}, {y}): {} mas",
                sep_mas((ra, dec), want)
            );
            assert!(sep_mas(back.pixel_to_world(x, y), want) < 1.0);
        }
        eprintln!("astropy vs plate solution: max {worst:.2e} mas");
    }

    /// Writes the reference file for tests/reference/plate_sip_reference.py:
    /// `cargo test --lib plate::wcs::tests::write_reference_fits -- --ignored`.
    #[test]
    #[ignore]
    fn write_reference_fits() {
        let sw = to_wcs(&solution(4), TANGENT.0, TANGENT.1).expect("wcs");
        write_image(
            std::path::Path::new("/tmp/astroplate_plate_sip.fits"),
            &Image::filled(8, 8, 0.0),
            &sw.wcs.to_cards(),
        )
        .expect("write");
    }
}
