//! The matched filter: a separable, unit-sum Gaussian of the expected FWHM, in f32 so the inner
//! loops vectorise. Outside the frame the (background-subtracted) image counts as 0.

/// Unit-sum Gaussian taps of standard deviation `sigma`, radius ceil(3 sigma) (at least 1).
pub fn gaussian_taps(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil().max(1.0) as i64;
    let t: Vec<f64> = (-r..=r)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = t.iter().sum();
    t.iter().map(|v| (v / s) as f32).collect()
}

/// sqrt(sum of the 2-D kernel's squares): the noise of the smoothed image per unit pixel noise.
pub fn noise_factor(taps: &[f32]) -> f64 {
    let s2: f64 = taps.iter().map(|&v| (v as f64) * (v as f64)).sum();
    s2 // separable: sum over (a, b) of k_a^2 k_b^2 = (sum k^2)^2, whose root is sum k^2
}

/// Convolves `src` (width x height, row-major) with taps along x then y into `out`, using `tmp`
/// as scratch; all three have length width * height.
pub fn smooth(
    src: &[f32],
    width: usize,
    height: usize,
    taps: &[f32],
    tmp: &mut [f32],
    out: &mut [f32],
) {
    let r = taps.len() / 2;
    // Horizontal pass.
    for j in 0..height {
        let row = &src[j * width..(j + 1) * width];
        let dst = &mut tmp[j * width..(j + 1) * width];
        dst.fill(0.0);
        for (t, &k) in taps.iter().enumerate() {
            // dst[i] += k * row[i + t - r] for the i where that index is inside the row.
            let (d0, s0) = if t < r { (r - t, 0) } else { (0, t - r) };
            if d0.max(s0) >= width {
                // A frame narrower than the kernel: this tap never lands inside the row.
                continue;
            }
            let len = width - d0.max(s0);
            let (d, s) = (&mut dst[d0..d0 + len], &row[s0..s0 + len]);
            for (a, &b) in d.iter_mut().zip(s) {
                *a += k * b;
            }
        }
    }
    // Vertical pass, row by row so the inner loop runs along contiguous memory.
    for j in 0..height {
        let dst = &mut out[j * width..(j + 1) * width];
        dst.fill(0.0);
        for (t, &k) in taps.iter().enumerate() {
            let jj = j as i64 + t as i64 - r as i64;
            if jj < 0 || jj >= height as i64 {
                continue;
            }
            let s = &tmp[jj as usize * width..(jj as usize + 1) * width];
            for (a, &b) in dst.iter_mut().zip(s) {
                *a += k * b;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_preserves_sum_and_noise_factor_is_exact() {
        let taps = gaussian_taps(1.274);
        let s: f32 = taps.iter().sum();
        assert!((s - 1.0).abs() < 1e-6);
        let (w, h) = (40, 30);
        let mut src = vec![0.0f32; w * h];
        src[15 * w + 20] = 1.0;
        let (mut tmp, mut out) = (vec![0.0; w * h], vec![0.0; w * h]);
        smooth(&src, w, h, &taps, &mut tmp, &mut out);
        let total: f32 = out.iter().sum();
        assert!((total - 1.0).abs() < 1e-5);
        // The impulse response is the kernel: its squares sum to noise_factor^2.
        let sq: f64 = out.iter().map(|&v| (v as f64).powi(2)).sum();
        assert!((sq.sqrt() - noise_factor(&taps)).abs() < 1e-6);
        // Continuous limit: 1 / (2 sqrt(pi) sigma).
        assert!(
            (noise_factor(&taps) - 1.0 / (2.0 * std::f64::consts::PI.sqrt() * 1.274)).abs() < 2e-3
        );
    }
}
