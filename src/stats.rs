//! Order statistics shared by the stages, so that every median in the products is the same one.

/// Median of the finite values of `values` (the mean of the two middle ones when their number is
/// even); NaN when there is none.
///
/// Non-finite values are left out rather than sorted to one end, so that a failed measurement
/// cannot move the median of the good ones; the NaN result lets callers tell "no data" from 0.
pub fn median(values: &[f64]) -> f64 {
    let mut s: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn odd_even_empty_and_non_finite() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert!(median(&[f64::NAN, f64::INFINITY]).is_nan());
        assert_eq!(median(&[f64::NAN, 5.0, f64::NEG_INFINITY, 1.0]), 3.0);
    }
}
