//! Robust statistics of the builder: the per-node clipped (weighted) median and the clipped
//! median of a background annulus.

/// Weighted median of samples sorted by value. With equal weights it is the ordinary median
/// (mean of the two middle values for an even count), so the unweighted and the fiducial
/// builds agree when all weights are 1.
pub fn weighted_median_sorted(values: &[f64], weights: &[f64]) -> f64 {
    debug_assert_eq!(values.len(), weights.len());
    let n = values.len();
    if n == 0 {
        return f64::NAN;
    }
    let total: f64 = weights.iter().sum();
    let half = 0.5 * total;
    let eps = 1e-12 * total.max(f64::MIN_POSITIVE);
    let mut cum = 0.0;
    for k in 0..n {
        cum += weights[k];
        if (cum - half).abs() <= eps && k + 1 < n {
            return 0.5 * (values[k] + values[k + 1]);
        }
        if cum > half {
            return values[k];
        }
    }
    values[n - 1]
}

/// Clipped median of one node's samples, `values` sorted ascending with matching `weights`:
/// clip at `nsigma` weighted standard deviations about the weighted median, iterated until
/// nothing changes or `max_passes` passes. Clipping a sorted sample removes elements from its
/// ends only, so the surviving set is a contiguous range and no copy is needed.
pub fn clipped_median_sorted(
    values: &[f64],
    weights: &[f64],
    nsigma: f64,
    max_passes: usize,
) -> f64 {
    let (mut lo, mut hi) = (0usize, values.len());
    let mut med = weighted_median_sorted(values, weights);
    for _ in 0..max_passes {
        if hi - lo < 3 {
            break;
        }
        let (v, w) = (&values[lo..hi], &weights[lo..hi]);
        let wsum: f64 = w.iter().sum();
        let var: f64 = v
            .iter()
            .zip(w)
            .map(|(x, wk)| wk * (x - med).powi(2))
            .sum::<f64>()
            / wsum;
        let lim = nsigma * var.sqrt();
        let (lo0, hi0) = (lo, hi);
        while lo < hi && med - values[lo] > lim {
            lo += 1;
        }
        while hi > lo && values[hi - 1] - med > lim {
            hi -= 1;
        }
        if lo == lo0 && hi == hi0 {
            break;
        }
        med = weighted_median_sorted(&values[lo..hi], &weights[lo..hi]);
    }
    med
}

/// Sorts (value, weight) pairs by value, then clips; returns NaN for an empty sample.
pub fn clipped_median(samples: &mut [(f64, f64)], nsigma: f64, max_passes: usize) -> f64 {
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let v: Vec<f64> = samples.iter().map(|s| s.0).collect();
    let w: Vec<f64> = samples.iter().map(|s| s.1).collect();
    clipped_median_sorted(&v, &w, nsigma, max_passes)
}

/// Median and standard deviation after `nsigma` clipping about the median (unweighted), the
/// statistic of the local-background annulus. None for an empty sample.
pub fn clipped_median_std(
    values: &mut [f64],
    nsigma: f64,
    max_passes: usize,
) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let (mut lo, mut hi) = (0usize, values.len());
    let median = |v: &[f64]| {
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let std_about = |v: &[f64], m: f64| {
        let n = v.len();
        if n < 2 {
            0.0
        } else {
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        }
    };
    let mut med = median(&values[lo..hi]);
    let mut sd = std_about(&values[lo..hi], med);
    for _ in 0..max_passes {
        let lim = nsigma * sd;
        let (lo0, hi0) = (lo, hi);
        while lo < hi && med - values[lo] > lim {
            lo += 1;
        }
        while hi > lo && values[hi - 1] - med > lim {
            hi -= 1;
        }
        if (lo == lo0 && hi == hi0) || hi - lo < 2 {
            break;
        }
        med = median(&values[lo..hi]);
        sd = std_about(&values[lo..hi], med);
    }
    Some((med, sd))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_median_matches_ordinary_median_for_unit_weights() {
        let v = [1.0, 2.0, 3.0, 10.0];
        assert_eq!(weighted_median_sorted(&v, &[1.0; 4]), 2.5);
        assert_eq!(weighted_median_sorted(&v[..3], &[1.0; 3]), 2.0);
        // A heavy sample pulls the median onto itself.
        assert_eq!(weighted_median_sorted(&v, &[1.0, 1.0, 1.0, 5.0]), 10.0);
    }

    #[test]
    fn clipping_removes_an_outlier() {
        let mut s: Vec<(f64, f64)> = (0..20).map(|k| ((k % 5) as f64 * 0.1, 1.0)).collect();
        s.push((100.0, 1.0));
        let m = clipped_median(&mut s, 3.0, 10);
        assert!((m - 0.2).abs() < 1e-12, "{m}");
        let mut b: Vec<f64> = (0..50).map(|k| 1000.0 + (k % 7) as f64).collect();
        b.push(5000.0);
        let (med, sd) = clipped_median_std(&mut b, 3.0, 10).unwrap();
        assert_eq!(med, 1003.0);
        assert!(sd < 3.0);
    }
}
