//! Checks that run before anything else: stage order, required inputs, paths and ranges.

use super::error::one_line;
use super::{PipelineError, PipelineFile};

/// What a stage makes that a later stage may need.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Product {
    Frames,
    Catalog,
    Detections,
    Centers,
    Matches,
    Plates,
}

/// (product, its name in messages, how to get it).
const HOW: &[(Product, &str, &str)] = &[
    (
        Product::Frames,
        "frames",
        "set [input] frames or put `simulate` first",
    ),
    (
        Product::Catalog,
        "a catalogue",
        "set [input] catalog or put `simulate` first",
    ),
    (Product::Detections, "detections", "put `detect` before it"),
    (
        Product::Centers,
        "centres",
        "put `center` (or `load_centers`) before it",
    ),
    (Product::Matches, "matches", "put `match` before it"),
    (Product::Plates, "plates", "put `plate` before it"),
];

fn needs(stage: &str) -> &'static [Product] {
    match stage {
        "detect" => &[Product::Frames],
        "center" => &[Product::Detections],
        "match" => &[Product::Centers, Product::Catalog],
        "plate" => &[Product::Matches],
        "premium" => &[Product::Plates],
        _ => &[],
    }
}

fn makes(stage: &str) -> &'static [Product] {
    match stage {
        "simulate" => &[Product::Frames, Product::Catalog],
        "detect" => &[Product::Detections],
        "center" | "load_centers" => &[Product::Centers],
        "match" => &[Product::Matches],
        "plate" => &[Product::Plates],
        _ => &[],
    }
}

/// Every check of `astroplate check`; the first failure is returned as one line.
pub fn validate(file: &PipelineFile) -> Result<(), PipelineError> {
    let invalid = |message: String| PipelineError::Invalid {
        path: file.source.clone(),
        message,
    };
    let names: Vec<&str> = file.stages.iter().map(|s| s.name()).collect();
    if names.is_empty() {
        return Err(invalid("no [[stage]]: nothing to run".into()));
    }
    let mut have: Vec<Product> = Vec::new();
    if !file.input.frames.is_empty() {
        have.push(Product::Frames);
    }
    if file.input.catalog.is_some() {
        have.push(Product::Catalog);
    }
    for (k, name) in names.iter().enumerate() {
        if names[..k].contains(name) {
            return Err(invalid(format!("stage `{name}` appears twice")));
        }
        if *name == "experiment" && names.len() > 1 {
            return Err(invalid(
                "`experiment` makes its own frames and runs alone: remove the other stages".into(),
            ));
        }
        if *name == "simulate" && k != 0 {
            return Err(invalid("`simulate` must be the first stage".into()));
        }
        if *name == "load_centers" && names.iter().any(|n| *n == "detect" || *n == "center") {
            return Err(invalid(
                "`load_centers` takes the place of `detect` and `center`: remove them".into(),
            ));
        }
        for need in needs(name) {
            if !have.contains(need) {
                let (_, what, how) = HOW.iter().find(|(p, _, _)| p == need).expect("listed");
                return Err(invalid(format!("`{name}` needs {what}: {how}")));
            }
        }
        have.extend_from_slice(makes(name));
    }
    for stage in &file.stages {
        stage
            .validate(file)
            .map_err(|e| invalid(format!("stage `{}`: {}", stage.name(), one_line(&e))))?;
    }
    if let Some(cat) = &file.input.catalog {
        let p = file.resolve(cat);
        if !p.is_file() {
            return Err(invalid(format!(
                "[input] catalog: no such file {}",
                p.display()
            )));
        }
    }
    file.input_epoch()?;
    file.instrument_pointing_deg()?;
    let i = &file.instrument;
    // (key, value, zero allowed): each a finite number, above zero or at least zero.
    for (key, value, zero_ok) in [
        ("scale_arcsec_per_px", i.scale_arcsec_per_px, false),
        ("gain_e_per_adu", i.gain_e_per_adu, false),
        ("saturation_adu", i.saturation_adu, false),
        ("read_noise_e", i.read_noise_e, true),
        ("exptime_s", i.exptime_s, true),
    ] {
        if let Some(v) = value
            && (!v.is_finite() || v < 0.0 || v == 0.0 && !zero_ok)
        {
            let want = if zero_ok { ">= 0" } else { "> 0" };
            return Err(invalid(format!(
                "[instrument] {key} must be a finite number {want}, got {v}"
            )));
        }
    }
    Ok(())
}
