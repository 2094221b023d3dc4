//! Synthetic frames and nights with known truth (docs/method/simulation.md).
//!
//! * `profile`, `spec`: the generating profiles (docs/method/simulation.md#profiles) and their serialisable form;
//! * `paper`, `paper_run`: the paper's synthetic sets (3.1);
//! * `night`: a synthetic observing night of a cluster field;
//! * `params`: the `simulate` stage's keys (a preset plus overrides); `run` writes everything.

mod error;
pub mod night;
pub mod noise;
pub mod output;
pub mod paper;
pub mod paper_run;
pub mod params;
pub mod profile;
pub mod render;
pub mod spec;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

pub use error::Error;
pub use night::NightConfig;
pub use paper_run::PaperConfig;
pub use params::{Params, Resolved};
pub use spec::{Part, ProfileSpec};

/// What `run` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub frames: Vec<PathBuf>,
    pub truth: PathBuf,
    /// The simulated sky in Gaia archive CSV (nights only).
    pub catalog: Option<PathBuf>,
    /// Rows of the truth table.
    pub truth_rows: usize,
}

/// File name of the simulated sky's catalogue.
pub const CATALOG_FILE: &str = "catalog_gaia.csv";

/// Resolves `params` and writes the frames, `truth.csv` and (for nights) the catalogue into
/// `out_dir`, generating frames in parallel on the current rayon pool. Every frame depends only
/// on the seed and its index, so the files are byte-identical for any thread count.
pub fn run(params: &Params, out_dir: &Path) -> Result<Summary, Error> {
    let resolved = params.resolve()?;
    std::fs::create_dir_all(out_dir).map_err(|source| Error::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let truth = out_dir.join("truth.csv");
    match resolved {
        Resolved::Paper(c) => {
            let (frames, rows) = c.write(out_dir)?;
            output::write_truth(&truth, &rows)?;
            Ok(Summary {
                frames,
                truth,
                catalog: None,
                truth_rows: rows.len(),
            })
        }
        Resolved::Night(c) => write_night(&c, out_dir),
    }
}

/// Writes a night: its frames, `truth.csv` and the catalogue `catalog_gaia.csv`.
pub fn write_night(config: &NightConfig, out_dir: &Path) -> Result<Summary, Error> {
    let night = night::Night::new(config)?;
    let results: Vec<(PathBuf, Vec<output::TruthRow>)> = (0..config.frames)
        .into_par_iter()
        .map(|k| {
            let f = night.frame(k)?;
            let path = out_dir.join(&f.name);
            output::write_frame(&path, &f.image, &f.cards)?;
            Ok((path, f.truth))
        })
        .collect::<Result<_, Error>>()?;
    let (frames, rows) = output::paths_and_rows(results);
    let truth = out_dir.join("truth.csv");
    output::write_truth(&truth, &rows)?;
    let catalog = out_dir.join(CATALOG_FILE);
    night::sky::write_gaia_csv(
        &catalog,
        &night.sky,
        night.ref_epoch,
        &mut noise::rng_for(config.seed, 3),
    )?;
    Ok(Summary {
        frames,
        truth,
        catalog: Some(catalog),
        truth_rows: rows.len(),
    })
}

#[cfg(test)]
mod tests;
