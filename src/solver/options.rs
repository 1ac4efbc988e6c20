//! The solver's settings and their one validation.

use std::time::Duration;

/// Solver settings. Lengths in the model's unit.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// epsilon_e: the residual norm `||Phi||` at which the mechanism counts as assembled.
    pub tolerance: f64,
    /// epsilon_s: the largest change of an unknown in the last step for convergence.
    pub step_tolerance: f64,
    /// Newton steps allowed in all, continuation stages included.
    pub max_iterations: usize,
    /// Singular values below this fraction of the largest are treated as zero in the
    /// pseudo-inverse (redundant constraints).
    pub rank_tolerance: f64,
    /// Reach large changes by continuation (otherwise: the plain Newton iteration only).
    pub continuation: bool,
    /// Wall-clock limit of one solve.
    pub timeout: Option<Duration>,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            tolerance: 1e-10,
            step_tolerance: 1e-6,
            max_iterations: 100,
            rank_tolerance: 1e-9,
            continuation: true,
            timeout: None,
        }
    }
}

/// Largest iteration cap a caller may ask for.
pub const MAX_ITERATIONS: usize = 100_000;
/// Longest wall-clock limit a caller may ask for.
pub const MAX_TIMEOUT: Duration = Duration::from_secs(3600);

/// A solver option outside the range [`SolveOptions::validated`] accepts.
#[derive(Clone, Debug, PartialEq)]
pub struct OptionError {
    /// The option as [`SolveOptions`] names it (`tolerance`, `step_tolerance`,
    /// `max_iterations`, `rank_tolerance`, `timeout`).
    pub option: &'static str,
    /// The value given.
    pub value: f64,
    /// The range it must be in, for people: `(0, 1]`.
    pub range: String,
}

impl std::fmt::Display for OptionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.value;
        if v != 0.0 && (v.abs() < 1e-4 || v.abs() >= 1e9) {
            write!(f, "{} must be in {}, not {v:e}", self.option, self.range)
        } else {
            write!(f, "{} must be in {}, not {v}", self.option, self.range)
        }
    }
}

impl std::error::Error for OptionError {}

impl SolveOptions {
    /// The options, if each is in its range: `tolerance` and `step_tolerance` in (0, 1],
    /// `max_iterations` from 1 to [`MAX_ITERATIONS`], `rank_tolerance` in (0, 1), `timeout` (if
    /// any) in (0, [`MAX_TIMEOUT`]] seconds. Every entrance (the command line, a request to the
    /// node, the node's parameters) checks its options here.
    pub fn validated(self) -> Result<SolveOptions, OptionError> {
        let bad = |option, value, range: &str| Err(OptionError { option, value, range: range.into() });
        let unit = |x: f64| x > 0.0 && x <= 1.0;
        if !unit(self.tolerance) {
            return bad("tolerance", self.tolerance, "(0, 1]");
        }
        if !unit(self.step_tolerance) {
            return bad("step_tolerance", self.step_tolerance, "(0, 1]");
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return bad("max_iterations", self.max_iterations as f64, &format!("[1, {MAX_ITERATIONS}]"));
        }
        if !(self.rank_tolerance > 0.0 && self.rank_tolerance < 1.0) {
            return bad("rank_tolerance", self.rank_tolerance, "(0, 1)");
        }
        if let Some(t) = self.timeout
            && (t.is_zero() || t > MAX_TIMEOUT)
        {
            return bad("timeout", t.as_secs_f64(), &format!("(0, {}] seconds", MAX_TIMEOUT.as_secs()));
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both bounds of every option `validated` checks, and the message naming the option.
    #[test]
    fn options_are_validated_at_both_bounds() {
        let o = SolveOptions::default;
        let above = |x: f64| x * (1.0 + f64::EPSILON);
        let ok = [
            SolveOptions { tolerance: f64::MIN_POSITIVE, ..o() },
            SolveOptions { tolerance: 1.0, ..o() },
            SolveOptions { step_tolerance: 1.0, ..o() },
            SolveOptions { max_iterations: 1, ..o() },
            SolveOptions { max_iterations: MAX_ITERATIONS, ..o() },
            SolveOptions { rank_tolerance: f64::MIN_POSITIVE, ..o() },
            SolveOptions { rank_tolerance: 1.0 - f64::EPSILON, ..o() },
            SolveOptions { timeout: Some(Duration::from_nanos(1)), ..o() },
            SolveOptions { timeout: Some(MAX_TIMEOUT), ..o() },
            SolveOptions { timeout: None, ..o() },
        ];
        for opts in ok {
            assert_eq!(opts.clone().validated(), Ok(opts));
        }
        let bad = [
            (SolveOptions { tolerance: 0.0, ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { tolerance: above(1.0), ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { tolerance: f64::NAN, ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { step_tolerance: 0.0, ..o() }, "step_tolerance", "(0, 1]"),
            (SolveOptions { step_tolerance: above(1.0), ..o() }, "step_tolerance", "(0, 1]"),
            (SolveOptions { max_iterations: 0, ..o() }, "max_iterations", "[1, 100000]"),
            (SolveOptions { max_iterations: MAX_ITERATIONS + 1, ..o() }, "max_iterations", "[1, 100000]"),
            (SolveOptions { rank_tolerance: 0.0, ..o() }, "rank_tolerance", "(0, 1)"),
            (SolveOptions { rank_tolerance: 1.0, ..o() }, "rank_tolerance", "(0, 1)"),
            (SolveOptions { timeout: Some(Duration::ZERO), ..o() }, "timeout", "(0, 3600] seconds"),
            (
                SolveOptions { timeout: Some(MAX_TIMEOUT + Duration::from_nanos(1)), ..o() },
                "timeout",
                "(0, 3600] seconds",
            ),
        ];
        for (opts, option, range) in bad {
            let e = opts.validated().expect_err(option);
            assert_eq!((e.option, e.range.as_str()), (option, range));
        }
        let e = SolveOptions { tolerance: 2.5, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 2.5");
        let e = SolveOptions { tolerance: -3e-9, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not -3e-9");
        // Plain digits from 1e-4 up to below 1e9, exponents outside.
        let e = SolveOptions { tolerance: -1e-4, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not -0.0001");
        let e = SolveOptions { tolerance: 1e9, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 1e9");
        let e = SolveOptions { tolerance: 999_999_999.0, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 999999999");
    }
}
