//! One error type for the whole core. Every variant names the offending argument so that the
//! Python layer can turn it into a `ValueError` the caller can act on.

use std::fmt;

/// Why a constructor or a state setter refused its input.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument is outside what is allowed. `index` is the first offending element, if any.
    Invalid {
        arg: &'static str,
        index: Option<usize>,
        reason: String,
    },
    /// An argument holds NaN or +-Inf at `index`.
    NonFinite { arg: &'static str, index: usize },
    /// Two arguments that must agree in length do not.
    Shape {
        arg: &'static str,
        expected: String,
        got: String,
    },
}

impl Error {
    pub fn invalid(arg: &'static str, reason: impl Into<String>) -> Self {
        Error::Invalid { arg, index: None, reason: reason.into() }
    }
    pub fn invalid_at(arg: &'static str, index: usize, reason: impl Into<String>) -> Self {
        Error::Invalid { arg, index: Some(index), reason: reason.into() }
    }
    pub fn shape(arg: &'static str, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Shape { arg, expected: expected.into(), got: got.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Invalid { arg, index: Some(i), reason } => write!(f, "{arg}[{i}]: {reason}"),
            Error::Invalid { arg, index: None, reason } => write!(f, "{arg}: {reason}"),
            Error::NonFinite { arg, index } => {
                write!(f, "{arg}[{index}] is not finite (NaN or Inf); only finite values are allowed")
            }
            Error::Shape { arg, expected, got } => {
                write!(f, "{arg}: expected shape {expected}, got {got}")
            }
        }
    }
}

impl std::error::Error for Error {}

/// Index of the first non-finite value, if any. Used before any state changes, so that a
/// bad block leaves a processor exactly as it was.
pub fn first_non_finite(x: &[f64]) -> Option<usize> {
    x.iter().position(|v| !v.is_finite())
}

/// `Err(NonFinite)` naming `arg` and the first bad index, or `Ok(())`.
pub fn check_finite(arg: &'static str, x: &[f64]) -> Result<(), Error> {
    match first_non_finite(x) {
        Some(index) => Err(Error::NonFinite { arg, index }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_the_argument_and_index() {
        let e = Error::invalid_at("alpha", 3, "must be >= beta[3]");
        assert_eq!(e.to_string(), "alpha[3]: must be >= beta[3]");
        let e = Error::NonFinite { arg: "u", index: 7 };
        assert!(e.to_string().starts_with("u[7] is not finite"));
        assert_eq!(check_finite("u", &[0.0, f64::NAN]), Err(Error::NonFinite { arg: "u", index: 1 }));
        assert_eq!(check_finite("u", &[0.0, 1.0]), Ok(()));
    }
}
