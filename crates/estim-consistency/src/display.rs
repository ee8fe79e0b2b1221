//! Shared pieces of the crate's `Display` implementations.

use core::fmt;

/// A statistic printed with the formatter's precision (`{:.N}`), or in full without one.
pub(crate) struct Num(pub f64, pub Option<usize>);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.1 {
            Some(p) => write!(f, "{:.p$}", self.0),
            None => write!(f, "{}", self.0),
        }
    }
}

/// A value printed with the formatter's precision when there is one: forwards `{:.N}` to
/// the inner `Display`.
pub(crate) struct Precise<'a, T: fmt::Display>(pub &'a T, pub Option<usize>);

impl<T: fmt::Display> fmt::Display for Precise<'_, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.1 {
            Some(p) => write!(f, "{:.p$}", self.0),
            None => write!(f, "{}", self.0),
        }
    }
}

/// A probability as a percentage with at most two decimals, trailing zeros dropped:
/// 0.95 is `95`, 0.983 is `98.3`, 0.9973 is `99.73`.
pub(crate) struct Percent(pub f64);

impl fmt::Display for Percent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = format!("{:.2}", 100.0 * self.0);
        let text = if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.')
        } else {
            &text
        };
        f.write_str(text)
    }
}

/// `pass` or `FAIL`.
pub(crate) fn verdict(passes: bool) -> &'static str {
    if passes { "pass" } else { "FAIL" }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percent_drops_trailing_zeros() {
        let p = |c: f64| Percent(c).to_string();
        assert_eq!(p(0.95), "95");
        assert_eq!(p(0.983), "98.3");
        assert_eq!(p(0.9973), "99.73");
        assert_eq!(p(0.5), "50");
        assert_eq!(p(0.0), "0");
        assert_eq!(p(1.0), "100");
    }

    #[test]
    fn num_follows_the_precision() {
        assert_eq!(Num(1.23456, Some(2)).to_string(), "1.23");
        assert_eq!(Num(1.23456, None).to_string(), "1.23456");
        assert_eq!(Num(f64::NAN, Some(2)).to_string(), "NaN");
    }
}
