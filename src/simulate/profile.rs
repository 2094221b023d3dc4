//! Generating profiles of the synthetic sets, each as a pixel-integrated ePSF (science.md 3.2).

use crate::psf::Epsf;

/// Standard normal CDF, Phi(z) = (1 + erf(z / sqrt 2)) / 2.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Set 1: a circular Gaussian PSF of standard deviation `sigma` px integrated over square pixels
/// of uniform response:
/// psi(dx, dy) = [Phi((dx+1/2)/s) - Phi((dx-1/2)/s)] * [Phi((dy+1/2)/s) - Phi((dy-1/2)/s)].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelGaussian {
    pub sigma: f64,
}

impl PixelGaussian {
    pub fn new(sigma: f64) -> Self {
        PixelGaussian { sigma }
    }

    fn axis(&self, d: f64) -> (f64, f64) {
        let s = self.sigma;
        let (a, b) = ((d + 0.5) / s, (d - 0.5) / s);
        let v = normal_cdf(a) - normal_cdf(b);
        let density = |z: f64| (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        (v, (density(a) - density(b)) / s)
    }
}

impl Epsf for PixelGaussian {
    fn value(&self, dx: f64, dy: f64) -> f64 {
        self.axis(dx).0 * self.axis(dy).0
    }

    fn value_grad(&self, dx: f64, dy: f64) -> (f64, f64, f64) {
        let (vx, gx) = self.axis(dx);
        let (vy, gy) = self.axis(dy);
        (vx * vy, gx * vy, vx * gy)
    }

    fn support_radius(&self) -> f64 {
        8.0 * self.sigma
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_gaussian_sums_to_one_and_has_known_peak() {
        let g = PixelGaussian::new(3.0);
        let mut sum = 0.0;
        for j in -30..=30 {
            for i in -30..=30 {
                sum += g.value(i as f64, j as f64);
            }
        }
        assert!((sum - 1.0).abs() < 1e-12, "sum {sum}");
        // science.md 3.1: the largest pixel value at phase 0 for sigma = 3.
        assert!((g.value(0.0, 0.0) - 0.0175212).abs() < 5e-8);
    }

    #[test]
    fn pixel_gaussian_gradient_matches_differences() {
        let g = PixelGaussian::new(1.3);
        let (_, gx, gy) = g.value_grad(0.37, -0.81);
        let h = 1e-6;
        let nx = (g.value(0.37 + h, -0.81) - g.value(0.37 - h, -0.81)) / (2.0 * h);
        let ny = (g.value(0.37, -0.81 + h) - g.value(0.37, -0.81 - h)) / (2.0 * h);
        assert!((gx - nx).abs() < 1e-8 && (gy - ny).abs() < 1e-8);
    }
}
