//! The allowed range of a number a user gives: one value per quantity,
//! which both the command line's parser and the library's own check read,
//! so a bound is decided once and every refusal words it alike.
//!
//! Each range lives beside what it bounds (`texture::KS_RANGE`,
//! `analysis::exclusions::TRIM_SD_RANGE`, …); this module holds only the
//! type.
//!
//! ```
//! use texsearch::range::InRange;
//! const RATE: InRange<f64> = InRange::above(0.0, "a refresh rate in Hz");
//! assert_eq!(RATE.parse("59.94"), Ok(59.94));
//! assert_eq!(RATE.parse("0").unwrap_err(), "expected a refresh rate in Hz > 0, got \"0\"");
//! assert_eq!(
//!     RATE.check("--refresh-hz", -1.0).unwrap_err().to_string(),
//!     "--refresh-hz -1: expected a refresh rate in Hz > 0"
//! );
//! ```

use std::fmt::{Debug, Display};
use std::ops::{Bound, RangeBounds};
use std::str::FromStr;

/// A range of numbers with what they are: its refusals name the quantity
/// (with its unit) and the range, e.g. "expected a refresh rate in Hz > 0".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InRange<T> {
    low: Bound<T>,
    high: Bound<T>,
    /// What the number is, with its unit ("a σ in pixels").
    quantity: &'static str,
}

/// A value refused by [`InRange::check`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{option} {value}: expected {expected}")]
pub struct OutOfRange {
    /// The option, as the command line spells it (`--trim-sd`).
    pub option: &'static str,
    /// The value given, as text.
    pub value: String,
    /// The range, in words ("a number of SDs from 1 to 10").
    pub expected: String,
}

/// The number types an [`InRange`] bounds: finite floating-point numbers
/// and integers.
pub trait Number: FromStr + PartialOrd + Copy + Display + Debug + Send + Sync + 'static {
    /// Whether the value is a number at all (not NaN or infinite).
    fn is_finite(self) -> bool;
}

impl Number for f32 {
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Number for f64 {
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

impl Number for u32 {
    fn is_finite(self) -> bool {
        true
    }
}

impl<T: Number> InRange<T> {
    /// `low` or more.
    #[must_use]
    pub const fn at_least(low: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Included(low),
            high: Bound::Unbounded,
            quantity,
        }
    }

    /// More than `low`.
    #[must_use]
    pub const fn above(low: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Excluded(low),
            high: Bound::Unbounded,
            quantity,
        }
    }

    /// From `low` to `high`, both included.
    #[must_use]
    pub const fn from_to(low: T, high: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Included(low),
            high: Bound::Included(high),
            quantity,
        }
    }

    /// Whether `value` is a finite number in the range.
    #[must_use]
    pub fn contains(&self, value: T) -> bool {
        value.is_finite() && (self.low, self.high).contains(&value)
    }

    /// The quantity and the range in words: "a σ in pixels ≥ 0", "ks from
    /// -8 to 8".
    #[must_use]
    pub fn expected(&self) -> String {
        let range = match (self.low, self.high) {
            (Bound::Included(l), Bound::Included(h)) => format!("from {l} to {h}"),
            (Bound::Included(l), Bound::Unbounded) => format!("≥ {l}"),
            (Bound::Excluded(l), Bound::Unbounded) => format!("> {l}"),
            (low, high) => format!("in {low:?}..{high:?}"),
        };
        format!("{} {range}", self.quantity)
    }

    /// `value`, if it is in the range.
    ///
    /// # Errors
    /// [`OutOfRange`] naming `option`, the value and the range.
    pub fn check(&self, option: &'static str, value: T) -> Result<T, OutOfRange> {
        if self.contains(value) {
            Ok(value)
        } else {
            Err(OutOfRange {
                option,
                value: value.to_string(),
                expected: self.expected(),
            })
        }
    }

    /// `text` as a number in the range, for a command-line parser.
    ///
    /// # Errors
    /// "expected {quantity} {range}, got {text:?}" for text that is not a
    /// number, or one outside the range.
    pub fn parse(&self, text: &str) -> Result<T, String> {
        match text.parse::<T>() {
            Ok(v) if self.contains(v) => Ok(v),
            _ => Err(format!("expected {}, got {text:?}", self.expected())),
        }
    }

    /// [`InRange::parse`] as a closure, the form clap's `value_parser` takes.
    pub fn parser(self) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
        move |text| self.parse(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_the_quantity_and_the_range() {
        let ks = InRange::from_to(-8.0_f32, 8.0, "ks");
        assert_eq!(ks.parse("-2"), Ok(-2.0));
        assert_eq!(ks.parse("8"), Ok(8.0));
        assert_eq!(
            ks.parse("8.5").unwrap_err(),
            "expected ks from -8 to 8, got \"8.5\""
        );
        let sigma = InRange::at_least(0.0_f32, "a σ in pixels");
        assert_eq!(sigma.parse("0"), Ok(0.0));
        assert_eq!(
            sigma.parse("-1").unwrap_err(),
            "expected a σ in pixels ≥ 0, got \"-1\""
        );
        let session = InRange::at_least(1_u32, "a session number");
        assert_eq!(
            session.check("--session", 0).unwrap_err().to_string(),
            "--session 0: expected a session number ≥ 1"
        );
        assert_eq!(session.parse("4294967295"), Ok(u32::MAX));
    }

    #[test]
    fn what_is_not_a_finite_number_is_refused() {
        let rt = InRange::above(0.0_f64, "a search time in seconds");
        for bad in ["inf", "NaN", "", "1e400", "x", "0"] {
            let err = rt.parse(bad).unwrap_err();
            assert!(
                err.starts_with("expected a search time in seconds > 0"),
                "{bad}: {err}"
            );
        }
        assert!(!rt.contains(f64::NAN));
        assert!(rt.check("--max-rt", f64::INFINITY).is_err());
    }
}
