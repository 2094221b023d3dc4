//! The range checks the stages' `Params::validate` share. A failed check is a [`Refusal`] that
//! each stage turns into its own error with `?` (through `From`), so every message stays the
//! stage's own.

/// A parameter refused: its key and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub key: &'static str,
    pub reason: String,
}

/// `impl From<Refusal> for $error`, for an error whose variant
/// `InvalidParam { key: &'static str, reason: String }` carries a refused parameter.
macro_rules! refusal_is_invalid_param {
    ($error:ty) => {
        impl From<$crate::params_check::Refusal> for $error {
            fn from(r: $crate::params_check::Refusal) -> Self {
                Self::InvalidParam {
                    key: r.key,
                    reason: r.reason,
                }
            }
        }
    };
}
pub(crate) use refusal_is_invalid_param;

/// Refuses `key` for `reason` unless `ok`.
pub fn require(ok: bool, key: &'static str, reason: impl Into<String>) -> Result<(), Refusal> {
    if ok {
        Ok(())
    } else {
        Err(Refusal {
            key,
            reason: reason.into(),
        })
    }
}

/// Refuses NaN, zero and negative values; infinity passes.
pub fn positive(key: &'static str, v: f64, reason: impl Into<String>) -> Result<(), Refusal> {
    require(!(v.is_nan() || v <= 0.0), key, reason)
}

/// Refuses NaN, zero, negative and infinite values.
pub fn positive_finite(
    key: &'static str,
    v: f64,
    reason: impl Into<String>,
) -> Result<(), Refusal> {
    require(v > 0.0 && v.is_finite(), key, reason)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_lets_infinity_through_and_positive_finite_does_not() {
        for (v, pos, fin) in [
            (1.0, true, true),
            (f64::INFINITY, true, false),
            (0.0, false, false),
            (-1.0, false, false),
            (f64::NAN, false, false),
        ] {
            assert_eq!(positive("k", v, "r").is_ok(), pos, "{v}");
            assert_eq!(positive_finite("k", v, "r").is_ok(), fin, "{v}");
        }
        assert_eq!(
            require(false, "k", "why"),
            Err(Refusal {
                key: "k",
                reason: "why".into()
            })
        );
    }
}
