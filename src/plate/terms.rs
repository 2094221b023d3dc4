//! The polynomial terms of the plate model and the normalised pixel coordinates they act on.

/// Highest polynomial order the plate model supports (30 constants).
pub const MAX_ORDER: u8 = 4;

/// Number of polynomial terms per axis for `order` (3, 6, 10, 15 for orders 1-4).
pub fn n_terms(order: u8) -> usize {
    let n = order as usize + 1;
    n * (n + 1) / 2
}

/// Exponents (p, q) of X^p Y^q in the order of docs/method/plate.md#polynomial-orders: by total degree, then by
/// decreasing power of X (1, X, Y, X^2, XY, Y^2, X^3, ...).
pub fn exponents(order: u8) -> Vec<(u8, u8)> {
    let mut out = Vec::with_capacity(n_terms(order));
    for degree in 0..=order {
        for q in 0..=degree {
            out.push((degree - q, q));
        }
    }
    out
}

/// Pixel normalisation X = (x - x0)/L, Y = (y - y0)/L. Keeping |X|, |Y| <= 1 makes the
/// fourth-order columns comparable in size to the linear ones, so the coefficients are
/// meaningful and the least-squares problem is well conditioned.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normalisation {
    /// Frame centre, 0-based pixels.
    pub x0_px: f64,
    pub y0_px: f64,
    /// Half the frame size (the larger side), pixels.
    pub half_size_px: f64,
}

impl Normalisation {
    /// The centre of a `width_px` x `height_px` frame (0-based pixel centres) and half its larger side.
    pub fn for_frame(width_px: f64, height_px: f64) -> Self {
        Normalisation {
            x0_px: (width_px - 1.0) / 2.0,
            y0_px: (height_px - 1.0) / 2.0,
            half_size_px: width_px.max(height_px) / 2.0,
        }
    }

    #[inline]
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.x0_px) / self.half_size_px,
            (y - self.y0_px) / self.half_size_px,
        )
    }
}

/// Values of every term of `order` at (X, Y), written into `out` (length `n_terms(order)`).
pub fn eval_terms(order: u8, xn: f64, yn: f64, out: &mut [f64]) {
    let mut px = [1.0; MAX_ORDER as usize + 1];
    let mut py = [1.0; MAX_ORDER as usize + 1];
    for k in 1..=order as usize {
        px[k] = px[k - 1] * xn;
        py[k] = py[k - 1] * yn;
    }
    let mut k = 0;
    for degree in 0..=order as usize {
        for q in 0..=degree {
            out[k] = px[degree - q] * py[q];
            k += 1;
        }
    }
}

/// Human-readable name of a term, e.g. "X^2Y".
pub fn term_name(p: u8, q: u8) -> String {
    let part = |v: &str, e: u8| match e {
        0 => String::new(),
        1 => v.to_string(),
        _ => format!("{v}^{e}"),
    };
    let s = format!("{}{}", part("X", p), part("Y", q));
    if s.is_empty() { "1".to_string() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_counts_match_the_constant_counts_of_the_spec() {
        // 6, 12, 20, 30 constants for both axes together.
        let counts: Vec<usize> = (1..=4).map(|o| 2 * n_terms(o)).collect();
        assert_eq!(counts, vec![6, 12, 20, 30]);
        for o in 1..=4 {
            assert_eq!(exponents(o).len(), n_terms(o));
        }
    }

    #[test]
    fn term_order_is_the_listed_one() {
        let names: Vec<String> = exponents(4).iter().map(|&(p, q)| term_name(p, q)).collect();
        let listed = "1 X Y X^2 XY Y^2 X^3 X^2Y XY^2 Y^3 X^4 X^3Y X^2Y^2 XY^3 Y^4";
        assert_eq!(names.join(" "), listed);
    }

    #[test]
    fn eval_matches_exponents() {
        let mut v = [0.0; 15];
        eval_terms(4, 0.3, -0.7, &mut v);
        for (k, &(p, q)) in exponents(4).iter().enumerate() {
            let want = 0.3f64.powi(p as i32) * (-0.7f64).powi(q as i32);
            assert!((v[k] - want).abs() < 1e-15);
        }
    }
}
