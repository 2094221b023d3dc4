//! Celestial WCS of an image: TAN and SIN projections, SIP (A/B, AP/BP) and TPV distortion.
//!
//! Formulas follow Greisen & Calabretta 2002 (A&A 395, 1061: CRPIX, CD/PC/CDELT/CROTA),
//! Calabretta & Greisen 2002 (A&A 395, 1077: zenithal projections, native-to-celestial
//! rotation), Shupe et al. 2005 (ASP Conf. Ser. 347, 491: SIP) and the TPV convention
//! registered with the FITS WCS registry (PVi_k polynomial in degrees, up to 7th order).
//!
//! The public methods take and return 0-BASED pixel coordinates (pixel (i, j) has its centre at
//! (i, j)); `crpix` is stored 1-based as written in the header and the conversion happens here.

use super::error::Error;
use super::header::{Card, Header};

/// The celestial projection of the intermediate world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    /// Gnomonic (CTYPE `RA---TAN`; `-TAN-SIP` with [`Sip`], `RA---TPV` with [`Tpv`]).
    Tan,
    /// Orthographic / slant-free SIN (CTYPE `RA---SIN`), PV2_1 = PV2_2 = 0 only.
    Sin,
}

/// Simple Imaging Polynomial distortion, applied to pixel offsets from CRPIX before CD.
///
/// `a[p][q]` is the coefficient A_p_q of u^p v^q (u, v = FITS pixel - CRPIX); the vectors are
/// (order + 1) x (order + 1) with zeros where p + q > order. `ap`/`bp` are the inverse
/// polynomial AP/BP (`ap_order = 0` and empty vectors when the header has none).
#[derive(Debug, Clone, PartialEq)]
pub struct Sip {
    pub a_order: usize,
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub ap_order: usize,
    pub ap: Vec<Vec<f64>>,
    pub bp: Vec<Vec<f64>>,
}

/// TPV distortion: xi' = sum_k pv1[k] T_k(xi, eta), eta' = sum_k pv2[k] T_k(eta, xi), with
/// (xi, eta) the intermediate world coordinates in degrees and T_k the TPV term k
/// (1, x, y, r, x^2, xy, y^2, x^3, x^2 y, x y^2, y^3, r^3, ...; at most 40 terms).
#[derive(Debug, Clone, PartialEq)]
pub struct Tpv {
    pub pv1: Vec<f64>,
    pub pv2: Vec<f64>,
}

/// A celestial WCS. Construct it from a header with [`Wcs::from_header`], or directly.
#[derive(Debug, Clone, PartialEq)]
pub struct Wcs {
    /// (RA, Dec) of the reference point, degrees (CRVAL1, CRVAL2).
    pub crval_deg: [f64; 2],
    /// Reference pixel, FITS 1-BASED as in the header (CRPIX1, CRPIX2).
    pub crpix: [f64; 2],
    /// Linear transformation, degrees per pixel: `cd[i][j]` = CD(i+1)_(j+1).
    pub cd: [[f64; 2]; 2],
    pub projection: Projection,
    /// Native longitude of the celestial pole, degrees (LONPOLE; 180 for zenithal defaults).
    pub lonpole_deg: f64,
    pub sip: Option<Sip>,
    pub tpv: Option<Tpv>,
}

const D2R: f64 = std::f64::consts::PI / 180.0;
const R2D: f64 = 180.0 / std::f64::consts::PI;

impl Wcs {
    /// A plain TAN WCS (no distortion).
    pub fn tan(crval_deg: [f64; 2], crpix: [f64; 2], cd: [[f64; 2]; 2]) -> Self {
        Wcs {
            crval_deg,
            crpix,
            cd,
            projection: Projection::Tan,
            lonpole_deg: 180.0,
            sip: None,
            tpv: None,
        }
    }

    /// The celestial WCS of a header: `Ok(None)` when the header has none (no CTYPE1/CTYPE2
    /// naming RA/DEC), an error naming the keyword when it has one this module cannot use.
    pub fn from_header(h: &Header) -> Result<Option<Wcs>, Error> {
        let (Some(c1), Some(c2)) = (h.get_str("CTYPE1"), h.get_str("CTYPE2")) else {
            return Ok(None);
        };
        let (c1, c2) = (
            c1.trim().to_ascii_uppercase(),
            c2.trim().to_ascii_uppercase(),
        );
        if !c1.starts_with("RA--") || !c2.starts_with("DEC-") {
            if c1.starts_with("DEC-") || c1.starts_with("GLON") || c1.starts_with("ELON") {
                return Err(Error::value(format!(
                    "CTYPE1/CTYPE2 = {c1}/{c2}: only RA on axis 1 and Dec on axis 2 are supported"
                )));
            }
            return Ok(None);
        }
        let code1 = c1.get(5..).unwrap_or("").to_string();
        let code2 = c2.get(5..).unwrap_or("").to_string();
        if code1 != code2 {
            return Err(Error::value(format!(
                "CTYPE1/CTYPE2 = {c1}/{c2}: projections differ"
            )));
        }
        let (projection, want_sip, want_tpv) = match code1.as_str() {
            "TAN" => (Projection::Tan, false, false),
            "TAN-SIP" => (Projection::Tan, true, false),
            "TPV" => (Projection::Tan, false, true),
            "SIN" => (Projection::Sin, false, false),
            "SIN-SIP" => (Projection::Sin, true, false),
            other => {
                return Err(Error::value(format!(
                    "CTYPE1 = {c1}: projection {other:?} not supported (TAN, SIN, TPV, TAN-SIP)"
                )));
            }
        };
        for ax in 1..=2 {
            if let Some(u) = h.get_str(&format!("CUNIT{ax}"))
                && !u.trim().eq_ignore_ascii_case("deg")
                && !u.trim().is_empty()
            {
                return Err(Error::value(format!(
                    "CUNIT{ax} = {u:?}: only degrees are supported"
                )));
            }
        }
        let num = |k: &str| h.get_f64(k);
        let need =
            |k: &str| num(k).ok_or_else(|| Error::value(format!("{k} missing or not a number")));
        let crval_deg = [need("CRVAL1")?, need("CRVAL2")?];
        let crpix = [need("CRPIX1")?, need("CRPIX2")?];
        let cd = linear_matrix(h)?;
        let det = cd[0][0] * cd[1][1] - cd[0][1] * cd[1][0];
        if !(det.is_finite() && det != 0.0) {
            return Err(Error::value(format!("the CD matrix {cd:?} is singular")));
        }
        if projection == Projection::Sin
            && [num("PV2_1"), num("PV2_2")]
                .iter()
                .any(|v| v.is_some_and(|v| v != 0.0))
        {
            return Err(Error::value(
                "slant SIN (PV2_1/PV2_2 non-zero) is not supported",
            ));
        }
        let lonpole_deg = num("LONPOLE").unwrap_or(180.0);
        let sip = if want_sip { Some(read_sip(h)?) } else { None };
        let tpv = if want_tpv { Some(read_tpv(h)) } else { None };
        Ok(Some(Wcs {
            crval_deg,
            crpix,
            cd,
            projection,
            lonpole_deg,
            sip,
            tpv,
        }))
    }

    /// Sky position (RA in [0, 360), Dec), degrees, of 0-based pixel (x0, y0).
    /// NaN where the projection is undefined (outside the SIN hemisphere).
    pub fn pixel_to_world(&self, x0: f64, y0: f64) -> (f64, f64) {
        let (x, y) = self.pixel_to_plane(x0, y0);
        let Some((phi, theta)) = self.deproject(x, y) else {
            return (f64::NAN, f64::NAN);
        };
        self.native_to_celestial(phi, theta)
    }

    /// 0-based pixel position of (RA, Dec) in degrees; NaN when the point is on the far side of
    /// the projection or the distortion cannot be inverted there. See [`Wcs::try_world_to_pixel`].
    pub fn world_to_pixel(&self, ra_deg: f64, dec_deg: f64) -> (f64, f64) {
        self.try_world_to_pixel(ra_deg, dec_deg)
            .unwrap_or((f64::NAN, f64::NAN))
    }

    /// Inverse of [`Wcs::pixel_to_world`]. Distortions are inverted by Newton iteration on the
    /// forward model (started from AP/BP when present), to 1e-10 px.
    pub fn try_world_to_pixel(&self, ra_deg: f64, dec_deg: f64) -> Option<(f64, f64)> {
        let (phi, theta) = self.celestial_to_native(ra_deg, dec_deg);
        let (px, py) = self.project(phi, theta)?;
        let inv = self.cd_inverse()?;
        // Start from the linear inverse (TPV is near the identity in degrees), then AP/BP.
        let mut u = inv[0][0] * px + inv[0][1] * py;
        let mut v = inv[1][0] * px + inv[1][1] * py;
        if let Some(sip) = &self.sip
            && sip.ap_order > 0
        {
            let (du, dv) = (poly2(&sip.ap, u, v), poly2(&sip.bp, u, v));
            u += du;
            v += dv;
        }
        if self.sip.is_some() || self.tpv.is_some() {
            let mut converged = false;
            for _ in 0..60 {
                let (fx, fy) = self.offsets_to_plane(u, v);
                let (rx, ry) = (fx - px, fy - py);
                // Jacobian by central differences: the map is a low-order polynomial.
                let h = 1e-3;
                let (ax, ay) = self.offsets_to_plane(u + h, v);
                let (bx, by) = self.offsets_to_plane(u - h, v);
                let (cx, cy) = self.offsets_to_plane(u, v + h);
                let (dx, dy) = self.offsets_to_plane(u, v - h);
                let j = [
                    [(ax - bx) / (2.0 * h), (cx - dx) / (2.0 * h)],
                    [(ay - by) / (2.0 * h), (cy - dy) / (2.0 * h)],
                ];
                let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                if !(det.is_finite() && det != 0.0) {
                    return None;
                }
                let du = (j[1][1] * rx - j[0][1] * ry) / det;
                let dv = (-j[1][0] * rx + j[0][0] * ry) / det;
                u -= du;
                v -= dv;
                if !(u.is_finite() && v.is_finite()) {
                    return None;
                }
                if du.abs() < 1e-10 && dv.abs() < 1e-10 {
                    converged = true;
                    break;
                }
            }
            if !converged {
                return None;
            }
        }
        Some((u + self.crpix[0] - 1.0, v + self.crpix[1] - 1.0))
    }

    /// Local pixel scale, arcsec per pixel: sqrt(|det CD|) (the geometric mean of the two axes).
    pub fn scale_arcsec_per_px(&self) -> f64 {
        let det = self.cd[0][0] * self.cd[1][1] - self.cd[0][1] * self.cd[1][0];
        det.abs().sqrt() * 3600.0
    }

    /// Header cards describing this WCS (CTYPE/CRVAL/CRPIX/CD/CUNIT, plus A/B/AP/BP or PV).
    /// Zero distortion coefficients are left out; RADESYS is ICRS.
    pub fn to_cards(&self) -> Vec<Card> {
        let code = match (self.projection, &self.sip, &self.tpv) {
            (Projection::Tan, _, Some(_)) => "TPV",
            (Projection::Tan, Some(_), None) => "TAN-SIP",
            (Projection::Tan, None, None) => "TAN",
            (Projection::Sin, Some(_), _) => "SIN-SIP",
            (Projection::Sin, None, _) => "SIN",
        };
        let mut c = vec![
            Card::int("WCSAXES", 2, "number of WCS axes"),
            Card::str("CTYPE1", &format!("RA---{code}"), "RA, projection"),
            Card::str("CTYPE2", &format!("DEC--{code}"), "Dec, projection"),
            Card::str("CUNIT1", "deg", ""),
            Card::str("CUNIT2", "deg", ""),
            Card::str("RADESYS", "ICRS", "reference frame"),
            Card::float("CRVAL1", self.crval_deg[0], "[deg] RA of reference point"),
            Card::float("CRVAL2", self.crval_deg[1], "[deg] Dec of reference point"),
            Card::float("CRPIX1", self.crpix[0], "reference pixel, FITS 1-based"),
            Card::float("CRPIX2", self.crpix[1], "reference pixel, FITS 1-based"),
            Card::float("CD1_1", self.cd[0][0], "[deg/px]"),
            Card::float("CD1_2", self.cd[0][1], "[deg/px]"),
            Card::float("CD2_1", self.cd[1][0], "[deg/px]"),
            Card::float("CD2_2", self.cd[1][1], "[deg/px]"),
        ];
        if self.lonpole_deg != 180.0 {
            c.push(Card::float("LONPOLE", self.lonpole_deg, "[deg]"));
        }
        if let Some(s) = &self.sip {
            let mut put = |name: &str, order: usize, m: &[Vec<f64>]| {
                c.push(Card::int(
                    &format!("{name}_ORDER"),
                    order as i64,
                    "SIP order",
                ));
                for (p, row) in m.iter().enumerate() {
                    for (q, &v) in row.iter().enumerate() {
                        if v != 0.0 && p + q <= order {
                            c.push(Card::float(&format!("{name}_{p}_{q}"), v, ""));
                        }
                    }
                }
            };
            put("A", s.a_order, &s.a);
            put("B", s.a_order, &s.b);
            if s.ap_order > 0 {
                put("AP", s.ap_order, &s.ap);
                put("BP", s.ap_order, &s.bp);
            }
        }
        if let Some(t) = &self.tpv {
            for (ax, pv) in [(1, &t.pv1), (2, &t.pv2)] {
                for (k, &v) in pv.iter().enumerate() {
                    if v != 0.0 {
                        c.push(Card::float(&format!("PV{ax}_{k}"), v, "TPV coefficient"));
                    }
                }
            }
        }
        c
    }

    fn cd_inverse(&self) -> Option<[[f64; 2]; 2]> {
        let m = self.cd;
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if !(det.is_finite() && det != 0.0) {
            return None;
        }
        Some([
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ])
    }

    /// Projection-plane coordinates (degrees) of 0-based pixel (x0, y0).
    fn pixel_to_plane(&self, x0: f64, y0: f64) -> (f64, f64) {
        self.offsets_to_plane(x0 + 1.0 - self.crpix[0], y0 + 1.0 - self.crpix[1])
    }

    /// SIP, CD, then TPV applied to offsets (u, v) from CRPIX.
    fn offsets_to_plane(&self, u: f64, v: f64) -> (f64, f64) {
        let (u, v) = match &self.sip {
            Some(s) => (u + poly2(&s.a, u, v), v + poly2(&s.b, u, v)),
            None => (u, v),
        };
        let x = self.cd[0][0] * u + self.cd[0][1] * v;
        let y = self.cd[1][0] * u + self.cd[1][1] * v;
        match &self.tpv {
            Some(t) => (tpv_poly(&t.pv1, x, y), tpv_poly(&t.pv2, y, x)),
            None => (x, y),
        }
    }

    /// Plane (x, y) in degrees -> native (phi, theta) in radians.
    fn deproject(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let r_deg = x.hypot(y);
        let phi = if r_deg == 0.0 { 0.0 } else { x.atan2(-y) };
        let theta = match self.projection {
            Projection::Tan => (R2D).atan2(r_deg),
            Projection::Sin => {
                let s = r_deg * D2R;
                if s > 1.0 {
                    return None;
                }
                s.acos()
            }
        };
        Some((phi, theta))
    }

    /// Native (phi, theta) in radians -> plane (x, y) in degrees.
    fn project(&self, phi: f64, theta: f64) -> Option<(f64, f64)> {
        let r_deg = match self.projection {
            Projection::Tan => {
                if theta <= 0.0 {
                    return None;
                }
                R2D * theta.cos() / theta.sin()
            }
            Projection::Sin => {
                if theta < 0.0 {
                    return None;
                }
                R2D * theta.cos()
            }
        };
        Some((r_deg * phi.sin(), -r_deg * phi.cos()))
    }

    // Both rotations take latitudes with atan2 of the rotated unit vector, not asin: near the
    // reference point asin(1 - e) would lose half the digits (0.4 microarcsec at 0.06 deg).
    fn native_to_celestial(&self, phi: f64, theta: f64) -> (f64, f64) {
        let (a0, d0) = (self.crval_deg[0] * D2R, self.crval_deg[1] * D2R);
        let dphi = phi - self.lonpole_deg * D2R;
        let (st, ct) = theta.sin_cos();
        let (sd0, cd0) = d0.sin_cos();
        let x = -ct * dphi.sin();
        let y = st * cd0 - ct * sd0 * dphi.cos();
        let z = st * sd0 + ct * cd0 * dphi.cos();
        let ra = a0 + x.atan2(y);
        let dec = z.atan2(x.hypot(y));
        ((ra * R2D).rem_euclid(360.0), dec * R2D)
    }

    fn celestial_to_native(&self, ra_deg: f64, dec_deg: f64) -> (f64, f64) {
        let (a0, d0) = (self.crval_deg[0] * D2R, self.crval_deg[1] * D2R);
        let da = ra_deg * D2R - a0;
        let (sd, cd) = (dec_deg * D2R).sin_cos();
        let (sd0, cd0) = d0.sin_cos();
        let x = -cd * da.sin();
        let y = sd * cd0 - cd * sd0 * da.cos();
        let z = sd * sd0 + cd * cd0 * da.cos();
        (self.lonpole_deg * D2R + x.atan2(y), z.atan2(x.hypot(y)))
    }
}

/// sum over p, q of m[p][q] u^p v^q.
fn poly2(m: &[Vec<f64>], u: f64, v: f64) -> f64 {
    let mut sum = 0.0;
    let mut up = 1.0;
    for row in m {
        let mut vq = 1.0;
        for &c in row {
            if c != 0.0 {
                sum += c * up * vq;
            }
            vq *= v;
        }
        up *= u;
    }
    sum
}

/// The TPV polynomial: terms ordered by degree; each odd degree n ends with an r^n term.
fn tpv_poly(pv: &[f64], x: f64, y: f64) -> f64 {
    let r = x.hypot(y);
    let mut sum = 0.0;
    let mut k = 0;
    for n in 0..=7u32 {
        for j in 0..=n {
            // x^(n-j) y^j
            if let Some(&c) = pv.get(k)
                && c != 0.0
            {
                sum += c * x.powi((n - j) as i32) * y.powi(j as i32);
            }
            k += 1;
        }
        if n % 2 == 1 {
            if let Some(&c) = pv.get(k)
                && c != 0.0
            {
                sum += c * r.powi(n as i32);
            }
            k += 1;
        }
    }
    sum
}

/// CD from CDi_j, or CDELTi * PCi_j, or CDELTi with CROTA2. wcslib's precedence: PC over CD over
/// CROTA when a header carries more than one.
fn linear_matrix(h: &Header) -> Result<[[f64; 2]; 2], Error> {
    let key = |p: &str, i: usize, j: usize| format!("{p}{i}_{j}");
    let any = |p: &str| (1..=2).any(|i| (1..=2).any(|j| h.contains(&key(p, i, j))));
    let get =
        |p: &str, i: usize, j: usize, default: f64| h.get_f64(&key(p, i, j)).unwrap_or(default);
    let cdelt = |i: usize| h.get_f64(&format!("CDELT{i}"));
    if any("PC") {
        let (c1, c2) = (
            cdelt(1).ok_or_else(|| Error::value("PCi_j given without CDELT1"))?,
            cdelt(2).ok_or_else(|| Error::value("PCi_j given without CDELT2"))?,
        );
        return Ok([
            [c1 * get("PC", 1, 1, 1.0), c1 * get("PC", 1, 2, 0.0)],
            [c2 * get("PC", 2, 1, 0.0), c2 * get("PC", 2, 2, 1.0)],
        ]);
    }
    if any("CD") {
        return Ok([
            [get("CD", 1, 1, 0.0), get("CD", 1, 2, 0.0)],
            [get("CD", 2, 1, 0.0), get("CD", 2, 2, 0.0)],
        ]);
    }
    let (c1, c2) = (
        cdelt(1).ok_or_else(|| Error::value("no CDi_j, PCi_j or CDELT1"))?,
        cdelt(2).ok_or_else(|| Error::value("no CDi_j, PCi_j or CDELT2"))?,
    );
    let rho = h.get_f64("CROTA2").unwrap_or(0.0) * D2R;
    let (s, c) = rho.sin_cos();
    Ok([[c1 * c, -c2 * s], [c1 * s, c2 * c]])
}

fn read_sip(h: &Header) -> Result<Sip, Error> {
    let order = |k: &str| -> Result<Option<usize>, Error> {
        match h.get_i64(k) {
            None => Ok(None),
            Some(o) if (0..=9).contains(&o) => Ok(Some(o as usize)),
            Some(o) => Err(Error::value(format!(
                "{k} = {o}: SIP orders 0..9 are supported"
            ))),
        }
    };
    let matrix = |name: &str, n: usize| -> Vec<Vec<f64>> {
        (0..=n)
            .map(|p| {
                (0..=n)
                    .map(|q| {
                        if p + q <= n {
                            h.get_f64(&format!("{name}_{p}_{q}")).unwrap_or(0.0)
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect()
    };
    let ao =
        order("A_ORDER")?.ok_or_else(|| Error::value("CTYPE says SIP but A_ORDER is missing"))?;
    let bo =
        order("B_ORDER")?.ok_or_else(|| Error::value("CTYPE says SIP but B_ORDER is missing"))?;
    let n = ao.max(bo);
    let (apo, bpo) = (order("AP_ORDER")?, order("BP_ORDER")?);
    let (ap_order, ap, bp) = match (apo, bpo) {
        (Some(a), Some(b)) => {
            let m = a.max(b);
            (m, matrix("AP", m), matrix("BP", m))
        }
        (None, None) => (0, Vec::new(), Vec::new()),
        _ => return Err(Error::value("only one of AP_ORDER and BP_ORDER is given")),
    };
    Ok(Sip {
        a_order: n,
        a: matrix("A", n),
        b: matrix("B", n),
        ap_order,
        ap,
        bp,
    })
}

fn read_tpv(h: &Header) -> Tpv {
    let read = |ax: usize| -> Vec<f64> {
        let v: Vec<Option<f64>> = (0..40).map(|k| h.get_f64(&format!("PV{ax}_{k}"))).collect();
        if v.iter().all(Option::is_none) {
            // No coefficient at all: the identity polynomial, as wcslib does.
            return vec![0.0, 1.0];
        }
        let last = v.iter().rposition(Option::is_some).unwrap_or(0);
        v[..=last].iter().map(|c| c.unwrap_or(0.0)).collect()
    };
    Tpv {
        pv1: read(1),
        pv2: read(2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sip_wcs() -> Wcs {
        let mut a = vec![vec![0.0; 4]; 4];
        let mut b = vec![vec![0.0; 4]; 4];
        a[2][0] = 2.0e-6;
        a[1][1] = -1.0e-6;
        a[0][3] = 3.0e-9;
        b[0][2] = 1.5e-6;
        b[2][1] = -2.0e-9;
        Wcs {
            sip: Some(Sip {
                a_order: 3,
                a,
                b,
                ap_order: 0,
                ap: Vec::new(),
                bp: Vec::new(),
            }),
            ..Wcs::tan(
                [92.225, 24.333],
                [1024.5, 1024.5],
                [[-5.8e-5, 1.0e-7], [2.0e-7, 5.8e-5]],
            )
        }
    }

    #[test]
    fn reference_pixel_maps_to_crval() {
        let w = sip_wcs();
        let (ra, dec) = w.pixel_to_world(1023.5, 1023.5);
        assert!((ra - 92.225).abs() < 1e-12 && (dec - 24.333).abs() < 1e-12);
    }

    #[test]
    fn tan_gnomonic_distance_is_exact() {
        // One axis, 1000 px of 1"/px from CRPIX: tan(angle) = 1000" in radians.
        let w = Wcs::tan(
            [10.0, 0.0],
            [1.0, 1.0],
            [[-1.0 / 3600.0, 0.0], [0.0, 1.0 / 3600.0]],
        );
        let (ra, dec) = w.pixel_to_world(0.0, 1000.0);
        let expect = (1000.0f64 / 3600.0 * D2R).atan() * R2D;
        assert!(
            (dec - expect).abs() < 1e-12 && (ra - 10.0).abs() < 1e-12,
            "{ra} {dec}"
        );
        // East is to the left with negative CD1_1: RA grows as x decreases.
        let (ra, _) = w.pixel_to_world(-10.0, 0.0);
        assert!(ra > 10.0);
    }

    #[test]
    fn inverse_round_trips_for_every_model() {
        let mut sin = sip_wcs();
        sin.projection = Projection::Sin;
        sin.sip = None;
        let mut tpv = sip_wcs();
        tpv.sip = None;
        tpv.tpv = Some(Tpv {
            pv1: vec![
                1e-4, 1.002, 3e-4, 0.0, 1e-3, -2e-3, 5e-4, 1e-2, 0.0, 2e-3, 0.0, 4e-3,
            ],
            pv2: vec![
                -2e-4, 0.998, -1e-4, 0.0, 2e-3, 1e-3, -5e-4, 0.0, 3e-3, 0.0, -1e-2, 0.0,
            ],
        });
        for w in [sip_wcs(), sin, tpv] {
            for &(x, y) in &[
                (0.0, 0.0),
                (2047.0, 0.0),
                (0.0, 2047.0),
                (2047.0, 2047.0),
                (700.3, 1500.8),
            ] {
                let (ra, dec) = w.pixel_to_world(x, y);
                let (xb, yb) = w.world_to_pixel(ra, dec);
                assert!(
                    (xb - x).abs() < 1e-8 && (yb - y).abs() < 1e-8,
                    "{w:?}: ({x},{y}) -> ({xb},{yb})"
                );
            }
        }
    }

    #[test]
    fn cards_round_trip_through_a_header() {
        let mut w = sip_wcs();
        if let Some(s) = &mut w.sip {
            s.ap_order = 2;
            s.ap = vec![
                vec![0.0, 0.0, -1.0e-6],
                vec![0.0, 1.0e-6, 0.0],
                vec![-2.0e-6, 0.0, 0.0],
            ];
            s.bp = vec![vec![0.0, 0.0, -1.5e-6], vec![0.0; 3], vec![0.0; 3]];
        }
        let h = Header::from_cards(w.to_cards());
        let back = Wcs::from_header(&h).unwrap().unwrap();
        assert_eq!(back, w);
        let mut t = Wcs::tan([1.0, 2.0], [3.0, 4.0], [[1e-4, 0.0], [0.0, 1e-4]]);
        t.tpv = Some(Tpv {
            pv1: vec![0.0, 1.0, 0.0, 0.0, 1e-3],
            pv2: vec![0.0, 1.0],
        });
        let back = Wcs::from_header(&Header::from_cards(t.to_cards()))
            .unwrap()
            .unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn ap_bp_start_is_refined_to_the_forward_inverse() {
        // A deliberately poor AP/BP (zero) must still give the exact inverse.
        let mut w = sip_wcs();
        if let Some(s) = &mut w.sip {
            s.ap_order = 1;
            s.ap = vec![vec![0.0; 2]; 2];
            s.bp = vec![vec![0.0; 2]; 2];
        }
        let (ra, dec) = w.pixel_to_world(10.0, 2000.0);
        let (x, y) = w.world_to_pixel(ra, dec);
        assert!((x - 10.0).abs() < 1e-8 && (y - 2000.0).abs() < 1e-8);
    }

    #[test]
    fn header_forms_of_the_linear_part_agree() {
        let base = vec![
            Card::str("CTYPE1", "RA---TAN", ""),
            Card::str("CTYPE2", "DEC--TAN", ""),
            Card::float("CRVAL1", 275.0, ""),
            Card::float("CRVAL2", -16.0, ""),
            Card::float("CRPIX1", 256.5, ""),
            Card::float("CRPIX2", 512.5, ""),
        ];
        let (c1, c2, rho) = (-2.7778e-4, 2.7778e-4, 30.0f64);
        let mut crota = base.clone();
        crota.extend([
            Card::float("CDELT1", c1, ""),
            Card::float("CDELT2", c2, ""),
            Card::float("CROTA2", rho, ""),
        ]);
        let (s, c) = (rho * D2R).sin_cos();
        let mut pc = base.clone();
        pc.extend([
            Card::float("CDELT1", c1, ""),
            Card::float("CDELT2", c2, ""),
            Card::float("PC1_1", c, ""),
            Card::float("PC1_2", -s * c2 / c1, ""),
            Card::float("PC2_1", s * c1 / c2, ""),
            Card::float("PC2_2", c, ""),
        ]);
        let mut cd = base;
        cd.extend([
            Card::float("CD1_1", c1 * c, ""),
            Card::float("CD1_2", -c2 * s, ""),
            Card::float("CD2_1", c1 * s, ""),
            Card::float("CD2_2", c2 * c, ""),
        ]);
        let ws: Vec<Wcs> = [crota, pc, cd]
            .into_iter()
            .map(|cards| {
                Wcs::from_header(&Header::from_cards(cards))
                    .unwrap()
                    .unwrap()
            })
            .collect();
        for w in &ws[1..] {
            for i in 0..2 {
                for j in 0..2 {
                    assert!(
                        (w.cd[i][j] - ws[0].cd[i][j]).abs() < 1e-18,
                        "{:?} vs {:?}",
                        w.cd,
                        ws[0].cd
                    );
                }
            }
        }
    }

    #[test]
    fn unsupported_wcs_is_named() {
        let h = Header::from_cards(vec![
            Card::str("CTYPE1", "RA---ZPN", ""),
            Card::str("CTYPE2", "DEC--ZPN", ""),
        ]);
        assert!(
            Wcs::from_header(&h)
                .unwrap_err()
                .to_string()
                .contains("ZPN")
        );
        let h = Header::from_cards(vec![
            Card::str("CTYPE1", "LINEAR", ""),
            Card::str("CTYPE2", "LINEAR", ""),
        ]);
        assert_eq!(Wcs::from_header(&h).unwrap(), None);
    }
}
