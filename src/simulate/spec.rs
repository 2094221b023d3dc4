//! `ProfileSpec`: a serialisable description of any generating profile, with a compact string
//! form for the SIMPSF header keyword, so that `true_epsf` can rebuild the exact model of a
//! simulated frame from the frame alone.
//!
//! Compact grammar (numbers in Rust's shortest round-trip form, so parsing gives the same f64):
//!
//! ```text
//! gauss(sigma=3)
//! moffat(r0=2.828,beta=1.2,trunc=25)           e=, pa= (degrees) when elliptical
//! mix(part(w=0.8,dx=0,dy=0,moffat(..)),part(w=0.2,dx=1.2,dy=0.6,moffat(..)))
//! fid(w=2048,h=2048,nx=3,ny=3,moffat(..),...)  nx*ny tables, row-major, blended per pixel
//! sfid(w=1900,h=1900,nx=3,ny=3,moffat(..),...) nx*ny Moffat shapes, interpolated per star
//! ```

use std::fmt::{self, Write as _};
use std::sync::Arc;

use super::Error;
use super::profile::{
    FiducialField, Mixture, Moffat, MoffatShape, MoffatShapeField, PixelGaussian,
};
use crate::psf::{Constant, Epsf, FWHM_PER_SIGMA, PsfField};

/// One displaced, weighted component of a mixture.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    pub weight: f64,
    #[serde(default)]
    pub dx: f64,
    #[serde(default)]
    pub dy: f64,
    pub profile: ProfileSpec,
}

/// Any generating profile of the simulator.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ProfileSpec {
    /// Pixel-integrated circular Gaussian (set 1).
    Gaussian { sigma: f64 },
    /// Pixel-integrated (elliptical, optionally truncated) Moffat.
    Moffat(MoffatShape),
    /// Weighted sum of displaced profiles (set 4).
    Mixture { parts: Vec<Part> },
    /// nx x ny fiducial profiles on a width x height frame, bilinearly interpolated (set 5).
    Fiducial {
        width: usize,
        height: usize,
        nx: usize,
        ny: usize,
        tables: Vec<ProfileSpec>,
    },
    /// nx x ny untruncated Moffat shapes whose parameters are interpolated per star (nights).
    ShapeField {
        width: usize,
        height: usize,
        nx: usize,
        ny: usize,
        shapes: Vec<MoffatShape>,
    },
}

/// Longest value written into one header card (a FITS string value holds at most 68 chars).
const CARD_CHARS: usize = 64;

impl ProfileSpec {
    /// The profile as a field over the frame (constant unless `Fiducial`).
    pub fn build(&self) -> Result<Arc<dyn PsfField>, Error> {
        match self {
            ProfileSpec::Fiducial { tables, .. } => {
                let [w, h, nx, ny] = self.checked_grid()?;
                let t = tables
                    .iter()
                    .map(|s| s.build_epsf())
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Arc::new(FiducialField::new(w, h, nx, ny, t)))
            }
            ProfileSpec::ShapeField { shapes, .. } => {
                let [w, h, nx, ny] = self.checked_grid()?;
                for sh in shapes {
                    if sh.trunc_px.is_some() {
                        return Err(self.err("shape-field Moffats are untruncated".into()));
                    }
                    sh.check().map_err(|e| self.err(e.to_string()))?;
                }
                Ok(Arc::new(MoffatShapeField::new(
                    w,
                    h,
                    nx,
                    ny,
                    shapes.clone(),
                )))
            }
            _ => Ok(Arc::new(Constant(self.build_epsf()?))),
        }
    }

    /// A field's frame size and grid, [width, height, nx, ny]; `None` for a single profile.
    fn grid(&self) -> Option<[usize; 4]> {
        match *self {
            ProfileSpec::Fiducial {
                width,
                height,
                nx,
                ny,
                ..
            }
            | ProfileSpec::ShapeField {
                width,
                height,
                nx,
                ny,
                ..
            } => Some([width, height, nx, ny]),
            _ => None,
        }
    }

    /// A field's grid, provided it holds nx * ny profiles on a non-empty frame.
    fn checked_grid(&self) -> Result<[usize; 4], Error> {
        let (what, items, n) = match self {
            ProfileSpec::Fiducial { tables, .. } => ("fiducial field", "tables", tables.len()),
            ProfileSpec::ShapeField { shapes, .. } => ("shape field", "shapes", shapes.len()),
            _ => ("field", "profiles", 0),
        };
        let [w, h, nx, ny] = self.grid().unwrap_or_default();
        if nx == 0 || ny == 0 || n != nx * ny || w == 0 || h == 0 {
            return Err(self.err(format!(
                "{what} needs nx*ny = {} {items} on a non-empty frame, got {n}",
                nx * ny
            )));
        }
        Ok([w, h, nx, ny])
    }

    /// Writes a field's opening `name(w=..,h=..,nx=..,ny=..`; its profiles follow.
    fn write_grid(&self, f: &mut fmt::Formatter<'_>, name: &str) -> fmt::Result {
        let [w, h, nx, ny] = self.grid().unwrap_or_default();
        write!(f, "{name}(w={w},h={h},nx={nx},ny={ny}")
    }

    /// The profile as one ePSF; an error for a spatially variable field.
    pub fn build_epsf(&self) -> Result<Arc<dyn Epsf>, Error> {
        match self {
            ProfileSpec::Gaussian { sigma } => {
                if !(sigma.is_finite() && *sigma > 0.0) {
                    return Err(self.err(format!("Gaussian sigma {sigma} must be > 0")));
                }
                Ok(Arc::new(PixelGaussian::new(*sigma)))
            }
            ProfileSpec::Moffat(shape) => {
                shape.check().map_err(|e| self.err(e.to_string()))?;
                Ok(Arc::new(Moffat::new(*shape)))
            }
            ProfileSpec::Mixture { parts } => {
                if parts.is_empty() {
                    return Err(self.err("mixture without parts".into()));
                }
                let mut v = Vec::with_capacity(parts.len());
                for p in parts {
                    if ![p.weight, p.dx, p.dy].iter().all(|x| x.is_finite()) {
                        return Err(self.err("mixture weight/offset not finite".into()));
                    }
                    v.push((p.weight, p.dx, p.dy, p.profile.build_epsf()?));
                }
                Ok(Arc::new(Mixture::new(v)))
            }
            ProfileSpec::Fiducial { .. } | ProfileSpec::ShapeField { .. } => {
                Err(self
                    .err("a field varies across the frame: use build() and PsfField::at".into()))
            }
        }
    }

    /// Nominal FWHM (px): where the sigma_P iteration starts and what sizes the ePSF grid.
    pub fn fwhm_px(&self) -> f64 {
        match self {
            ProfileSpec::Gaussian { sigma } => FWHM_PER_SIGMA * sigma,
            ProfileSpec::Moffat(s) => s.fwhm(),
            ProfileSpec::Mixture { parts } => parts
                .iter()
                .max_by(|a, b| a.weight.total_cmp(&b.weight))
                .map_or(f64::NAN, |p| p.profile.fwhm_px()),
            ProfileSpec::Fiducial { tables, .. } => {
                tables.iter().map(|t| t.fwhm_px()).sum::<f64>() / tables.len().max(1) as f64
            }
            ProfileSpec::ShapeField { shapes, .. } => {
                shapes.iter().map(|t| t.fwhm()).sum::<f64>() / shapes.len().max(1) as f64
            }
        }
    }

    /// sigma_P (docs/method/simulation.md#profiles) of the profile; of the central fiducial for a field.
    pub fn sigma_p(&self) -> Result<f64, Error> {
        let psf = match self.grid() {
            Some([w, h, ..]) => self
                .build()?
                .at((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0),
            None => self.build_epsf()?,
        };
        Ok(super::profile::sigma_p(psf.as_ref(), self.fwhm_px()))
    }

    /// The compact string split into header card values: SIMPSF, then SIMPSF01, SIMPSF02, ...
    /// (`from_header` joins them back).
    pub fn header_cards(&self, key: &str) -> Vec<(String, String)> {
        let s = self.to_string();
        let chars: Vec<char> = s.chars().collect();
        chars
            .chunks(CARD_CHARS)
            .enumerate()
            .map(|(i, c)| {
                let k = if i == 0 {
                    key.to_string()
                } else {
                    format!("{key}{i:02}")
                };
                (k, c.iter().collect())
            })
            .collect()
    }

    /// Rebuilds the spec from header cards written by `header_cards`; `get` returns a card's
    /// string value. `None` when the first card is absent.
    pub fn from_header(
        key: &str,
        get: impl Fn(&str) -> Option<String>,
    ) -> Option<Result<Self, Error>> {
        let mut s = get(key)?;
        for i in 1..100 {
            match get(&format!("{key}{i:02}")) {
                Some(part) => s.push_str(&part),
                None => break,
            }
        }
        Some(s.parse())
    }

    fn err(&self, msg: String) -> Error {
        Error::Profile {
            spec: self.to_string(),
            msg,
        }
    }
}

impl fmt::Display for ProfileSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProfileSpec::Gaussian { sigma } => write!(f, "gauss(sigma={sigma})"),
            ProfileSpec::Moffat(s) => {
                let mut out = format!("moffat(r0={},beta={}", s.r0, s.beta);
                if s.e != 0.0 || s.pa_deg != 0.0 {
                    let _ = write!(out, ",e={},pa={}", s.e, s.pa_deg);
                }
                if let Some(t) = s.trunc_px {
                    let _ = write!(out, ",trunc={t}");
                }
                write!(f, "{out})")
            }
            ProfileSpec::Mixture { parts } => {
                f.write_str("mix(")?;
                for (i, p) in parts.iter().enumerate() {
                    if i > 0 {
                        f.write_str(",")?;
                    }
                    write!(
                        f,
                        "part(w={},dx={},dy={},{})",
                        p.weight, p.dx, p.dy, p.profile
                    )?;
                }
                f.write_str(")")
            }
            ProfileSpec::Fiducial { tables, .. } => {
                self.write_grid(f, "fid")?;
                for t in tables {
                    write!(f, ",{t}")?;
                }
                f.write_str(")")
            }
            ProfileSpec::ShapeField { shapes, .. } => {
                self.write_grid(f, "sfid")?;
                for s in shapes {
                    write!(f, ",{}", ProfileSpec::Moffat(*s))?;
                }
                f.write_str(")")
            }
        }
    }
}

/// Why a profile spec does not parse; `from_str` names the spec around it.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Syntax(String);

impl Syntax {
    fn new(message: impl Into<String>) -> Self {
        Syntax(message.into())
    }
}

/// A parsed call `name(key=number, ..., child, ...)`.
struct Node {
    name: String,
    keys: Vec<(String, f64)>,
    children: Vec<Node>,
}

struct Parser<'a> {
    s: &'a [u8],
    pos: usize,
}

impl Parser<'_> {
    fn ident(&mut self) -> Result<String, Syntax> {
        let start = self.pos;
        while self.pos < self.s.len()
            && (self.s[self.pos].is_ascii_alphanumeric() || self.s[self.pos] == b'_')
        {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(Syntax::new(format!("name expected at byte {start}")));
        }
        Ok(String::from_utf8_lossy(&self.s[start..self.pos]).into_owned())
    }

    fn expect(&mut self, c: u8) -> Result<(), Syntax> {
        if self.s.get(self.pos) == Some(&c) {
            self.pos += 1;
            Ok(())
        } else {
            Err(Syntax::new(format!(
                "'{}' expected at byte {}",
                c as char, self.pos
            )))
        }
    }

    fn node(&mut self) -> Result<Node, Syntax> {
        let name = self.ident()?;
        self.expect(b'(')?;
        let mut n = Node {
            name,
            keys: Vec::new(),
            children: Vec::new(),
        };
        if self.s.get(self.pos) == Some(&b')') {
            self.pos += 1;
            return Ok(n);
        }
        loop {
            let save = self.pos;
            let id = self.ident()?;
            if self.s.get(self.pos) == Some(&b'=') {
                self.pos += 1;
                let start = self.pos;
                while self.pos < self.s.len() && !matches!(self.s[self.pos], b',' | b')') {
                    self.pos += 1;
                }
                let txt = String::from_utf8_lossy(&self.s[start..self.pos]);
                let v: f64 = txt
                    .trim()
                    .parse()
                    .map_err(|_| Syntax::new(format!("bad number '{txt}' for {id}")))?;
                n.keys.push((id, v));
            } else {
                self.pos = save;
                n.children.push(self.node()?);
            }
            match self.s.get(self.pos) {
                Some(b',') => self.pos += 1,
                Some(b')') => {
                    self.pos += 1;
                    return Ok(n);
                }
                _ => {
                    return Err(Syntax::new(format!(
                        "',' or ')' expected at byte {}",
                        self.pos
                    )));
                }
            }
        }
    }
}

impl Node {
    fn take(&mut self, key: &str) -> Option<f64> {
        let i = self.keys.iter().position(|(k, _)| k == key)?;
        Some(self.keys.remove(i).1)
    }

    fn need(&mut self, key: &str) -> Result<f64, Syntax> {
        self.take(key)
            .ok_or_else(|| Syntax::new(format!("{}() needs {key}=", self.name)))
    }

    fn finish(&self) -> Result<(), Syntax> {
        match self.keys.first() {
            Some((k, _)) => Err(Syntax::new(format!("{}() has unknown key {k}", self.name))),
            None => Ok(()),
        }
    }

    /// A field's `w`, `h`, `nx` and `ny`, in that order.
    fn grid_keys(&mut self) -> Result<[usize; 4], Syntax> {
        let mut g = [0; 4];
        for (v, key) in g.iter_mut().zip(["w", "h", "nx", "ny"]) {
            *v = Self::count(self.need(key)?, key)?;
        }
        Ok(g)
    }

    fn count(v: f64, key: &str) -> Result<usize, Syntax> {
        if v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
            Ok(v as usize)
        } else {
            Err(Syntax::new(format!("{key}={v} must be a whole number")))
        }
    }

    fn into_spec(mut self) -> Result<ProfileSpec, Syntax> {
        let spec = match self.name.as_str() {
            "gauss" => ProfileSpec::Gaussian {
                sigma: self.need("sigma")?,
            },
            "moffat" => ProfileSpec::Moffat(MoffatShape {
                r0: self.need("r0")?,
                beta: self.need("beta")?,
                e: self.take("e").unwrap_or(0.0),
                pa_deg: self.take("pa").unwrap_or(0.0),
                trunc_px: self.take("trunc"),
            }),
            "mix" => {
                let mut parts = Vec::new();
                for mut c in std::mem::take(&mut self.children) {
                    if c.name != "part" {
                        return Err(Syntax::new(format!("mix() holds part(), not {}()", c.name)));
                    }
                    let weight = c.need("w")?;
                    let dx = c.take("dx").unwrap_or(0.0);
                    let dy = c.take("dy").unwrap_or(0.0);
                    c.finish()?;
                    if c.children.len() != 1 {
                        return Err(Syntax::new("part() holds exactly one profile"));
                    }
                    let profile = c.children.pop().map(Node::into_spec).transpose()?;
                    parts.push(Part {
                        weight,
                        dx,
                        dy,
                        profile: profile
                            .ok_or_else(|| Syntax::new("part() holds exactly one profile"))?,
                    });
                }
                ProfileSpec::Mixture { parts }
            }
            "fid" => {
                let [width, height, nx, ny] = self.grid_keys()?;
                ProfileSpec::Fiducial {
                    width,
                    height,
                    nx,
                    ny,
                    tables: std::mem::take(&mut self.children)
                        .into_iter()
                        .map(Node::into_spec)
                        .collect::<Result<_, _>>()?,
                }
            }
            "sfid" => {
                let [width, height, nx, ny] = self.grid_keys()?;
                ProfileSpec::ShapeField {
                    width,
                    height,
                    nx,
                    ny,
                    shapes: std::mem::take(&mut self.children)
                        .into_iter()
                        .map(|c| match c.into_spec()? {
                            ProfileSpec::Moffat(s) => Ok(s),
                            other => Err(Syntax::new(format!(
                                "sfid() holds moffat() shapes, not {other}"
                            ))),
                        })
                        .collect::<Result<_, Syntax>>()?,
                }
            }
            other => return Err(Syntax::new(format!("unknown profile {other}()"))),
        };
        self.finish()?;
        if !self.children.is_empty() {
            return Err(Syntax::new(format!(
                "{}() takes no nested profile",
                self.name
            )));
        }
        Ok(spec)
    }
}

impl std::str::FromStr for ProfileSpec {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self, Error> {
        let compact: String = s.chars().filter(|c| !c.is_whitespace()).collect();
        let mut p = Parser {
            s: compact.as_bytes(),
            pos: 0,
        };
        let parsed = p.node().and_then(|n| {
            if p.pos != p.s.len() {
                Err(Syntax::new(format!("trailing text at byte {}", p.pos)))
            } else {
                n.into_spec()
            }
        });
        parsed.map_err(|e| Error::Profile {
            spec: s.to_string(),
            msg: e.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::paper_run::{set4_spec, set5_spec};
    use super::super::profile::{paper_set2, paper_set5};
    use super::*;

    fn examples() -> Vec<ProfileSpec> {
        vec![
            ProfileSpec::Gaussian { sigma: 3.0 },
            ProfileSpec::Moffat(paper_set2(2.0)),
            set4_spec(),
            set5_spec(2048, 2048),
            ProfileSpec::ShapeField {
                width: 1900,
                height: 1900,
                nx: 3,
                ny: 3,
                shapes: paper_set5(),
            },
        ]
    }

    #[test]
    fn compact_string_round_trips_exactly() {
        for spec in examples() {
            let s = spec.to_string();
            let back: ProfileSpec = s.parse().unwrap();
            assert_eq!(back, spec, "{s}");
            let cards = spec.header_cards("SIMPSF");
            assert!(cards.iter().all(|(k, v)| k.len() <= 8 && v.len() <= 68));
            let got = ProfileSpec::from_header("SIMPSF", |k| {
                cards.iter().find(|c| c.0 == k).map(|c| c.1.clone())
            })
            .unwrap()
            .unwrap();
            assert_eq!(got, spec);
            // The rebuilt model evaluates identically.
            let (a, b) = (spec.build().unwrap(), got.build().unwrap());
            assert_eq!(
                a.at(100.0, 900.0).value(0.3, -0.4),
                b.at(100.0, 900.0).value(0.3, -0.4)
            );
        }
    }

    #[test]
    fn toml_round_trip() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct W {
            profile: ProfileSpec,
        }
        for spec in examples() {
            let t = toml::to_string(&W {
                profile: spec.clone(),
            })
            .unwrap();
            let back: W = toml::from_str(&t).unwrap();
            assert_eq!(back.profile, spec, "{t}");
        }
    }

    #[test]
    fn bad_strings_are_errors() {
        for s in [
            "moffat(r0=2)",
            "moffat(r0=2,beta=x)",
            "gauss(sigma=1,zz=2)",
            "blob(a=1)",
            "mix(gauss(sigma=1))",
            "gauss(sigma=1",
            "gauss(sigma=1))",
        ] {
            assert!(s.parse::<ProfileSpec>().is_err(), "{s}");
        }
        let bad: ProfileSpec = "moffat(r0=2,beta=0.9)".parse().unwrap();
        assert!(bad.build().is_err());
        let bad: ProfileSpec = "fid(w=10,h=10,nx=3,ny=3,gauss(sigma=1))".parse().unwrap();
        assert!(bad.build().is_err());
    }

    #[test]
    fn sigma_p_of_specs() {
        let e = examples();
        assert!((e[1].sigma_p().unwrap() - 1.1989).abs() < 1.5e-4);
        assert!((e[2].sigma_p().unwrap() - 1.944).abs() < 1.5e-3);
        assert!((e[3].sigma_p().unwrap() - 2.0).abs() < 0.03);
    }
}
