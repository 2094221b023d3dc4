//! The sections of a pipeline file (../docs/pipeline-format.md documents every key).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::PipelineError;
use super::error::StageError;

/// A whole pipeline description file.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    #[serde(default)]
    pub run: RunSection,
    #[serde(default)]
    pub input: InputSection,
    #[serde(default)]
    pub instrument: InstrumentSection,
    /// `[catalog]`: reading and filtering the reference catalogue.
    #[serde(default)]
    pub catalog: crate::catalog::Params,
    #[serde(default, rename = "stage")]
    pub stages: Vec<Stage>,
    #[serde(default)]
    pub output: OutputSection,
    /// The folder the file lives in: relative paths inside the file are relative to it.
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// Where the file was read from (for messages).
    #[serde(skip)]
    pub source: PathBuf,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSection {
    /// Names the run in outputs and plots.
    pub name: String,
    /// What a failing frame does to the run.
    pub on_frame_error: OnFrameError,
}

impl Default for RunSection {
    fn default() -> Self {
        RunSection {
            name: "run".into(),
            on_frame_error: OnFrameError::Skip,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnFrameError {
    /// Log the frame as failed and go on with the others; exit 0 if any frame succeeded.
    Skip,
    /// Stop the run with an error.
    Fail,
}

/// `[input]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputSection {
    /// Globs or paths of FITS frames, relative to the pipeline file.
    pub frames: Vec<String>,
    /// Reference catalogue (Gaia archive CSV, ECSV, FITS table or VOTable).
    pub catalog: Option<PathBuf>,
    /// UTC date/time of the observations, for frames whose header has none (ISO 8601).
    pub epoch: Option<String>,
    /// HDU to read from each frame: a number (0 = primary) or an EXTNAME; default the first image.
    pub hdu: Option<HduKey>,
}

/// An HDU given by number or by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum HduKey {
    Index(usize),
    Name(String),
}

impl HduKey {
    pub fn selector(&self) -> crate::image::HduSelector {
        match self {
            HduKey::Index(i) => crate::image::HduSelector::Index(*i),
            HduKey::Name(n) => crate::image::HduSelector::Name(n.clone()),
        }
    }
}

/// An angle given in degrees or as a sexagesimal string ("06:08:54.0", "+24 20 00").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AngleKey {
    Degrees(f64),
    Text(String),
}

/// `[instrument]`: everything optional; values here override the FITS header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InstrumentSection {
    /// Approximate pixel scale (arcsec/px); approximate is enough for matching.
    pub scale_arcsec_per_px: Option<f64>,
    /// Pointing RA (degrees, or hours as "hh:mm:ss"), for frames whose header has none.
    pub ra_deg: Option<AngleKey>,
    /// Pointing Dec (degrees or "dd:mm:ss").
    pub dec_deg: Option<AngleKey>,
    /// Gain (e-/ADU).
    pub gain_e_per_adu: Option<f64>,
    /// Read noise (e- rms).
    pub read_noise_e: Option<f64>,
    /// Saturation level (ADU).
    pub saturation_adu: Option<f64>,
    /// Exposure time (s), for frames whose header has none.
    pub exptime_s: Option<f64>,
}

impl PipelineFile {
    /// The centering methods whose products the run writes, in the order asked: the center
    /// stage's, or `loaded` for load_centers.
    pub fn method_names(&self) -> Vec<&'static str> {
        self.stages
            .iter()
            .find_map(|s| match s {
                Stage::Center(c) => Some(c.methods.iter().map(|m| m.name()).collect()),
                Stage::LoadCenters(_) => Some(vec![super::job::LOADED]),
                _ => None,
            })
            .unwrap_or_default()
    }

    fn invalid(&self, message: String) -> PipelineError {
        PipelineError::Invalid {
            path: self.source.clone(),
            message,
        }
    }

    /// `[input] epoch`, parsed (the same parser reads a frame table's epochs).
    pub fn input_epoch(&self) -> Result<Option<crate::image::time::EpochText>, PipelineError> {
        self.input
            .epoch
            .as_deref()
            .map(crate::image::time::parse_epoch)
            .transpose()
            .map_err(|e| self.invalid(format!("[input] epoch: {e}")))
    }

    /// `[instrument] ra_deg` and `dec_deg` in degrees.
    pub fn instrument_pointing_deg(&self) -> Result<(Option<f64>, Option<f64>), PipelineError> {
        let ins = &self.instrument;
        Ok((
            self.angle(&ins.ra_deg, true)?,
            self.angle(&ins.dec_deg, false)?,
        ))
    }

    /// An `[instrument]` angle in degrees: a number, or a sexagesimal string (hours for RA).
    fn angle(&self, a: &Option<AngleKey>, hours: bool) -> Result<Option<f64>, PipelineError> {
        let key = if hours { "ra_deg" } else { "dec_deg" };
        let deg = match a {
            None => return Ok(None),
            Some(AngleKey::Degrees(d)) => *d,
            Some(AngleKey::Text(t)) => crate::image::parse_sexagesimal(t, hours)
                .map_err(|e| self.invalid(format!("[instrument] {key}: {e}")))?,
        };
        let (lo, hi) = if hours { (0.0, 360.0) } else { (-90.0, 90.0) };
        if !(lo..=hi).contains(&deg) {
            return Err(self.invalid(format!(
                "[instrument] {key}: {deg} deg is outside [{lo}, {hi}]"
            )));
        }
        Ok(Some(deg))
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSection {
    /// Output folder, relative to the pipeline file; `--out` overrides it.
    pub dir: PathBuf,
    /// Write PNG/SVG plots beside the tables.
    pub plots: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            dir: PathBuf::from("out"),
            plots: true,
        }
    }
}

/// One `[[stage]]`: the closed set of stages, each with its module's parameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "stage", rename_all = "snake_case")]
pub enum Stage {
    // Boxed: the simulator's overrides make it the largest variant by far.
    Simulate(Box<crate::simulate::Params>),
    Detect(crate::detect::Params),
    Center(crate::center::Params),
    LoadCenters(crate::load_centers::Params),
    Match(crate::crossmatch::Params),
    Plate(crate::plate::Params),
    Premium(crate::premium::Params),
    // Boxed as the simulator's: its lists make it large beside the others.
    Experiment(Box<crate::experiment::Params>),
}

impl Stage {
    /// The stage's name as written in the file.
    pub fn name(&self) -> &'static str {
        match self {
            Stage::Simulate(_) => "simulate",
            Stage::Detect(_) => "detect",
            Stage::Center(_) => "center",
            Stage::LoadCenters(_) => "load_centers",
            Stage::Match(_) => "match",
            Stage::Plate(_) => "plate",
            Stage::Premium(_) => "premium",
            Stage::Experiment(_) => "experiment",
        }
    }

    /// One of each stage with its defaults (for documentation and its test).
    pub fn defaults() -> Vec<Stage> {
        vec![
            Stage::Simulate(Default::default()),
            Stage::Detect(Default::default()),
            Stage::Center(Default::default()),
            Stage::LoadCenters(Default::default()),
            Stage::Match(Default::default()),
            Stage::Plate(Default::default()),
            Stage::Premium(Default::default()),
            Stage::Experiment(Default::default()),
        ]
    }

    /// Range checks of the stage's own parameters.
    pub fn validate(&self, file: &PipelineFile) -> Result<(), StageError> {
        match self {
            Stage::Simulate(p) => p.resolve().map(|_| ())?,
            Stage::Detect(p) => p.validate()?,
            Stage::Center(p) => p.validate()?,
            Stage::LoadCenters(p) => {
                let path = file.resolve(&p.path);
                if p.path.as_os_str().is_empty() {
                    return Err(crate::load_centers::Error::NoPath.into());
                } else if !path.is_file() {
                    return Err(crate::load_centers::Error::NoFile { path }.into());
                }
            }
            Stage::Match(p) => p.validate()?,
            Stage::Plate(p) => p.validate()?,
            Stage::Experiment(p) => p.validate()?,
            Stage::Premium(p) => {
                p.validate()?;
                let methods = file.method_names();
                if !methods.is_empty() {
                    crate::premium::reference_index(p, &methods)?;
                }
            }
        }
        Ok(())
    }
}

/// 1-based line of a byte offset, for messages.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

impl PipelineFile {
    /// Reads and parses a file; syntax, unknown keys and unknown stages are errors naming the
    /// file and line. Semantic checks are in `validate`.
    pub fn read(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses `text` as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, PipelineError> {
        let mut file: PipelineFile = toml::from_str(text).map_err(|e| {
            let mut message = e.message().replace('\n', " ");
            if let Some(span) = e.span() {
                let line = line_of(text, span.start);
                let src = text.lines().nth(line - 1).unwrap_or("");
                // A bad value of an enum key inside a stage is reported at the stage too: only
                // a variant out of the stage names is an unknown stage.
                if (src.trim_start().starts_with("stage")
                    || src.trim_start().starts_with("[[stage]]"))
                    && message.contains("`simulate`")
                {
                    message = message.replace("unknown variant", "unknown stage");
                }
                message = format!("line {line}: {message}");
                // Inside a stage the span is the stage's first line: name the key instead.
                if src.trim_start().starts_with("[[stage]]")
                    || src.trim_start().starts_with("stage")
                {
                    if let Some(explained) = super::stage_errors::explain(text) {
                        message = explained;
                    }
                }
            }
            PipelineError::Parse {
                path: path.to_path_buf(),
                message,
            }
        })?;
        file.source = path.to_path_buf();
        file.base_dir = path
            .parent()
            .map(Path::to_path_buf)
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or_else(|| PathBuf::from("."));
        Ok(file)
    }

    /// A path from the file, resolved against the file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    /// The file with every default filled in, as TOML.
    pub fn to_resolved_toml(&self) -> Result<String, PipelineError> {
        toml::to_string_pretty(self).map_err(|e| PipelineError::Invalid {
            path: self.source.clone(),
            message: format!("cannot write the resolved file: {e}"),
        })
    }
}
