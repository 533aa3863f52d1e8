//! The friction circle, eq. (20): √(F_x² + F_y²) ≤ μ F_z, applied to a planned trajectory.
//!
//! For the vehicle as a whole the planned acceleration vector a gives the utilisation
//! |a| / (μ g). Per axle, with static loads and the vehicle's brake share, the same plan gives
//! each axle's force demand; the simulator reuses [`axle_utilization`] with real tyre forces.

use super::trajectory::Trajectory;
use crate::GRAVITY;
use crate::error::{Domain, Error, Result, finite, positive};
use crate::vehicle::Vehicle;

/// The road's friction coefficient when none is given: dry asphalt (the paper's μ).
pub const DEFAULT_MU: f64 = 1.0;

/// Largest friction coefficient accepted (racing slicks reach about 1.7).
pub const MAX_MU: f64 = 2.0;

/// Checks a friction coefficient (argument `mu`): finite, > 0 and ≤ [`MAX_MU`].
pub fn check_mu(mu: f64) -> Result<f64> {
    positive(Domain::Planning, "mu", mu)?;
    if mu > MAX_MU {
        return Err(Error::invalid(
            Domain::Planning,
            "mu",
            format!("{mu} is above {MAX_MU}, beyond any tyre on any road"),
        ));
    }
    Ok(mu)
}

/// The road's friction known only to lie in an interval [`minimum`, `nominal`] (wet, cold or
/// worn roads lie below the nominal μ, and nothing measures μ before the trigger). A stop
/// plan is judged at the bottom, [`FrictionInterval::minimum`], so that a feasible plan stays
/// feasible on every road of the interval; the nominal μ shapes the plan and the tracking
/// law's model (see `plan_stop` and `StopOptions::nominal_mu`). A single μ is the interval
/// [μ, μ].
///
/// [`minimum`]: FrictionInterval::minimum
/// [`nominal`]: FrictionInterval::nominal
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionInterval {
    minimum: f64,
    nominal: f64,
}

impl FrictionInterval {
    /// The interval [`minimum`, `nominal`]; both by [`check_mu`], and `minimum` ≤ `nominal`
    /// (the errors name `mu`).
    pub fn new(minimum: f64, nominal: f64) -> Result<Self> {
        let minimum = check_mu(minimum)?;
        let nominal = check_mu(nominal)?;
        if minimum > nominal {
            return Err(Error::invalid(
                Domain::Planning,
                "mu",
                format!(
                    "the friction interval's minimum {minimum} is above its nominal {nominal} \
                     (expected (mu_min, mu) with mu_min <= mu)"
                ),
            ));
        }
        Ok(FrictionInterval { minimum, nominal })
    }

    /// The interval of a plan's options: [`mu`, `mu_nominal`], `mu_nominal` defaulting to
    /// `mu` (the road exactly at `mu`).
    pub fn of(mu: f64, mu_nominal: Option<f64>) -> Result<Self> {
        Self::new(mu, mu_nominal.unwrap_or(mu))
    }

    /// The lowest μ of the road: what a plan must hold at.
    pub fn minimum(&self) -> f64 {
        self.minimum
    }

    /// The road's nominal μ.
    pub fn nominal(&self) -> f64 {
        self.nominal
    }

    /// True for the interval of one μ.
    pub fn is_exact(&self) -> bool {
        self.minimum == self.nominal
    }

    /// The utilisation at the nominal μ of a demand whose utilisation at the minimum is `u`
    /// (eq. 20 divides by μ: the same forces use less of a grippier road's circle).
    pub fn at_nominal(&self, u: f64) -> f64 {
        u * self.minimum / self.nominal
    }
}

/// The lowest friction coefficient at which a demand that uses `utilization` of the circle on
/// a road of friction `mu` stays within `limit` of it: μ u / limit (eq. 20; exact for a plan
/// whose trajectory does not depend on μ, the constant and friction-aware ones).
pub fn lowest_mu_within(utilization: f64, mu: f64, limit: f64) -> f64 {
    utilization * mu / limit
}

/// Eq. (20) for the vehicle as a whole: |a| / (μ g) of a planned acceleration of magnitude
/// `acceleration` (m/s²).
pub fn vehicle_utilization(acceleration: f64, mu: f64) -> f64 {
    acceleration / (mu * GRAVITY)
}

/// Eq. (20) for one axle: √(F_x² + F_y²) / (μ F_z); infinite if the axle carries no load.
pub fn axle_utilization(fx: f64, fy: f64, fz: f64, mu: f64) -> f64 {
    if fz <= 0.0 {
        f64::INFINITY
    } else {
        // √(F_x² + F_y²) directly: `hypot`'s overflow guard costs a third of a friction-aware
        // plan, and tyre forces are nowhere near 1e154 N (an overflow would read as infinite
        // utilisation, on the safe side).
        (fx * fx + fy * fy).sqrt() / (mu * fz)
    }
}

/// [`axle_utilization`] for caller-supplied forces: `fx`, `fy` finite, `fz` > 0, `mu` by
/// [`check_mu`]; the error names the argument.
pub fn axle_utilization_checked(fx: f64, fy: f64, fz: f64, mu: f64) -> Result<f64> {
    let d = Domain::Planning;
    finite(d, "fx", fx)?;
    finite(d, "fy", fy)?;
    positive(d, "fz", fz)?;
    check_mu(mu)?;
    Ok(axle_utilization(fx, fy, fz, mu))
}

/// Checks caller-supplied accelerations (finite, m/s²), `mu` and the vehicle, naming the
/// argument.
fn check_accelerations(vehicle: &Vehicle, longitudinal: f64, lateral: f64, mu: f64) -> Result<()> {
    vehicle.validate()?;
    let d = Domain::Planning;
    finite(d, "longitudinal", longitudinal)?;
    finite(d, "lateral", lateral)?;
    check_mu(mu)?;
    Ok(())
}

/// [`static_axle_utilization`] for caller-supplied accelerations (finite, m/s²) and `mu`; the
/// error names the argument.
pub fn static_axle_utilization_checked(
    vehicle: &Vehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> Result<AxleUtilization> {
    check_accelerations(vehicle, longitudinal, lateral, mu)?;
    Ok(static_axle_utilization(vehicle, longitudinal, lateral, mu))
}

/// [`loaded_axle_utilization`] for caller-supplied accelerations (finite, m/s²) and `mu`; the
/// error names the argument.
pub fn loaded_axle_utilization_checked(
    vehicle: &Vehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> Result<AxleUtilization> {
    check_accelerations(vehicle, longitudinal, lateral, mu)?;
    Ok(loaded_axle_utilization(vehicle, longitudinal, lateral, mu))
}

/// Utilisation of the front and rear axles' friction circles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxleUtilization {
    /// Front axle.
    pub front: f64,
    /// Rear axle.
    pub rear: f64,
}

/// Per-axle utilisation of a planned acceleration with static loads: lateral force split by
/// the steady-state moment balance (F_yf = m a_y b / L), braking force by the vehicle's
/// `front_brake_share`, normal loads F_z,f = m g b / L and F_z,r = m g a / L.
pub fn static_axle_utilization(
    vehicle: &Vehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> AxleUtilization {
    let l = vehicle.wheelbase();
    let (fz_front, fz_rear) = vehicle.static_axle_loads();
    let fx = vehicle.m * longitudinal;
    let fy = vehicle.m * lateral;
    AxleUtilization {
        front: axle_utilization(
            vehicle.front_brake_share * fx,
            fy * vehicle.b / l,
            fz_front,
            mu,
        ),
        rear: axle_utilization(
            (1.0 - vehicle.front_brake_share) * fx,
            fy * vehicle.a / l,
            fz_rear,
            mu,
        ),
    }
}

/// Per-axle utilisation of a planned acceleration with the longitudinal load transfer through
/// the centre of gravity's height h: F_z,f = m (g b − h a_x)/L and F_z,r = m (g a + h a_x)/L
/// (braking, a_x < 0, loads the front axle), forces split as in [`static_axle_utilization`].
/// This is the quasi-steady part of what the tyres see; yaw transients add to it.
pub fn loaded_axle_utilization(
    vehicle: &Vehicle,
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> AxleUtilization {
    let l = vehicle.wheelbase();
    let transfer = vehicle.load_transfer(longitudinal);
    let (fz_front, fz_rear) = vehicle.static_axle_loads();
    let fx = vehicle.m * longitudinal;
    let fy = vehicle.m * lateral;
    AxleUtilization {
        front: axle_utilization(
            vehicle.front_brake_share * fx,
            fy * vehicle.b / l,
            fz_front - transfer,
            mu,
        ),
        rear: axle_utilization(
            (1.0 - vehicle.front_brake_share) * fx,
            fy * vehicle.a / l,
            fz_rear + transfer,
            mu,
        ),
    }
}

/// One axle's friction circle per unit vehicle mass, with the longitudinal load transfer of
/// [`loaded_axle_utilization`]: a planned acceleration (a_x along the path, a_y across it) uses
///
/// ```text
///     u = √((σ a_x)² + (β a_y)²) / (μ (g β + τ a_x))
/// ```
///
/// of it, with σ the axle's brake share, β its share of the lateral force and of the static
/// weight (b/L front, a/L rear) and τ its load transfer per unit a_x (−h/L front, +h/L rear). The
/// speed-profile optimiser and the utilisation bound write the circle in this form: for a fixed
/// u it is a second-order cone in (a_x, a_y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxleCircle {
    /// Share of the braking force, σ.
    pub brake_share: f64,
    /// Share of the lateral force and of the static weight, β.
    pub load_share: f64,
    /// Normal load per unit mass gained per unit longitudinal acceleration, τ.
    pub transfer: f64,
}

impl AxleCircle {
    /// The (front, rear) circles of `vehicle`.
    pub fn of(vehicle: &Vehicle) -> [AxleCircle; 2] {
        let l = vehicle.wheelbase();
        let transfer = vehicle.cg_height / l;
        [
            AxleCircle {
                brake_share: vehicle.front_brake_share,
                load_share: vehicle.b / l,
                transfer: -transfer,
            },
            AxleCircle {
                brake_share: 1.0 - vehicle.front_brake_share,
                load_share: vehicle.a / l,
                transfer,
            },
        ]
    }

    /// Normal load per unit mass at longitudinal acceleration `longitudinal`, m/s²:
    /// g β + τ a_x.
    pub fn normal_load(&self, longitudinal: f64) -> f64 {
        GRAVITY * self.load_share + self.transfer * longitudinal
    }

    /// Utilisation of the circle on a road of friction `mu`; infinite if the axle is unloaded.
    pub fn utilization(&self, longitudinal: f64, lateral: f64, mu: f64) -> f64 {
        let load = self.normal_load(longitudinal);
        if load <= 0.0 {
            return f64::INFINITY;
        }
        let (x, y) = (self.brake_share * longitudinal, self.load_share * lateral);
        (x * x + y * y).sqrt() / (mu * load)
    }
}

/// Utilisation of the more loaded axle's circle ([`AxleCircle`]) at one planned acceleration.
pub fn worse_axle_utilization(
    circles: &[AxleCircle; 2],
    longitudinal: f64,
    lateral: f64,
    mu: f64,
) -> f64 {
    let [front, rear] = circles;
    front
        .utilization(longitudinal, lateral, mu)
        .max(rear.utilization(longitudinal, lateral, mu))
}

/// Peaks of a plan's acceleration demands and friction utilisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionReport {
    /// Friction coefficient the report was computed for.
    pub mu: f64,
    /// Peak of |a(t)| / (μ g) (eq. 20 for the whole vehicle).
    pub peak_utilization: f64,
    /// Peak of |a(t)|, m/s².
    pub peak_acceleration: f64,
    /// Time of the peak of |a(t)|, s.
    pub peak_acceleration_time: f64,
    /// Peak of |a_lat(t)|, m/s².
    pub peak_lateral_acceleration: f64,
    /// Time of the peak of |a_lat(t)|, s.
    pub peak_lateral_time: f64,
    /// Peak of |a_tan(t)|, m/s².
    pub peak_longitudinal_acceleration: f64,
    /// Peaks of each axle's utilisation with static loads (not necessarily simultaneous).
    pub peak_axle: AxleUtilization,
    /// Peaks of each axle's utilisation with the longitudinal load transfer
    /// ([`loaded_axle_utilization`]).
    pub peak_axle_loaded: AxleUtilization,
}

impl FrictionReport {
    /// Evaluates the report on `trajectory` for `vehicle` on a road of friction `mu`.
    pub fn of(trajectory: &Trajectory, vehicle: &Vehicle, mu: f64) -> Result<Self> {
        check_mu(mu)?;
        let [
            (peak_acceleration_time, peak_acceleration),
            (peak_lateral_time, peak_lateral_acceleration),
            (_, peak_longitudinal_acceleration),
            (_, front),
            (_, rear),
            (_, loaded_front),
            (_, loaded_rear),
        ] = trajectory.peaks(|s| {
            let (longitudinal, lateral) = (s.tangential_acceleration(), s.lateral_acceleration());
            let axle = static_axle_utilization(vehicle, longitudinal, lateral, mu);
            let loaded = loaded_axle_utilization(vehicle, longitudinal, lateral, mu);
            [
                s.acceleration_magnitude(),
                lateral.abs(),
                longitudinal.abs(),
                axle.front,
                axle.rear,
                loaded.front,
                loaded.rear,
            ]
        });
        Ok(FrictionReport {
            mu,
            peak_utilization: vehicle_utilization(peak_acceleration, mu),
            peak_acceleration,
            peak_acceleration_time,
            peak_lateral_acceleration,
            peak_lateral_time,
            peak_longitudinal_acceleration,
            peak_axle: AxleUtilization { front, rear },
            peak_axle_loaded: AxleUtilization {
                front: loaded_front,
                rear: loaded_rear,
            },
        })
    }

    /// Peak utilisation of the worse axle with the longitudinal load transfer.
    pub fn worse_axle_loaded(&self) -> f64 {
        self.peak_axle_loaded.front.max(self.peak_axle_loaded.rear)
    }

    /// True if the plan asks for more than the road can give: peak |a| > μ g, or the worse
    /// axle beyond its circle with the load transfer.
    pub fn exceeds_friction(&self) -> bool {
        self.peak_utilization > 1.0 || self.worse_axle_loaded() > 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proportional_braking_loads_both_axles_equally() {
        // With the brake share equal to the static load share, each axle's utilisation equals
        // the vehicle's |a| / (μ g).
        let v = Vehicle {
            front_brake_share: Vehicle::mkz().b / Vehicle::mkz().wheelbase(),
            ..Vehicle::mkz()
        };
        let u = static_axle_utilization(&v, -3.0, 4.0, 0.8);
        let whole = 5.0 / (0.8 * GRAVITY);
        assert!((u.front - whole).abs() < 1e-12 && (u.rear - whole).abs() < 1e-12);
        assert_eq!(axle_utilization(1.0, 0.0, 0.0, 1.0), f64::INFINITY);
        // Without a CG height there is no transfer; braking with it loads the front axle.
        let flat = Vehicle {
            cg_height: 1e-9,
            ..v
        };
        let l = loaded_axle_utilization(&flat, -3.0, 4.0, 0.8);
        assert!((l.front - u.front).abs() < 1e-9 && (l.rear - u.rear).abs() < 1e-9);
        let braking = loaded_axle_utilization(&v, -6.0, 0.0, 1.0);
        let still = static_axle_utilization(&v, -6.0, 0.0, 1.0);
        assert!(braking.front < still.front && braking.rear > still.rear);
        // The front share that loads both axles equally under straight braking is
        // (b + h |a_x| / g) / L.
        let ax = -6.0;
        let ideal = (v.b + v.cg_height * -ax / GRAVITY) / v.wheelbase();
        let even = loaded_axle_utilization(
            &Vehicle {
                front_brake_share: ideal,
                ..v
            },
            ax,
            0.0,
            1.0,
        );
        assert!((even.front - even.rear).abs() < 1e-12);
        let arg = |r: Result<f64>| r.unwrap_err().argument();
        assert_eq!(
            arg(axle_utilization_checked(f64::NAN, 0.0, 1.0, 1.0)),
            Some("fx")
        );
        assert_eq!(
            arg(axle_utilization_checked(0.0, 1e300, 1.0, 1.0)),
            Some("fy")
        );
        assert_eq!(
            arg(axle_utilization_checked(0.0, 0.0, 0.0, 1.0)),
            Some("fz")
        );
        assert_eq!(
            arg(axle_utilization_checked(0.0, 0.0, 1.0, 9.0)),
            Some("mu")
        );
        let mkz = Vehicle::mkz();
        let e = static_axle_utilization_checked(&mkz, f64::INFINITY, 0.0, 1.0).unwrap_err();
        assert_eq!(e.argument(), Some("longitudinal"));
        let e = static_axle_utilization_checked(&mkz, 0.0, f64::NAN, 1.0).unwrap_err();
        assert_eq!(e.argument(), Some("lateral"));
        let e = loaded_axle_utilization_checked(&mkz, f64::NAN, 0.0, 1.0).unwrap_err();
        assert_eq!(e.argument(), Some("longitudinal"));
        let e = loaded_axle_utilization_checked(&mkz, 0.0, 1e300, 1.0).unwrap_err();
        assert_eq!(e.argument(), Some("lateral"));
        let e = loaded_axle_utilization_checked(&mkz, 0.0, 0.0, 0.0).unwrap_err();
        assert_eq!(e.argument(), Some("mu"));
        assert!(check_mu(0.0).is_err() && check_mu(f64::NAN).is_err() && check_mu(3.0).is_err());
    }
}
