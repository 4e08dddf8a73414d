//! Numbers as people read them: at most [`SIGNIFICANT_DIGITS`] significant digits, in exponent
//! form where the plain form would be long (`1e308`, not 309 digits; `2.5e-300`, not 300 zeros).
//! Every human text of etic (errors, summaries, reports) prints its free-form numbers through
//! [`ShortNumber`]; text that is read back (a run spec, a fault as typed) through [`exact`],
//! which keeps every digit; JSON keeps each value whole, as serde writes it.
//!
//! # Examples
//!
//! ```
//! use etic_model::short_number::short;
//! assert_eq!(short(0.294).to_string(), "0.294");
//! assert_eq!(short(10.0).to_string(), "10");
//! assert_eq!(short(1e308).to_string(), "1e308");
//! assert_eq!(short(1.0 / 3.0).to_string(), "0.333333333333");
//! assert_eq!(short(f64::INFINITY).to_string(), "inf");
//! ```

/// The most significant digits a number is shown with.
pub const SIGNIFICANT_DIGITS: usize = 12;

/// A number shown to a reader (see the module's documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShortNumber(pub f64);

/// `v` as a reader is shown it.
pub fn short(v: f64) -> ShortNumber {
    ShortNumber(v)
}

impl std::fmt::Display for ShortNumber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        // The f64 nearest the value rounded to the digits shown: its shortest form has no more.
        let rounded: f64 = format!("{v:.*e}", SIGNIFICANT_DIGITS - 1)
            .parse()
            .unwrap_or(v);
        // Plain between 1e-5 and 1e12 (what a value of a run usually is), exponent form outside.
        let text = if !v.is_finite() || v == 0.0 || (1e-5..1e12).contains(&rounded.abs()) {
            format!("{rounded}")
        } else {
            format!("{rounded:e}")
        };
        // A width asked for (`{:>10}`) is honoured.
        f.pad(&text)
    }
}

/// The shortest text that reads back as `v` exactly, for text that is parsed again (a run spec,
/// a fault as typed): plain, or in exponent form where plain decimals would run to hundreds of
/// digits (a pause of 1e300, a tau of 1e-300).
pub fn exact(v: f64) -> String {
    if v.is_finite() && v != 0.0 && (v.abs() >= 1e9 || v.abs() < 1e-6) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_number_has_at_most_twelve_significant_digits() {
        for (v, shown) in [
            (1e308, "1e308"),
            (1e200, "1e200"),
            (-1e-300, "-1e-300"),
            (2.5e-300, "2.5e-300"),
            (0.057818, "0.057818"),
            (123456789.12345679, "123456789.123"),
            (1e12, "1e12"),
            (999999999999.4, "999999999999"),
            (1e-5, "0.00001"),
            (1.5e-6, "1.5e-6"),
            (f64::MAX, "1.79769313486e308"),
            (-3.0, "-3"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
            (0.0, "0"),
        ] {
            assert_eq!(format!("{:>20}", short(v)), format!("{shown:>20}"));
            assert_eq!(short(v).to_string(), shown, "{v:e}");
        }
    }

    #[test]
    fn exact_text_reads_back_as_the_value() {
        for v in [
            1e308,
            1e-300,
            0.1,
            1.0 / 3.0,
            123456789.12345679,
            -2.5e-7,
            0.0,
            10.0,
        ] {
            let text = exact(v);
            assert!(text.len() <= 24, "{text}");
            assert_eq!(text.parse::<f64>().unwrap(), v, "{text}");
        }
    }
}
