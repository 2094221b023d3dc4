//! Centering: least-squares fits of star images (science.md section 4).

pub mod epsf;
pub mod lsq;
pub mod window;
