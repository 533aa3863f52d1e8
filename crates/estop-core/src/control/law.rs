//! Which path-tracking law the [`super::Controller`] runs (`ControllerConfig::law`).
//!
//! * [`Law::Lqr`]: eq. (15) on the 4-state error model with the feed-forward of eq. (18)-(19)
//!   and the braking of eq. (12), the paper's decoupled architecture ([`super::lqr`]).
//! * [`Law::LagLqr`]: the LQR designed on the model augmented with the steering actuator,
//!   commanding the steering rate ([`super::lag_lqr`]), with eq. (12)'s braking.
//! * [`Law::Mpc`]: the unified model-predictive law ([`super::mpc`]): steering rate and
//!   deceleration from one constrained problem over a 1.2 s horizon.

use std::str::FromStr;

use crate::error::{Domain, Error};

/// The path-tracking law (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Law {
    /// Eq. (15) with the feed-forward of eq. (18)-(19); braking by eq. (12). The paper's law.
    Lqr,
    /// The lag-augmented LQR on the steering rate; braking by eq. (12).
    LagLqr,
    /// The unified model-predictive law. The default: the only law that kept every stop on the
    /// path on the realistic plant, in the core loop and through the gateway's own supervisor
    /// (RELIABILITY.md, "The shipped configuration through the gateway loop").
    #[default]
    Mpc,
}

impl Law {
    /// Every law, in the order of [`Law::name`]'s documentation.
    pub const ALL: [Law; 3] = [Law::Lqr, Law::LagLqr, Law::Mpc];

    /// "lqr", "lag_lqr" or "mpc".
    pub fn name(&self) -> &'static str {
        match self {
            Law::Lqr => "lqr",
            Law::LagLqr => "lag_lqr",
            Law::Mpc => "mpc",
        }
    }
}

impl FromStr for Law {
    type Err = Error;

    /// Parses [`Law::name`] (a `-` may stand for the `_`); the error names the argument `law`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let normalised = s.trim().to_ascii_lowercase().replace('-', "_");
        Law::ALL
            .into_iter()
            .find(|l| l.name() == normalised)
            .ok_or_else(|| {
                Error::invalid(
                    Domain::Control,
                    "law",
                    format!("expected \"lqr\", \"lag_lqr\" or \"mpc\", got {s:?}"),
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_names_are_errors() {
        for law in Law::ALL {
            assert_eq!(law.name().parse::<Law>().unwrap(), law);
        }
        assert_eq!("LAG-LQR".parse::<Law>().unwrap(), Law::LagLqr);
        assert_eq!("pid".parse::<Law>().unwrap_err().argument(), Some("law"));
        assert_eq!(Law::default(), Law::Mpc);
    }
}
