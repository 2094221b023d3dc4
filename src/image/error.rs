//! The one error type of the image module: every variant names the file it concerns.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{}: file not found", path.display())]
    NotFound { path: PathBuf },

    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The file ends before the header or the data it announces (cfitsio END_OF_FILE and kin).
    #[error("{}: truncated or corrupt FITS file ({detail})", path.display())]
    Truncated { path: PathBuf, detail: String },

    #[error("{}: not a FITS file ({detail})", path.display())]
    NotFits { path: PathBuf, detail: String },

    /// `masks`: the image HDUs left out as pixel masks, each as `#k 'EXTNAME'`.
    #[error(
        "{}: no 2-D image HDU in the file{}",
        path.display(),
        if masks.is_empty() { String::new() } else {
            format!(" but pixel masks ({}; [input] hdu reads one all the same)", masks.join(", "))
        }
    )]
    NoImageHdu { path: PathBuf, masks: Vec<String> },

    #[error("{}: HDU {hdu} not found", path.display())]
    HduNotFound { path: PathBuf, hdu: String },

    #[error("{}: HDU {hdu} is not a 2-D image ({detail})", path.display())]
    NotAnImage {
        path: PathBuf,
        hdu: String,
        detail: String,
    },

    /// Any other cfitsio failure, with the operation that failed and cfitsio's own text.
    #[error("{}: {op}: {message} (cfitsio status {code})", path.display())]
    Fits {
        path: PathBuf,
        op: String,
        code: i32,
        message: String,
    },

    /// A header keyword whose value cannot be used (an unparseable DATE-OBS, a bad angle).
    #[error("{}: header keyword {key} = {value:?}: {reason}", path.display())]
    BadKeyword {
        path: PathBuf,
        key: String,
        value: String,
        reason: String,
    },

    /// A date, time, angle, WCS or card that cannot be used, found before the file and keyword it
    /// came from are known: the header reader turns it into `BadKeyword` (or, for the WCS, a warning:
    /// `FrameMeta::wcs_unused`).
    #[error("{reason}")]
    Value { reason: String },

    /// Something the caller asked the writer to do that cannot be written as asked.
    #[error("{}: cannot write: {reason}", path.display())]
    BadWrite { path: PathBuf, reason: String },
}

impl Error {
    pub(crate) fn value(reason: impl Into<String>) -> Self {
        Error::Value {
            reason: reason.into(),
        }
    }
}
