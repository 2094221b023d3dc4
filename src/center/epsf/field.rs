//! Spatially variable ePSF (docs/method/epsf.md#spatially-variable-epsf): nx x ny fiducial ePSFs at the zone centres, each
//! built from the stars with positive bilinear weight (samples weighted, weighted median per
//! node), evaluated at a star as the bilinear blend of the surrounding tables.

use super::build::{BuildError, BuildParams, BuiltEpsf, SamplingStar, build, build_weighted};
use super::grid::EpsfGrid;
use crate::image::Image;
use crate::psf::{Epsf, PsfField, fiducial_weights};
use std::sync::Arc;

/// Fiducial ePSFs of one frame.
#[derive(Debug, Clone)]
pub struct BuiltField {
    pub width: usize,
    pub height: usize,
    pub nx: usize,
    pub ny: usize,
    /// Row-major, k = row * nx + column.
    pub fiducials: Vec<BuiltEpsf>,
}

impl PsfField for BuiltField {
    fn at(&self, x: f64, y: f64) -> Arc<dyn Epsf> {
        let w = fiducial_weights(x, y, self.width, self.height, self.nx, self.ny);
        if let [(k, _)] = w.as_slice() {
            return self.fiducials[*k].grid.clone();
        }
        // Both the spline and its coefficients are linear in the node values, so the blend of
        // the tables is the blend of their coefficient tables; renormalised by the blended sums
        // (1 up to rounding, since every fiducial is normalised).
        let g0 = &self.fiducials[w[0].0].grid;
        let z: f64 = w
            .iter()
            .map(|&(k, wk)| wk * self.fiducials[k].grid.normalisation())
            .sum();
        let mut values = vec![0.0; g0.values().len()];
        let mut coef = vec![0.0; g0.coefficients().len()];
        for &(k, wk) in &w {
            let g = &self.fiducials[k].grid;
            let a = wk / z;
            for (o, v) in values.iter_mut().zip(g.values()) {
                *o += a * v;
            }
            for (o, v) in coef.iter_mut().zip(g.coefficients()) {
                *o += a * v;
            }
        }
        Arc::new(EpsfGrid::from_parts(
            values,
            coef,
            g0.ovs(),
            g0.half_size_px(),
            g0.interpolation(),
        ))
    }
}

/// One ePSF or a fiducial field.
#[derive(Debug, Clone)]
pub enum FrameEpsf {
    Single(BuiltEpsf),
    Field(BuiltField),
}

impl FrameEpsf {
    /// The built tables (one, or nx * ny in fiducial order).
    pub fn tables(&self) -> Vec<&BuiltEpsf> {
        match self {
            FrameEpsf::Single(b) => vec![b],
            FrameEpsf::Field(f) => f.fiducials.iter().collect(),
        }
    }
    /// Warnings of every build.
    pub fn warnings(&self) -> Vec<String> {
        self.tables()
            .iter()
            .flat_map(|b| b.warnings.clone())
            .collect()
    }
}

impl PsfField for FrameEpsf {
    fn at(&self, x: f64, y: f64) -> Arc<dyn Epsf> {
        match self {
            FrameEpsf::Single(b) => b.grid.clone(),
            FrameEpsf::Field(f) => f.at(x, y),
        }
    }
}

/// Builds nx x ny fiducial ePSFs; below `fallback_stars_per_ovs * ovs` effective stars for any
/// fiducial, builds a single ePSF instead (with a warning). The per-fiducial widening of the
/// kernel below `min_stars_per_ovs * ovs` happens in the builder.
pub fn build_field(
    image: &Image,
    stars: &[SamplingStar],
    params: &BuildParams,
    nx: usize,
    ny: usize,
    fallback_stars_per_ovs: f64,
) -> Result<FrameEpsf, BuildError> {
    if nx == 0 || ny == 0 {
        return Err(BuildError::Invalid(format!("fiducial grid {nx} x {ny}")));
    }
    if nx * ny == 1 {
        return build(image, stars, params).map(FrameEpsf::Single);
    }
    let mut weights = vec![vec![0.0; stars.len()]; nx * ny];
    for (s, star) in stars.iter().enumerate() {
        for (k, w) in fiducial_weights(star.x, star.y, image.width, image.height, nx, ny) {
            weights[k][s] = w;
        }
    }
    let need = fallback_stars_per_ovs * params.ovs as f64;
    let effective: Vec<f64> = weights.iter().map(|w| w.iter().sum()).collect();
    if let Some((k, e)) = effective.iter().enumerate().find(|(_, e)| **e < need) {
        let mut single = build(image, stars, params)?;
        single.warnings.insert(
            0,
            format!(
                "fiducial {k} of {nx} x {ny} has {e:.1} effective stars (< {need:.0} = {fallback_stars_per_ovs} x ovs): single ePSF built instead"
            ),
        );
        return Ok(FrameEpsf::Single(single));
    }
    let mut fiducials = Vec::with_capacity(nx * ny);
    for (k, w) in weights.iter().enumerate() {
        let b = build_weighted(image, stars, w, params).map_err(|e| match e {
            BuildError::TooFewStars { found, needed } => BuildError::Invalid(format!(
                "fiducial {k}: {found} stars survive, {needed} needed"
            )),
            other => other,
        })?;
        fiducials.push(b);
    }
    Ok(FrameEpsf::Field(BuiltField {
        width: image.width,
        height: image.height,
        nx,
        ny,
        fiducials,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::center::epsf::build::Recentre;
    use crate::center::epsf::grid::Interpolation;
    use crate::center::epsf::kernel::KernelKind;
    use crate::simulate::profile::PixelGaussian;

    fn table(sigma: f64) -> BuiltEpsf {
        let g =
            EpsfGrid::tabulate(&PixelGaussian::new(sigma), 4, 8, Interpolation::Spline).unwrap();
        let norm = g.normalisation();
        let v: Vec<f64> = g.values().iter().map(|x| x / norm).collect();
        BuiltEpsf {
            grid: Arc::new(EpsfGrid::new(v, 4, 8, Interpolation::Spline).unwrap()),
            recentre: Recentre::Moment,
            kernel: KernelKind::None,
            kernel_size: 5,
            sample_counts: Vec::new(),
            stars: Vec::new(),
            log: Vec::new(),
            warnings: Vec::new(),
            converged: true,
            effective_stars: 0.0,
        }
    }

    #[test]
    fn blend_is_bilinear_in_the_tables_and_normalised() {
        // 2 x 1 fiducials on 200 x 100: centres at x = 49.5 and 149.5.
        let f = BuiltField {
            width: 200,
            height: 100,
            nx: 2,
            ny: 1,
            fiducials: vec![table(1.5), table(2.5)],
        };
        let (a, b) = (&f.fiducials[0].grid, &f.fiducials[1].grid);
        let at_a = f.at(49.5, 50.0);
        assert_eq!(at_a.value(0.3, -0.4), a.value(0.3, -0.4));
        let mid = f.at(99.5, 50.0);
        for &(dx, dy) in &[(0.0, 0.0), (0.37, -1.2), (2.9, 3.1)] {
            let want = 0.5 * (a.value(dx, dy) + b.value(dx, dy));
            assert!((mid.value(dx, dy) - want).abs() < 1e-15, "{dx} {dy}");
            let (_, gx, _) = mid.value_grad(dx, dy);
            let wx = 0.5 * (a.value_grad(dx, dy).1 + b.value_grad(dx, dy).1);
            assert!((gx - wx).abs() < 1e-14);
        }
        // Unit sum over the nodes, like every fiducial.
        let q = f.at(120.0, 10.0);
        let s: f64 = (0..65)
            .flat_map(|j| (0..65).map(move |i| (i, j)))
            .map(|(i, j)| q.value((i as f64 - 32.0) / 4.0, (j as f64 - 32.0) / 4.0))
            .sum::<f64>()
            / 16.0;
        assert!((s - 1.0).abs() < 1e-12, "{s}");
    }
}
