//! Friction estimator tests: the Fiala inversion against the forward tyre, the interval against
//! the true μ of the simulated vehicle (exact and perturbed parameters, braking and steering),
//! no guess far from the limit, and bad input.

use super::*;
use crate::planning::Point;
use crate::sim::plant::{Plant, PlantInput, PlantState};
use crate::sim::tire::{TireModel, fiala_lateral_force};
use crate::sim::{PlantParameters, Table3};
use proptest::prelude::*;

const DT: f64 = 0.002;

/// Exact knowledge of the vehicle: no parameter box.
fn exact() -> FrictionEstimatorConfig {
    FrictionEstimatorConfig {
        cg_uncertainty: 0.0,
        stiffness_uncertainty: 0.0,
        brake_efficiency_uncertainty: 0.0,
        mass_uncertainty: 0.0,
        ..FrictionEstimatorConfig::default()
    }
}

/// Drives `params` at `speed` with a road-wheel angle ramping to `peak_steer` over 2 s and a
/// constant wheel torque, feeding exact readings to an estimator for `vehicle` with `config`.
/// Returns the estimates and the largest true utilisation seen.
fn drive(
    params: PlantParameters,
    vehicle: Vehicle,
    config: FrictionEstimatorConfig,
    speed: f64,
    peak_steer: f64,
    wheel_torque: f64,
) -> (Vec<FrictionEstimate>, f64) {
    let mut plant = Plant::new(params, &PlantState::moving(Point::zeros(), 0.0, speed)).unwrap();
    let mut estimator = FrictionEstimator::new(vehicle, config).unwrap();
    let (mut estimates, mut peak) = (Vec::new(), 0.0f64);
    for k in 0..(2.5 / DT) as usize {
        let t = k as f64 * DT;
        let s = *plant.state();
        if s.stopped || s.vx < 6.0 {
            break;
        }
        let forces = plant.forces();
        peak = peak
            .max(forces.front.utilization)
            .max(forces.rear.utilization);
        let (ax, ay) = plant.specific_force();
        let reading = FrictionReading {
            time: t,
            speed: s.vx,
            yaw_rate: s.yaw_rate,
            steering_angle: s.steering_angle,
            longitudinal_acceleration: ax,
            lateral_acceleration: ay,
            wheel_torque: s.wheel_torque,
        };
        estimates.push(estimator.update(&reading).unwrap());
        let steer = peak_steer * (t / 2.0).min(1.0);
        plant
            .step(
                DT,
                &PlantInput {
                    steering_angle: steer,
                    wheel_torque,
                },
            )
            .unwrap();
    }
    (estimates, peak)
}

/// The drive-by-wire plant (Fiala tyres, lagging actuators: the road-wheel angle is
/// continuous, as on the car) on a road of `mu`.
fn fiala(mu: f64) -> PlantParameters {
    PlantParameters {
        mu,
        ..PlantParameters::dbw(Vehicle::mkz())
    }
}

#[test]
fn the_peak_force_inverts_fialas_curve() {
    // Forward: F(α) for F_max and C; inverse: F_max from F and C|α| (the regression values of
    // the brush model's normalised form 1 − (1 − u/3)³).
    for fy_max in [500.0, 4000.0, 9000.0] {
        for c in [60_000.0, 120_000.0, 200_000.0] {
            for fraction in [0.05, 0.3, 0.6, 0.9, 0.999] {
                let alpha = fraction * 3.0 * fy_max / c;
                let force = fiala_lateral_force(alpha, c, fy_max).abs();
                let linear = c * alpha;
                let peak = fiala_peak_force(force, linear, force / linear);
                assert!(
                    (peak / fy_max - 1.0).abs() < 1e-9,
                    "F_max {fy_max}, C {c}, α {alpha}: got {peak}"
                );
            }
        }
    }
    // Sliding: the force is the peak.
    assert_eq!(fiala_peak_force(3000.0, 12_000.0, 0.25), 3000.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn inversion_recovers_any_peak(fy_max in 100.0..20_000.0f64, c in 10_000.0..400_000.0f64,
                                   fraction in 0.01..0.999f64) {
        let alpha = fraction * 3.0 * fy_max / c;
        let force = fiala_lateral_force(alpha, c, fy_max).abs();
        let peak = fiala_peak_force(force, c * alpha, force / (c * alpha));
        prop_assert!((peak / fy_max - 1.0).abs() < 1e-7);
    }

    /// With the vehicle known exactly and exact readings, the interval always holds the road's
    /// μ, whatever the road, the steering and the braking.
    #[test]
    fn the_interval_holds_the_true_mu(mu in 0.3..1.0f64, steer in 0.01..0.12f64,
                                      brake in 0.0..2000.0f64) {
        let (estimates, _) = drive(fiala(mu), Vehicle::mkz(), exact(), 15.0, steer, -brake);
        for e in &estimates {
            // A locked axle transmits μ F_z, not its brake share: the lower bound can then
            // exceed μ by up to 2 % (measured: 0.006 at μ 0.3).
            prop_assert!(e.lower <= 1.02 * mu, "lower {} above μ {mu}", e.lower);
            if let Some(upper) = e.upper {
                prop_assert!(upper >= mu - 2e-3, "upper {upper} below μ {mu}");
            }
        }
    }
}

#[test]
fn near_the_limit_the_estimate_finds_mu() {
    // A steering ramp that takes the tyres to their limit: within ±0.05 with exact parameters.
    for mu in [0.3, 0.5, 0.8, 1.0] {
        let (estimates, peak) = drive(fiala(mu), Vehicle::mkz(), exact(), 15.0, 0.3, 0.0);
        assert!(peak > 0.95, "μ {mu}: the ramp reached only {peak}");
        let last = estimates.last().copied().unwrap_or_default();
        let estimate = last.estimate.unwrap_or(f64::NAN);
        assert!((estimate - mu).abs() < 0.05, "μ {mu}: {last:?}");
    }
}

#[test]
fn far_from_the_limit_it_says_nothing() {
    // 0.2 of the circle on a dry road, and any manoeuvre on the paper's linear tyre (which has
    // no limit): no upper bound, no estimate, only the force seen.
    let (estimates, peak) = drive(fiala(1.0), Vehicle::mkz(), exact(), 15.0, 0.005, 0.0);
    assert!(peak < 0.3);
    let last = estimates.last().copied().unwrap_or_default();
    assert_eq!((last.upper, last.estimate), (None, None), "{last:?}");
    assert!(last.lower > 0.01 && last.lower < 0.3, "{last:?}");
    let linear = PlantParameters::nominal(Vehicle::mkz());
    let (estimates, _) = drive(linear, Vehicle::mkz(), exact(), 15.0, 0.1, -1500.0);
    assert!(
        estimates
            .iter()
            .all(|e| e.upper.is_none() && e.estimate.is_none())
    );
}

#[test]
fn the_parameter_box_covers_table_3_vehicles() {
    // Vehicles drawn from Table 3, the estimator knowing only the nominal one: with the default
    // box (2σ) the interval holds μ for the draws inside the box.
    let table = Table3::default();
    let nominal = Vehicle::mkz();
    let config = FrictionEstimatorConfig::default();
    let mut checked = 0;
    for trial in 0..40 {
        let mut rng = crate::sim::trial_rng(7, trial, crate::sim::Stream::Parameters);
        let drawn = table
            .sample(&PlantParameters::nominal(nominal), &mut rng)
            .unwrap();
        let v = drawn.vehicle;
        let inside = (v.a - nominal.a).abs() <= config.cg_uncertainty
            && (v.b - nominal.b).abs() <= config.cg_uncertainty
            && v.c_af >= (1.0 - config.stiffness_uncertainty) * nominal.c_af
            && v.c_ar >= (1.0 - config.stiffness_uncertainty) * nominal.c_ar;
        if !inside {
            continue;
        }
        checked += 1;
        let params = PlantParameters {
            tire: TireModel::Fiala,
            mu: 0.6,
            ..drawn
        };
        let (estimates, _) = drive(params, nominal, config, 15.0, 0.08, -800.0);
        for e in &estimates {
            assert!(e.lower <= 0.6 + 0.02, "trial {trial}: {e:?}");
            assert!(
                e.upper.is_none_or(|u| u >= 0.6 - 0.02),
                "trial {trial}: {e:?}"
            );
        }
    }
    assert!(checked >= 30, "only {checked} draws inside the box");
}

#[test]
fn bad_readings_and_settings_are_named() {
    let mut e = FrictionEstimator::new(Vehicle::mkz(), FrictionEstimatorConfig::default()).unwrap();
    let good = FrictionReading {
        time: 0.0,
        speed: 10.0,
        ..FrictionReading::default()
    };
    e.update(&good).unwrap();
    let before = e.estimate();
    for (name, reading) in [
        (
            "speed",
            FrictionReading {
                speed: f64::NAN,
                time: 0.1,
                ..good
            },
        ),
        (
            "lateral_acceleration",
            FrictionReading {
                lateral_acceleration: f64::INFINITY,
                time: 0.1,
                ..good
            },
        ),
        ("time", FrictionReading { time: 0.0, ..good }),
        (
            "wheel_torque",
            FrictionReading {
                wheel_torque: f64::NAN,
                time: 0.1,
                ..good
            },
        ),
    ] {
        let err = e.update(&reading).unwrap_err();
        assert_eq!(err.argument(), Some(name), "{err}");
    }
    assert_eq!(e.estimate(), before);
    for (name, config) in [
        (
            "cg_uncertainty",
            FrictionEstimatorConfig {
                cg_uncertainty: 2.0,
                ..exact()
            },
        ),
        (
            "stiffness_uncertainty",
            FrictionEstimatorConfig {
                stiffness_uncertainty: 1.0,
                ..exact()
            },
        ),
        (
            "filter_time_constant",
            FrictionEstimatorConfig {
                filter_time_constant: 0.0,
                ..exact()
            },
        ),
        (
            "evidence_window",
            FrictionEstimatorConfig {
                evidence_window: f64::NAN,
                ..exact()
            },
        ),
        (
            "min_speed",
            FrictionEstimatorConfig {
                min_speed: -1.0,
                ..exact()
            },
        ),
        (
            "estimate_width",
            FrictionEstimatorConfig {
                estimate_width: 0.0,
                ..exact()
            },
        ),
        (
            "brake_efficiency_uncertainty",
            FrictionEstimatorConfig {
                brake_efficiency_uncertainty: 0.9,
                ..exact()
            },
        ),
        (
            "min_lateral_utilization",
            FrictionEstimatorConfig {
                min_lateral_utilization: -0.1,
                ..exact()
            },
        ),
        (
            "ratio_uncertainty",
            FrictionEstimatorConfig {
                ratio_uncertainty: f64::NAN,
                ..exact()
            },
        ),
    ] {
        let err = FrictionEstimator::new(Vehicle::mkz(), config).unwrap_err();
        assert_eq!(err.argument(), Some(name), "{err}");
    }
    let err = FrictionEstimator::new(Vehicle::mkz(), exact())
        .unwrap()
        .with_lateral_velocity(f64::NAN)
        .unwrap_err();
    assert_eq!(err.argument(), Some("lateral_velocity"));
}

#[test]
fn hard_braking_on_a_slippery_road_finds_mu() {
    // Straight, the brakes asking more than the road gives: the longitudinal deficit alone
    // bounds μ from above (no lateral force at all), within 0.03 with exact parameters; with
    // the default box (η ± 0.1) the interval holds μ (at μ 0.4 the deficit, 11 % of the
    // demand, is within η's box: no upper bound).
    for mu in [0.2, 0.3, 0.4] {
        let (estimates, peak) = drive(fiala(mu), Vehicle::mkz(), exact(), 15.0, 0.0, -3000.0);
        assert!(peak > 0.99, "μ {mu}: {peak}");
        let last = estimates.last().copied().unwrap_or_default();
        let estimate = last.estimate.unwrap_or(f64::NAN);
        assert!((estimate - mu).abs() < 0.03, "μ {mu}: {last:?}");
        let config = FrictionEstimatorConfig::default();
        let (estimates, _) = drive(fiala(mu), Vehicle::mkz(), config, 15.0, 0.0, -3000.0);
        let last = estimates.last().copied().unwrap_or_default();
        assert!(
            last.lower <= 1.02 * mu && last.upper.is_none_or(|u| u >= mu),
            "{last:?}"
        );
        assert_eq!(last.upper.is_some(), mu < 0.35, "μ {mu}: {last:?}");
    }
    // Braking within the road's grip says nothing from above.
    let (estimates, peak) = drive(fiala(1.0), Vehicle::mkz(), exact(), 15.0, 0.0, -2000.0);
    assert!(peak < 0.5);
    assert!(estimates.iter().all(|e| e.upper.is_none()));
}
