//! Errors of the core: every bad input and every numerical failure is a value, never a panic.

use std::fmt;

/// Result alias of the core.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The part of the system an error belongs to; the Python bindings map each to its own
/// exception class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Domain {
    /// Vehicle parameters.
    Vehicle,
    /// Trajectory planning: waypoints, timing, the QP, velocity profiles.
    Planning,
    /// Path-tracking and longitudinal control.
    Control,
    /// State estimation.
    Estimation,
    /// Closed-loop simulation and Monte Carlo.
    Simulation,
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Domain::Vehicle => "vehicle",
            Domain::Planning => "planning",
            Domain::Control => "control",
            Domain::Estimation => "estimation",
            Domain::Simulation => "simulation",
        })
    }
}

/// Every error the core can return.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An argument is outside its domain (NaN, non-positive, wrong length, duplicates …).
    #[error("invalid `{argument}`: {reason}")]
    InvalidArgument {
        /// Part of the system that rejected the argument.
        domain: Domain,
        /// Name of the offending argument, as the caller spells it.
        argument: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A numerical solver did not reach a trustworthy solution.
    #[error("{solver} failed: {reason}")]
    SolverFailed {
        /// Part of the system whose solver failed.
        domain: Domain,
        /// Which solver.
        solver: &'static str,
        /// Status or residual that made the result untrustworthy.
        reason: String,
    },
}

impl Error {
    /// An invalid argument of the given domain.
    pub fn invalid(domain: Domain, argument: &'static str, reason: impl Into<String>) -> Self {
        Error::InvalidArgument {
            domain,
            argument,
            reason: reason.into(),
        }
    }

    /// A solver failure of the given domain.
    pub fn solver(domain: Domain, solver: &'static str, reason: impl Into<String>) -> Self {
        Error::SolverFailed {
            domain,
            solver,
            reason: reason.into(),
        }
    }

    /// The domain of this error.
    pub fn domain(&self) -> Domain {
        match self {
            Error::InvalidArgument { domain, .. } | Error::SolverFailed { domain, .. } => *domain,
        }
    }

    /// The offending argument, for invalid-argument errors.
    pub fn argument(&self) -> Option<&'static str> {
        match self {
            Error::InvalidArgument { argument, .. } => Some(argument),
            Error::SolverFailed { .. } => None,
        }
    }
}

/// Largest magnitude of any scalar input, SI units. Nothing about a ground vehicle comes near
/// it (stiffnesses are ~1e5 N/rad, times since an epoch ~1e9 s); a larger finite value is a
/// units error or garbage, and letting it through only moves the failure into a solver.
pub const MAX_MAGNITUDE: f64 = 1e12;

fn absurd(domain: Domain, argument: &'static str, value: f64) -> Option<Error> {
    (value.abs() > MAX_MAGNITUDE).then(|| {
        Error::invalid(
            domain,
            argument,
            format!("{value} is beyond ±{MAX_MAGNITUDE:e} (a units error?)"),
        )
    })
}

/// Checks that `value` is finite (and inside ±[`MAX_MAGNITUDE`]), naming `argument` otherwise.
pub(crate) fn finite(domain: Domain, argument: &'static str, value: f64) -> Result<f64> {
    if !value.is_finite() {
        return Err(Error::invalid(
            domain,
            argument,
            format!("must be finite, got {value}"),
        ));
    }
    absurd(domain, argument, value).map_or(Ok(value), Err)
}

/// Checks that `value` is finite and strictly positive (and at most [`MAX_MAGNITUDE`]), naming
/// `argument` otherwise.
pub(crate) fn positive(domain: Domain, argument: &'static str, value: f64) -> Result<f64> {
    if !(value.is_finite() && value > 0.0) {
        return Err(Error::invalid(
            domain,
            argument,
            format!("must be finite and > 0, got {value}"),
        ));
    }
    absurd(domain, argument, value).map_or(Ok(value), Err)
}

/// Checks that `value` is finite and non-negative (and at most [`MAX_MAGNITUDE`]), naming
/// `argument` otherwise.
pub(crate) fn non_negative(domain: Domain, argument: &'static str, value: f64) -> Result<f64> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(Error::invalid(
            domain,
            argument,
            format!("must be finite and >= 0, got {value}"),
        ));
    }
    absurd(domain, argument, value).map_or(Ok(value), Err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_argument() {
        let e = positive(Domain::Planning, "speed", -1.0).unwrap_err();
        assert_eq!(e.argument(), Some("speed"));
        assert_eq!(e.domain(), Domain::Planning);
        assert!(e.to_string().contains("`speed`"), "{e}");
        assert!(finite(Domain::Vehicle, "m", f64::NAN).is_err());
        assert!(non_negative(Domain::Vehicle, "m", 0.0).is_ok());
    }

    #[test]
    fn absurd_magnitudes_are_errors_naming_the_argument() {
        for check in [finite, positive, non_negative] {
            let e = check(Domain::Vehicle, "m", 1e308).unwrap_err();
            assert!(e.to_string().contains("`m`"), "{e}");
            assert!(check(Domain::Vehicle, "m", MAX_MAGNITUDE).is_ok());
        }
        assert!(finite(Domain::Vehicle, "x", -1e13).is_err());
    }
}
