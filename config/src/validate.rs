//! Collecting configuration problems, each with the key that caused it.

use std::fmt;

/// One thing wrong with the configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Dotted key, e.g. `filters.box.across_min_m`.
    pub key: String,
    /// The offending value as written.
    pub value: String,
    /// What would be acceptable.
    pub reason: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.key, self.value, self.reason)
    }
}

/// Errors from loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read configuration {file}: {source}")]
    Read { file: String, source: std::io::Error },
    #[error("configuration {file}: {message}")]
    Parse { file: String, message: String },
    #[error("configuration {file} is invalid:\n{}", problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid { file: String, problems: Vec<Problem> },
}

/// Gathers every problem rather than stopping at the first, so an operator
/// fixes a config file in one pass.
#[derive(Debug, Default)]
pub struct Validator {
    problems: Vec<Problem>,
}

impl Validator {
    /// Records a problem unless `ok`.
    pub fn check(&mut self, ok: bool, key: &str, value: impl fmt::Display, reason: &str) {
        if !ok {
            self.problems.push(Problem {
                key: key.to_string(),
                value: value.to_string(),
                reason: reason.to_string(),
            });
        }
    }

    /// Records a problem unless `min <= value <= max` (NaN always fails).
    pub fn range(&mut self, key: &str, value: f64, min: f64, max: f64) {
        let ok = value >= min && value <= max;
        self.check(ok, key, value, &format!("must be between {min} and {max}"));
    }

    /// Records a problem unless `min <= value <= max`, for counts, sizes and
    /// levels (whole numbers, so no NaN to think of).
    pub fn int_range<T: PartialOrd + fmt::Display>(&mut self, key: &str, value: T, min: T, max: T) {
        let ok = value >= min && value <= max;
        self.check(ok, key, &value, &format!("must be between {min} and {max}"));
    }

    /// Records a problem unless `value >= min`.
    pub fn at_least<T: PartialOrd + fmt::Display>(&mut self, key: &str, value: T, min: T) {
        self.check(value >= min, key, &value, &format!("must be at least {min}"));
    }

    /// Records a problem unless `value > 0` and finite.
    pub fn positive(&mut self, key: &str, value: f64) {
        self.check(value > 0.0 && value.is_finite(), key, value, "must be a positive number");
    }

    /// Records a problem unless `lo < hi` (both named).
    pub fn ordered(&mut self, lo_key: &str, lo: f64, hi_key: &str, hi: f64) {
        let ok = lo < hi;
        self.check(ok, lo_key, lo, &format!("must be less than {hi_key} = {hi}"));
    }

    pub fn into_problems(self) -> Vec<Problem> {
        self.problems
    }
}

/// Test helper: every problem `toml` has, as the error text (empty when valid).
#[cfg(test)]
pub(crate) fn problems(toml: &str) -> String {
    match crate::Config::from_toml_str(toml, "t.toml") {
        Ok(_) => String::new(),
        Err(e) => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_checks_name_key_value_and_bounds() {
        let mut v = Validator::default();
        v.int_range("log.zstd_level", 20u32, 1, 19);
        v.int_range("log.zstd_level", 19u32, 1, 19);
        v.at_least("registration.min_overlap", 9usize, 10);
        v.at_least("registration.min_overlap", 10usize, 10);
        let p: Vec<String> = v.into_problems().iter().map(|p| p.to_string()).collect();
        assert_eq!(
            p,
            [
                "log.zstd_level = 20: must be between 1 and 19",
                "registration.min_overlap = 9: must be at least 10"
            ]
        );
    }
}
