//! The simulator's error type: every variant says which profile, key, file or frame it concerns.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("profile {spec}: {msg}")]
    Profile { spec: String, msg: String },
    /// A profile shape that cannot be built, before the spec it belongs to is known.
    #[error("{reason}")]
    Shape { reason: String },
    #[error("simulate: key `{key}`: {msg}")]
    Param { key: String, msg: String },
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("catalogue {}", path.display())]
    Catalog {
        path: PathBuf,
        source: crate::catalog::Error,
    },
    /// The source is the image or catalogue writer's error.
    #[error("writing {}", path.display())]
    Write {
        path: PathBuf,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl From<crate::params_check::Refusal> for Error {
    fn from(r: crate::params_check::Refusal) -> Self {
        Error::Param {
            key: r.key.into(),
            msg: r.reason,
        }
    }
}
