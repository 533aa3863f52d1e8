//! Longitudinal timing of a stop: eq. (11) and eq. (14), generalised to braking profiles that are
//! piecewise constant in distance (the two-segment profile of section 4.2).

use super::MAX_SPEED;
use super::waypoints::Waypoints;
use crate::error::{Domain, Error, Result, finite, non_negative, positive};

/// Relative tolerance (to v²) below which the discriminant of eq. (14) counts as zero: the last
/// waypoint of a stop lies exactly where the speed reaches zero, and rounding of a few ulp may put
/// it a hair before or beyond; the square root would amplify that to √ε in the arrival time.
const DISCRIMINANT_TOLERANCE: f64 = 1e-12;

fn check_speed(argument: &'static str, speed: f64) -> Result<f64> {
    positive(Domain::Planning, argument, speed)?;
    if speed > MAX_SPEED {
        return Err(Error::invalid(
            Domain::Planning,
            argument,
            format!("{speed} m/s is above the {MAX_SPEED} m/s limit"),
        ));
    }
    Ok(speed)
}

/// Eq. (11): the constant acceleration a = (v_f² − v_0²) / (2 Δx) that takes the vehicle from
/// `speed` to `final_speed` over `distance`; negative when braking.
pub fn constant_acceleration(speed: f64, distance: f64, final_speed: f64) -> Result<f64> {
    check_speed("speed", speed)?;
    positive(Domain::Planning, "distance", distance)?;
    non_negative(Domain::Planning, "final_speed", final_speed)?;
    if final_speed > MAX_SPEED {
        return Err(Error::invalid(
            Domain::Planning,
            "final_speed",
            format!("{final_speed} m/s is above the {MAX_SPEED} m/s limit"),
        ));
    }
    Ok((final_speed * final_speed - speed * speed) / (2.0 * distance))
}

/// Eq. (14): the time at which waypoint k is reached, starting at `speed` with constant
/// `acceleration`, from the cumulative chord distance d_k.
///
/// Solves ½ a t² + v₀ t − d = 0 in the cancellation-free form t = 2d / (v₀ + √(v₀² + 2ad)), which
/// is exact at a = 0 (t = d / v₀) and at the stopping point where the discriminant is zero
/// (t = 2d / v₀ = −v₀ / a). Fails if the vehicle stops before the last waypoint.
pub fn arrival_times(waypoints: &Waypoints, speed: f64, acceleration: f64) -> Result<Vec<f64>> {
    let profile = SpeedProfile::new(
        speed,
        vec![BrakingPhase {
            end_distance: waypoints.length(),
            acceleration: finite(Domain::Planning, "acceleration", acceleration)?,
        }],
    )?;
    profile.arrival_times(waypoints)
}

/// One phase of a braking profile: constant acceleration until `end_distance` along the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingPhase {
    /// Distance along the path at which the phase ends, m.
    pub end_distance: f64,
    /// Constant acceleration during the phase, m/s² (negative when braking).
    pub acceleration: f64,
}

/// A longitudinal profile: initial speed and consecutive constant-acceleration phases, each
/// ending at a distance along the path.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    initial_speed: f64,
    phases: Vec<BrakingPhase>,
}

/// State at the start of a phase.
#[derive(Debug, Clone, Copy)]
struct PhaseStart {
    distance: f64,
    time: f64,
    speed: f64,
}

impl SpeedProfile {
    /// A profile starting at `initial_speed` (> 0) with the given phases, whose end distances
    /// must increase strictly. Fails if the speed reaches zero before the end of a phase.
    pub fn new(initial_speed: f64, phases: Vec<BrakingPhase>) -> Result<Self> {
        check_speed("speed", initial_speed)?;
        if phases.is_empty() {
            return Err(Error::invalid(
                Domain::Planning,
                "phases",
                "a profile needs at least one phase",
            ));
        }
        let mut start = 0.0;
        for p in &phases {
            finite(Domain::Planning, "acceleration", p.acceleration)?;
            finite(Domain::Planning, "distance", p.end_distance)?;
            if p.end_distance <= start {
                return Err(Error::invalid(
                    Domain::Planning,
                    "distance",
                    format!(
                        "phase end distances must increase strictly from 0, got {} after {start}",
                        p.end_distance
                    ),
                ));
            }
            start = p.end_distance;
        }
        let profile = SpeedProfile {
            initial_speed,
            phases,
        };
        // Walk every phase once so that a profile that stops early is rejected here.
        profile.time_at(profile.length())?;
        Ok(profile)
    }

    /// The single-phase profile of eq. (11): brake at constant rate from `speed` to rest over
    /// `length`.
    pub fn constant_stop(speed: f64, length: f64) -> Result<Self> {
        let a = constant_acceleration(speed, length, 0.0)?;
        Self::new(
            speed,
            vec![BrakingPhase {
                end_distance: length,
                acceleration: a,
            }],
        )
    }

    /// Initial speed, m/s.
    pub fn initial_speed(&self) -> f64 {
        self.initial_speed
    }

    /// The phases.
    pub fn phases(&self) -> &[BrakingPhase] {
        &self.phases
    }

    /// Distance covered by the whole profile, m.
    pub fn length(&self) -> f64 {
        self.phases.last().map_or(0.0, |p| p.end_distance)
    }

    /// Walks the phases up to the one containing `distance`; returns it with its start state.
    fn locate(&self, distance: f64) -> Result<(BrakingPhase, PhaseStart)> {
        let mut start = PhaseStart {
            distance: 0.0,
            time: 0.0,
            speed: self.initial_speed,
        };
        let mut last = None;
        for p in &self.phases {
            last = Some(*p);
            if distance <= p.end_distance {
                break;
            }
            let span = p.end_distance - start.distance;
            let dt = phase_time(start.speed, p.acceleration, span)?;
            start = PhaseStart {
                distance: p.end_distance,
                time: start.time + dt,
                speed: phase_speed(start.speed, p.acceleration, span),
            };
        }
        last.map(|p| (p, start)).ok_or_else(|| {
            Error::invalid(
                Domain::Planning,
                "phases",
                "a profile needs at least one phase",
            )
        })
    }

    /// Time at which the profile reaches `distance` along the path (eq. 14 per phase), s.
    pub fn time_at(&self, distance: f64) -> Result<f64> {
        non_negative(Domain::Planning, "distance", distance)?;
        let (phase, start) = self.locate(distance)?;
        Ok(start.time + phase_time(start.speed, phase.acceleration, distance - start.distance)?)
    }

    /// Speed at `distance` along the path, m/s (v² = v₀² + 2aΔd per phase, clamped at zero).
    pub fn speed_at(&self, distance: f64) -> Result<f64> {
        non_negative(Domain::Planning, "distance", distance)?;
        let (phase, start) = self.locate(distance)?;
        Ok(phase_speed(
            start.speed,
            phase.acceleration,
            distance - start.distance,
        ))
    }

    /// Distance along the path covered at time `t` (clamped to [0, end of the profile]), m.
    pub fn distance_at_time(&self, t: f64) -> Result<f64> {
        let t = crate::error::finite(Domain::Planning, "time", t)?.max(0.0);
        let mut start = PhaseStart {
            distance: 0.0,
            time: 0.0,
            speed: self.initial_speed,
        };
        for p in &self.phases {
            let span = p.end_distance - start.distance;
            let dt = phase_time(start.speed, p.acceleration, span)?;
            if t <= start.time + dt {
                let tau = t - start.time;
                let d = start.speed * tau + 0.5 * p.acceleration * tau * tau;
                return Ok(start.distance + d.clamp(0.0, span));
            }
            start = PhaseStart {
                distance: p.end_distance,
                time: start.time + dt,
                speed: phase_speed(start.speed, p.acceleration, span),
            };
        }
        Ok(start.distance)
    }

    /// Arrival time at every waypoint from its cumulative chord distance (eq. 14).
    pub fn arrival_times(&self, waypoints: &Waypoints) -> Result<Vec<f64>> {
        let length = self.length();
        let total = waypoints.length();
        if (length - total).abs() > 1e-9 * total.max(1.0) {
            return Err(Error::invalid(
                Domain::Planning,
                "phases",
                format!("the profile covers {length} m but the path is {total} m long"),
            ));
        }
        let mut times = Vec::with_capacity(waypoints.len());
        for &d in waypoints.cumulative_distance() {
            times.push(self.time_at(d.min(length))?);
        }
        Ok(times)
    }
}

/// Speed after `span` metres at constant `acceleration` from `speed`.
fn phase_speed(speed: f64, acceleration: f64, span: f64) -> f64 {
    (speed * speed + 2.0 * acceleration * span).max(0.0).sqrt()
}

/// Time to cover `span` metres at constant `acceleration` from `speed` (eq. 14, stable form).
fn phase_time(speed: f64, acceleration: f64, span: f64) -> Result<f64> {
    if span <= 0.0 {
        return Ok(0.0);
    }
    let v2 = speed * speed;
    let mut disc = v2 + 2.0 * acceleration * span;
    if disc.abs() <= DISCRIMINANT_TOLERANCE * v2 {
        disc = 0.0;
    } else if disc < 0.0 {
        {
            let stop = v2 / (-2.0 * acceleration);
            return Err(Error::invalid(
                Domain::Planning,
                "acceleration",
                format!(
                    "{acceleration} m/s² from {speed} m/s stops the vehicle after {stop:.6} m, \
                     {:.6} m short of the waypoint",
                    span - stop
                ),
            ));
        }
    }
    let denominator = speed + disc.sqrt();
    if denominator <= 0.0 {
        return Err(Error::invalid(
            Domain::Planning,
            "speed",
            "the vehicle is at rest and does not accelerate: the waypoint is never reached",
        ));
    }
    Ok(2.0 * span / denominator)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn straight(n: usize, spacing: f64) -> Waypoints {
        Waypoints::from_xy(
            &(0..n)
                .map(|i| [i as f64 * spacing, 0.0])
                .collect::<Vec<_>>(),
        )
        .unwrap()
    }

    #[test]
    fn eq_11_is_negative_when_braking() {
        let a = constant_acceleration(15.0, 70.0, 0.0).unwrap();
        assert!((a - (-225.0 / 140.0)).abs() < 1e-15);
        assert!(constant_acceleration(10.0, 10.0, 20.0).unwrap() > 0.0);
        for (s, d, f) in [
            (0.0, 1.0, 0.0),
            (f64::NAN, 1.0, 0.0),
            (1.0, 0.0, 0.0),
            (1.0, 1.0, -1.0),
        ] {
            assert!(constant_acceleration(s, d, f).is_err());
        }
        assert_eq!(
            constant_acceleration(1e3, 1.0, 0.0).unwrap_err().argument(),
            Some("speed")
        );
    }

    #[test]
    fn eq_14_matches_closed_forms() {
        let w = straight(15, 5.0);
        // a = 0: t = d / v.
        let t = arrival_times(&w, 10.0, 0.0).unwrap();
        for (ti, d) in t.iter().zip(w.cumulative_distance()) {
            assert!((ti - d / 10.0).abs() < 1e-14);
        }
        // Stopping at the last waypoint: t_last = 2 L / v = -v / a.
        let a = constant_acceleration(15.0, w.length(), 0.0).unwrap();
        let t = arrival_times(&w, 15.0, a).unwrap();
        let last = *t.last().unwrap();
        assert!((last - 2.0 * 70.0 / 15.0).abs() < 1e-12, "{last}");
        assert!((last + 15.0 / a).abs() < 1e-12);
        // Braking harder than that stops short of the end.
        assert_eq!(
            arrival_times(&w, 15.0, 1.01 * a).unwrap_err().argument(),
            Some("acceleration")
        );
    }

    #[test]
    fn two_phase_profile_is_continuous_and_stops_at_the_end() {
        let p = SpeedProfile::new(
            20.0,
            vec![
                BrakingPhase {
                    end_distance: 20.0,
                    acceleration: -6.0,
                },
                BrakingPhase {
                    end_distance: 70.0,
                    acceleration: -(400.0 - 240.0) / 100.0,
                },
            ],
        )
        .unwrap();
        assert!((p.speed_at(20.0).unwrap() - 160f64.sqrt()).abs() < 1e-12);
        assert!(p.speed_at(70.0).unwrap() < 1e-6);
        let t1 = (20.0 - 160f64.sqrt()) / 6.0;
        assert!((p.time_at(20.0).unwrap() - t1).abs() < 1e-12);
        let t2 = 160f64.sqrt() / 1.6;
        let total = p.time_at(70.0).unwrap();
        assert!((total - (t1 + t2)).abs() < 1e-9, "{total} vs {}", t1 + t2);
    }

    proptest! {
        #[test]
        fn arrival_times_solve_eq_14(v0 in 0.5f64..60.0, spacing in 0.5f64..20.0, n in 2usize..40,
                                     frac in 0.0f64..1.0) {
            let w = straight(n, spacing);
            let l = w.length();
            // Any deceleration from 0 up to the one that stops exactly at the end.
            let a = frac * constant_acceleration(v0, l, 0.0).unwrap();
            let t = arrival_times(&w, v0, a).unwrap();
            for (ti, d) in t.iter().zip(w.cumulative_distance()) {
                let residual = 0.5 * a * ti * ti + v0 * ti - d;
                prop_assert!(residual.abs() <= 1e-9 * l.max(1.0), "residual {residual}");
            }
            prop_assert!(t.windows(2).all(|p| p[1] > p[0]));
        }
    }
}
