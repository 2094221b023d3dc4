//! The similarity transform pixel -> tangent plane: scale, rotation, parity and offset.
//!
//! With u = (x - x_c) + i p (y - y_c) (frame centre x_c, y_c; parity p = +1 or -1) and
//! w = xi + i eta, the transform is w = t + c u, c = s e^{i theta}. `p = +1` (direct) means the
//! pixel axes and (xi, eta) have the same handedness (det > 0); `p = -1` (mirrored) is what an
//! image shown North up, East left in pixel coordinates has.

use serde::{Deserialize, Serialize};

/// Handedness of the pixel -> (xi, eta) map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Parity {
    /// det > 0: (x, y) -> (xi, eta) is a rotation and a scale.
    Direct,
    /// det < 0: one axis is reflected.
    Mirrored,
}

impl Parity {
    pub fn sign(self) -> f64 {
        match self {
            Parity::Direct => 1.0,
            Parity::Mirrored => -1.0,
        }
    }

    pub fn from_sign(s: f64) -> Self {
        if s < 0.0 {
            Parity::Mirrored
        } else {
            Parity::Direct
        }
    }
}

/// w = t + c u as described in the module docs; angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub xc_px: f64,
    pub yc_px: f64,
    pub parity: Parity,
    /// c = (c_re, c_im), radians per pixel.
    pub c: [f64; 2],
    /// (xi, eta) of the frame centre, radians.
    pub t: [f64; 2],
}

impl Similarity {
    pub fn new(
        xc_px: f64,
        yc_px: f64,
        scale_rad_per_px: f64,
        rotation_rad: f64,
        parity: Parity,
        t: [f64; 2],
    ) -> Self {
        Similarity {
            xc_px,
            yc_px,
            parity,
            c: [
                scale_rad_per_px * rotation_rad.cos(),
                scale_rad_per_px * rotation_rad.sin(),
            ],
            t,
        }
    }

    #[inline]
    pub fn u(&self, x: f64, y: f64) -> [f64; 2] {
        [x - self.xc_px, self.parity.sign() * (y - self.yc_px)]
    }

    #[inline]
    pub fn apply(&self, x: f64, y: f64) -> [f64; 2] {
        let u = self.u(x, y);
        [
            self.t[0] + self.c[0] * u[0] - self.c[1] * u[1],
            self.t[1] + self.c[1] * u[0] + self.c[0] * u[1],
        ]
    }

    pub fn scale_rad_per_px(&self) -> f64 {
        self.c[0].hypot(self.c[1])
    }

    pub fn rotation_rad(&self) -> f64 {
        self.c[1].atan2(self.c[0])
    }

    /// Least-squares similarity of fixed parity through pairs (pixel, tangent plane); `None`
    /// when fewer than 2 pairs or all pixels coincide.
    pub fn fit(
        xc_px: f64,
        yc_px: f64,
        parity: Parity,
        pix: &[[f64; 2]],
        tan: &[[f64; 2]],
    ) -> Option<Self> {
        let n = pix.len().min(tan.len());
        if n < 2 {
            return None;
        }
        let ps = parity.sign();
        let u = |p: &[f64; 2]| [p[0] - xc_px, ps * (p[1] - yc_px)];
        let nf = n as f64;
        let mut ub = [0.0; 2];
        let mut wb = [0.0; 2];
        for (p, w) in pix[..n].iter().zip(&tan[..n]) {
            let uu = u(p);
            ub[0] += uu[0] / nf;
            ub[1] += uu[1] / nf;
            wb[0] += w[0] / nf;
            wb[1] += w[1] / nf;
        }
        // c = sum (w - wb) conj(u - ub) / sum |u - ub|^2
        let (mut num_re, mut num_im, mut den) = (0.0, 0.0, 0.0);
        for (p, w) in pix[..n].iter().zip(&tan[..n]) {
            let uu = u(p);
            let du = [uu[0] - ub[0], uu[1] - ub[1]];
            let dw = [w[0] - wb[0], w[1] - wb[1]];
            num_re += dw[0] * du[0] + dw[1] * du[1];
            num_im += dw[1] * du[0] - dw[0] * du[1];
            den += du[0] * du[0] + du[1] * du[1];
        }
        if den <= 0.0 {
            return None;
        }
        let c = [num_re / den, num_im / den];
        let t = [
            wb[0] - (c[0] * ub[0] - c[1] * ub[1]),
            wb[1] - (c[1] * ub[0] + c[0] * ub[1]),
        ];
        Some(Similarity {
            xc_px,
            yc_px,
            parity,
            c,
            t,
        })
    }
}

/// Scale, rotation and parity of a linear map [[dxi/dx, dxi/dy], [deta/dx, deta/dy]]
/// in the convention of [`Similarity`]: (scale rad/px, rotation rad, parity).
pub fn decompose(j: [[f64; 2]; 2]) -> (f64, f64, Parity) {
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let parity = Parity::from_sign(det);
    // The x column is s (cos theta, sin theta) whatever the parity.
    let rotation = j[1][0].atan2(j[0][0]);
    (det.abs().sqrt(), rotation, parity)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_transform_and_decompose_reads_it_back() {
        for parity in [Parity::Direct, Parity::Mirrored] {
            let s = Similarity::new(
                1023.5,
                1023.5,
                2.8e-6,
                0.6f64.to_radians(),
                parity,
                [1e-4, -2e-4],
            );
            let pix: Vec<[f64; 2]> = (0..10)
                .map(|k| [100.0 + 150.0 * k as f64, 1900.0 - 97.0 * (k * k % 7) as f64])
                .collect();
            let tan: Vec<[f64; 2]> = pix.iter().map(|p| s.apply(p[0], p[1])).collect();
            let f = Similarity::fit(1023.5, 1023.5, parity, &pix, &tan).expect("fit");
            assert!((f.scale_rad_per_px() - 2.8e-6).abs() < 1e-15);
            assert!((f.rotation_rad() - 0.6f64.to_radians()).abs() < 1e-10);
            assert!((f.t[0] - 1e-4).abs() < 1e-15 && (f.t[1] + 2e-4).abs() < 1e-15);
            let h = 1.0;
            let a = s.apply(500.0 + h, 500.0);
            let b = s.apply(500.0, 500.0 + h);
            let o = s.apply(500.0, 500.0);
            let j = [[a[0] - o[0], b[0] - o[0]], [a[1] - o[1], b[1] - o[1]]];
            let (sc, rot, par) = decompose(j);
            assert_eq!(par, parity);
            assert!((sc - 2.8e-6).abs() < 1e-15);
            assert!((rot - 0.6f64.to_radians()).abs() < 1e-9);
        }
    }
}
