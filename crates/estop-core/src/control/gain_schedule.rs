//! Gain scheduling of the LQR over speed (the paper's future work, section 3.3).
//!
//! A(v) changes with the speed, so the gain of eq. (15) does too. Solving the CARE in the control
//! loop is too slow for the Pi (≈ 0.4 ms for scipy on x86), so K is precomputed on a speed grid
//! and interpolated by **cubic Hermite interpolation with exact slopes**: at each grid speed the
//! derivative dK/dv comes from differentiating the CARE,
//!
//! ```text
//!     A_cᵀ Ṗ + Ṗ A_c = −(ȦᵀP + P Ȧ),    K̇ = R⁻¹ B₁ᵀ Ṗ,    A_c = A − B₁K,
//! ```
//!
//! (B₁ and Q do not depend on v; Ȧ = dA/dv from Table 2), one Lyapunov solve per node. The
//! interpolation error is then O(h⁴): with the default grid (geometric, so denser at low speed
//! where the 1/v terms make K change fastest) it is below 10⁻³ relative for the MKZ, well inside
//! the 1 % the controller needs (see the tests).
//!
//! # Outside the grid
//!
//! * Below the lowest grid speed (default 0.5 m/s) the gain is held at K(v_min). A(v) has 1/v
//!   terms that grow without bound as v → 0 while the vehicle's lateral motion vanishes, so a
//!   gain designed there would be meaningless; the held gain is a well-damped design for the
//!   slowest speed at which steering still moves the vehicle sideways. The controller in
//!   addition holds the steering still below its `steering_hold_speed` (see
//!   [`super::controller::ControllerConfig`]).
//! * Above the highest grid speed the gain is held at K(v_max).
//! * A NaN speed gets K(v_min) (the controller never passes one: it rejects the measurement).

use std::sync::Arc;

use super::lqr::{Gain, LqrWeights, lqr_design};
use super::path_model::{PathModel, check_speed};
use super::riccati::solve_lyapunov;
use crate::error::{Domain, Error, Result};
use crate::vehicle::Vehicle;
use nalgebra::Matrix4;

/// Lowest speed of the default grid, m/s.
pub const DEFAULT_MIN_SPEED: f64 = 0.5;
/// Highest speed of the default grid, m/s.
pub const DEFAULT_MAX_SPEED: f64 = 40.0;
/// Number of speeds of the default grid (geometric from 0.5 to 40 m/s).
pub const DEFAULT_GRID_SIZE: usize = 24;

/// One grid node: the gain and its exact slope.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    speed: f64,
    gain: Gain,
    slope: Gain,
}

#[derive(Debug, PartialEq)]
struct Table {
    nodes: Vec<Node>,
    weights: LqrWeights,
    vehicle: Vehicle,
}

/// LQR gains precomputed over a speed grid, interpolated in [`GainSchedule::gain`].
///
/// Cloning is cheap (the table is shared behind an `Arc`), and [`GainSchedule::gain`] neither
/// allocates nor panics.
#[derive(Debug, Clone, PartialEq)]
pub struct GainSchedule {
    table: Arc<Table>,
}

/// The default speed grid: [`DEFAULT_GRID_SIZE`] speeds spaced geometrically from
/// [`DEFAULT_MIN_SPEED`] to [`DEFAULT_MAX_SPEED`] (ratio ≈ 1.21 between neighbours).
pub fn default_speeds() -> Vec<f64> {
    let n = DEFAULT_GRID_SIZE;
    let ratio = (DEFAULT_MAX_SPEED / DEFAULT_MIN_SPEED).ln() / (n - 1) as f64;
    (0..n)
        .map(|i| match i {
            0 => DEFAULT_MIN_SPEED,
            _ if i == n - 1 => DEFAULT_MAX_SPEED,
            _ => DEFAULT_MIN_SPEED * (ratio * i as f64).exp(),
        })
        .collect()
}

impl GainSchedule {
    /// Designs the LQR of eq. (15) with weights `q`, `r` at every speed of `speeds` (m/s, at
    /// least two, strictly increasing, each in (0, 100]).
    pub fn new(vehicle: &Vehicle, speeds: &[f64], q: Matrix4<f64>, r: f64) -> Result<Self> {
        Self::with_weights(vehicle, speeds, &LqrWeights::new(q, r)?)
    }

    /// As [`GainSchedule::new`] with the weights as one value.
    pub fn with_weights(vehicle: &Vehicle, speeds: &[f64], weights: &LqrWeights) -> Result<Self> {
        vehicle.validate()?;
        weights.validate()?;
        if speeds.len() < 2 {
            return Err(Error::invalid(
                Domain::Control,
                "speeds",
                format!("need at least two speeds, got {}", speeds.len()),
            ));
        }
        for (i, &s) in speeds.iter().enumerate() {
            check_speed(Domain::Control, "speeds", s).map_err(|_| {
                Error::invalid(
                    Domain::Control,
                    "speeds",
                    format!("speed {i} must be finite, > 0 and <= 100 m/s, got {s}"),
                )
            })?;
        }
        for (i, w) in speeds.windows(2).enumerate() {
            if let [a, b] = w
                && b <= a
            {
                return Err(Error::invalid(
                    Domain::Control,
                    "speeds",
                    format!(
                        "must be strictly increasing; speed {} = {b} follows {a}",
                        i + 1
                    ),
                ));
            }
        }
        let mut nodes = Vec::with_capacity(speeds.len());
        for &speed in speeds {
            let design = lqr_design(vehicle, speed, weights)?;
            let b1 = design.model.steering_input();
            let closed = design.model.a - b1 * design.gain;
            let a_dot = PathModel::a_speed_derivative(vehicle, speed);
            let p = design.care.p;
            let rhs = a_dot.transpose() * p + p * a_dot;
            let Some(p_dot) = solve_lyapunov(&closed, &rhs) else {
                return Err(Error::solver(
                    Domain::Control,
                    "gain schedule slope (Lyapunov)",
                    format!("singular Lyapunov equation at {speed} m/s"),
                ));
            };
            let slope = (b1.transpose() * p_dot) / weights.r;
            nodes.push(Node {
                speed,
                gain: design.gain,
                slope,
            });
        }
        Ok(GainSchedule {
            table: Arc::new(Table {
                nodes,
                weights: *weights,
                vehicle: *vehicle,
            }),
        })
    }

    /// The MKZ schedule: [`Vehicle::mkz`], [`LqrWeights::mkz`] and [`default_speeds`].
    pub fn mkz() -> Result<Self> {
        Self::with_weights(&Vehicle::mkz(), &default_speeds(), &LqrWeights::mkz())
    }

    /// The default grid and weights for another vehicle.
    pub fn for_vehicle(vehicle: &Vehicle) -> Result<Self> {
        Self::with_weights(vehicle, &default_speeds(), &LqrWeights::mkz())
    }

    /// The interpolated gain at `speed` (held at the ends of the grid; see the module
    /// documentation).
    pub fn gain(&self, speed: f64) -> Gain {
        let nodes = self.table.nodes.as_slice();
        let (Some(first), Some(last)) = (nodes.first(), nodes.last()) else {
            // Unreachable: `new` requires at least two speeds.
            return Gain::zeros();
        };
        if speed.is_nan() || speed <= first.speed {
            return first.gain;
        }
        if speed >= last.speed {
            return last.gain;
        }
        // First node with speed > `speed`; it exists and is not the first (checked above).
        let upper = nodes.partition_point(|n| n.speed <= speed);
        let (Some(n0), Some(n1)) = (nodes.get(upper.wrapping_sub(1)), nodes.get(upper)) else {
            return first.gain;
        };
        hermite(n0, n1, speed)
    }

    /// The grid speeds, m/s.
    pub fn speeds(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.table.nodes.iter().map(|n| n.speed)
    }

    /// The gains at the grid speeds (exact LQR designs).
    pub fn gains(&self) -> impl ExactSizeIterator<Item = Gain> + '_ {
        self.table.nodes.iter().map(|n| n.gain)
    }

    /// Lowest grid speed, m/s (the low-speed clamp).
    pub fn min_speed(&self) -> f64 {
        self.table.nodes.first().map_or(0.0, |n| n.speed)
    }

    /// Highest grid speed, m/s.
    pub fn max_speed(&self) -> f64 {
        self.table.nodes.last().map_or(0.0, |n| n.speed)
    }

    /// The weights the schedule was designed with.
    pub fn weights(&self) -> &LqrWeights {
        &self.table.weights
    }

    /// The vehicle the schedule was designed for.
    pub fn vehicle(&self) -> &Vehicle {
        &self.table.vehicle
    }
}

/// Cubic Hermite interpolation between two nodes with their slopes.
fn hermite(n0: &Node, n1: &Node, speed: f64) -> Gain {
    let h = n1.speed - n0.speed;
    let t = (speed - n0.speed) / h;
    let t2 = t * t;
    let t3 = t2 * t;
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + t;
    let h01 = -2.0 * t3 + 3.0 * t2;
    let h11 = t3 - t2;
    n0.gain * h00 + n0.slope * (h10 * h) + n1.gain * h01 + n1.slope * (h11 * h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::lqr::lqr_gain;
    use proptest::prelude::*;

    /// Worst relative error ‖K_interp − K‖/‖K‖ over a fine sweep, and per component relative
    /// to that component's magnitude.
    fn worst_errors(schedule: &GainSchedule, samples: usize) -> (f64, f64) {
        worst_errors_floored(schedule, samples, 0.0)
    }

    /// As [`worst_errors`], each component's error relative to max(|kᵢ|, `floor`·‖K‖): a gain
    /// component crossing zero (k₄ does, near 25 m/s, for some weights) has no meaningful
    /// relative error of its own.
    fn worst_errors_floored(schedule: &GainSchedule, samples: usize, floor: f64) -> (f64, f64) {
        let v = *schedule.vehicle();
        let (lo, hi) = (schedule.min_speed(), schedule.max_speed());
        let mut worst = (0.0f64, 0.0f64);
        for k in 0..=samples {
            // Geometric sweep, offset so it does not only hit nodes.
            let s = lo * (hi / lo).powf((k as f64 + 0.37) / (samples as f64 + 1.0));
            let exact = lqr_gain(&v, s, schedule.weights()).unwrap();
            let interp = schedule.gain(s);
            worst.0 = worst.0.max((interp - exact).norm() / exact.norm());
            for i in 0..4 {
                let scale = exact[i].abs().max(floor * exact.norm());
                if scale > 0.0 {
                    worst.1 = worst.1.max(((interp[i] - exact[i]) / scale).abs());
                }
            }
        }
        worst
    }

    #[test]
    fn mkz_interpolation_within_one_percent() {
        let schedule = GainSchedule::mkz().unwrap();
        let (norm, component) = worst_errors(&schedule, 400);
        assert!(norm < 1e-3, "norm-wise error {norm}");
        assert!(component < 1e-2, "component-wise error {component}");
        // At the nodes the schedule is exact.
        let v = Vehicle::mkz();
        for (s, k) in schedule.speeds().zip(schedule.gains()) {
            assert_eq!(schedule.gain(s), k);
            assert!((lqr_gain(&v, s, &LqrWeights::mkz()).unwrap() - k).norm() < 1e-12 * k.norm());
        }
    }

    #[test]
    fn slopes_match_finite_differences() {
        let v = Vehicle::mkz();
        let schedule = GainSchedule::mkz().unwrap();
        for node in schedule.table.nodes.iter().skip(1).take(20) {
            let h = 1e-4 * node.speed;
            let w = LqrWeights::mkz();
            let fd = (lqr_gain(&v, node.speed + h, &w).unwrap()
                - lqr_gain(&v, node.speed - h, &w).unwrap())
                / (2.0 * h);
            assert!(
                (fd - node.slope).norm() < 1e-5 * node.slope.norm().max(1e-6),
                "{} {fd} {}",
                node.speed,
                node.slope
            );
        }
    }

    #[test]
    fn clamps_and_rejects() {
        let s = GainSchedule::mkz().unwrap();
        assert_eq!(s.gain(0.0), s.gain(0.5));
        assert_eq!(s.gain(-3.0), s.gain(0.5));
        assert_eq!(s.gain(f64::NAN), s.gain(0.5));
        assert_eq!(s.gain(99.0), s.gain(40.0));
        assert_eq!(s.gain(f64::INFINITY), s.gain(40.0));
        let v = Vehicle::mkz();
        let (q, r) = (Matrix4::identity(), 1.0);
        for bad in [
            vec![1.0],
            vec![1.0, 1.0],
            vec![2.0, 1.0],
            vec![0.0, 1.0],
            vec![1.0, f64::NAN],
        ] {
            assert_eq!(
                GainSchedule::new(&v, &bad, q, r).unwrap_err().argument(),
                Some("speeds"),
                "{bad:?}"
            );
        }
        assert_eq!(
            GainSchedule::new(&v, &[1.0, 2.0], q, 0.0)
                .unwrap_err()
                .argument(),
            Some("r")
        );
        // Cloning shares the table.
        let c = s.clone();
        assert!(Arc::ptr_eq(&c.table, &s.table));
    }

    proptest! {
        #![proptest_config(estop_test_support::config(24))]

        /// Other weights on the default grid: inside 1 % of ‖K‖, and each component inside 1 %
        /// of itself unless it is within 1 % of ‖K‖ of zero (there, inside 1 % of ‖K‖).
        #[test]
        fn other_weights_interpolate(q1 in 0.1f64..100.0, q3 in 0.1f64..100.0, r in 0.1f64..10.0) {
            let v = Vehicle::mkz();
            let q = Matrix4::from_diagonal(&nalgebra::Vector4::new(q1, 0.0, q3, 0.0));
            let schedule = GainSchedule::new(&v, &default_speeds(), q, r).unwrap();
            let (norm, component) = worst_errors_floored(&schedule, 60, 1e-2);
            prop_assert!(norm < 1e-2 && component < 1e-2, "{} {}", norm, component);
        }
    }

    /// A case the property found: k₄ crosses zero near 24.8 m/s (k₄ ≈ −1e-4 against ‖K‖ ≈ 16.6),
    /// where its own relative error is 2 % but its absolute error 2e-6.
    #[test]
    fn a_gain_component_crossing_zero_is_judged_against_the_gain() {
        let v = Vehicle::mkz();
        let q = Matrix4::from_diagonal(&nalgebra::Vector4::new(70.228, 0.0, 76.768, 0.0));
        let schedule = GainSchedule::new(&v, &default_speeds(), q, 0.3515).unwrap();
        let (norm, component) = worst_errors_floored(&schedule, 60, 1e-2);
        assert!(norm < 1e-2 && component < 1e-2, "{norm} {component}");
    }
}
