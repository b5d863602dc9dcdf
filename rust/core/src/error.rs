//! One error type for the whole core. Every variant names the offending argument so that the
//! Python layer can turn it into a `ValueError` the caller can act on.
//!
//! Messages print floats as the reasons were written (`{}`), except that a number whose decimal
//! expansion runs to 21 digits or more (Rust's `{}` writes 1e300 as 301 digits and a subnormal as
//! 300 zeros and its digits) is written short, as Python would (see [`short_float`]).

use std::borrow::Cow;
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
            Error::Invalid { arg, index: Some(i), reason } => write!(f, "{arg}[{i}]: {}", shorten_numbers(reason)),
            Error::Invalid { arg, index: None, reason } => write!(f, "{arg}: {}", shorten_numbers(reason)),
            Error::NonFinite { arg, index } => {
                write!(f, "{arg}[{index}] is not finite (NaN or Inf); only finite values are allowed")
            }
            Error::Shape { arg, expected, got } => {
                write!(f, "{arg}: expected shape {}, got {}", shorten_numbers(expected), shorten_numbers(got))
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

/// A float in a short form for messages: the shortest representation that reads back as the
/// same value, as Python's `repr` writes it (`1e+300`, `5e-324`, `0.25`), when that has at most
/// 12 characters, else `%.6g` (`2.22507e-309`). Non-finite values as `nan`, `inf`, `-inf`.
pub fn short_float(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() { "nan".into() } else if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    let exact = python_repr(v);
    if exact.len() <= 12 {
        return exact;
    }
    percent_g(v, 6)
}

/// Python's `repr` of a finite float: positional for exponents -4 to 15, else scientific with
/// a signed two-digit (or longer) exponent; the digits are the shortest that round-trip.
fn python_repr(v: f64) -> String {
    // `{:e}` gives the shortest round-trip digits as d.ddde<exp>.
    let sci = format!("{v:e}");
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-4..16).contains(&exp) {
        let plain = format!("{v}");
        if plain.contains('.') { plain } else { format!("{plain}.0") }
    } else {
        format!("{mant}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
    }
}

/// C's `%.{p}g` of a finite float (trailing zeros removed).
fn percent_g(v: f64, p: usize) -> String {
    let sci = format!("{v:.*e}", p - 1);
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let trim = |s: String| if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if exp < -4 || exp >= p as i32 {
        format!("{}e{}{:02}", trim(mant.to_string()), if exp < 0 { '-' } else { '+' }, exp.abs())
    } else {
        trim(format!("{v:.*}", (p as i32 - 1 - exp) as usize))
    }
}

/// `s` with every number of 21 digits or more before or after its point (a float's full decimal
/// expansion as `{}` writes it) replaced by its [`short_float`] form; other text unchanged.
fn shorten_numbers(s: &str) -> Cow<'_, str> {
    let b = s.as_bytes();
    // the end of the run of digits starting at j
    let digits = |mut j: usize| {
        while j < b.len() && b[j].is_ascii_digit() {
            j += 1;
        }
        j
    };
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut out = String::new();
    let mut last = 0;
    let mut i = 0;
    while i < b.len() {
        // A number starts at a digit, or a point before a digit, that is not inside a word.
        let head = b[i].is_ascii_digit() || (b[i] == b'.' && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        if !head || (i > 0 && (word(b[i - 1]) || b[i - 1] == b'.')) {
            i += 1;
            continue;
        }
        let int_end = digits(i);
        let (end, frac) = match b.get(int_end) {
            Some(b'.') => {
                let e = digits(int_end + 1);
                (e, e - int_end - 1)
            }
            _ => (int_end, 0),
        };
        let long = int_end - i >= 21 || frac >= 21;
        if long && !b.get(end).is_some_and(|&c| word(c)) {
            if let Ok(v) = s[i..end].parse::<f64>() {
                out.push_str(&s[last..i]);
                out.push_str(&short_float(v));
                last = end;
            }
        }
        i = end.max(i + 1);
    }
    if last == 0 {
        Cow::Borrowed(s)
    } else {
        out.push_str(&s[last..]);
        Cow::Owned(out)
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

    #[test]
    fn long_floats_are_written_short() {
        // what `{}` writes for these: 301 digits, a subnormal's 309 decimals
        let e = Error::invalid("u_max", format!("must be > u_min ({} <= {})", -1e300, 1e300));
        assert_eq!(e.to_string(), "u_max: must be > u_min (-1e+300 <= 1e+300)");
        let e = Error::invalid_at("state", 0, format!("outside [{}, {}]", 2.225073858507203e-309, 1.0));
        assert_eq!(e.to_string(), "state[0]: outside [2.22507e-309, 1]");
        let e = Error::shape("x", format!("({},)", 5e-324), "(1,)");
        assert_eq!(e.to_string(), "x: expected shape (5e-324,), got (1,)");
        // short numbers, integers of 20 digits and names are left alone
        let keep = "got 0.30000000000000004, 18446744073709551615 rows, run_1234567890123456789012345, 1e-5";
        assert_eq!(Error::invalid("a", keep).to_string(), format!("a: {keep}"));
        assert_eq!(short_float(1e300), "1e+300");
        assert_eq!(short_float(0.25), "0.25");
        assert_eq!(short_float(1e-5), "1e-05");
        assert_eq!(short_float(-1.7976931348623157e308), "-1.79769e+308");
        assert_eq!(short_float(1e16), "1e+16");
        assert_eq!(short_float(123456789.0), "123456789.0");
        assert_eq!(short_float(0.1 + 0.2), "0.3");
        assert_eq!(short_float(f64::NAN), "nan");
    }
}
