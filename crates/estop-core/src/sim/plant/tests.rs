//! Plant tests: closed forms (steady-state yaw-rate gain, understeer gradient, braking distance
//! with and without lag, friction-limited braking), stop condition, energy, integration
//! convergence, and properties for bounded inputs.

use super::*;
use crate::sim::actuator::ActuatorSettings;
use crate::sim::parameters::{Integration, Stream, Table3, trial_rng};
use crate::{GRAVITY, Vehicle};
use approx::assert_relative_eq;
use proptest::prelude::*;

const DT: f64 = 0.002;

fn plant(params: PlantParameters, speed: f64) -> Plant {
    Plant::new(params, &PlantState::moving(Point::zeros(), 0.0, speed)).unwrap()
}

/// Torque that holds v_x at `speed`: cancels v_y r and corrects the error in 0.2 s.
fn speed_hold(p: &Plant, speed: f64) -> f64 {
    let s = p.state();
    let v = &p.parameters().vehicle;
    v.m * v.wheel_radius * (-s.vy * s.yaw_rate + (speed - s.vx) / 0.2)
}

fn steady_turn(params: PlantParameters, speed: f64, delta: f64) -> Plant {
    let mut p = plant(params, speed);
    for _ in 0..(4.0 / DT) as usize {
        let torque = speed_hold(&p, speed);
        p.step(
            DT,
            &PlantInput {
                steering_angle: delta,
                wheel_torque: torque,
            },
        )
        .unwrap();
    }
    p
}

#[test]
fn steady_state_yaw_rate_gain_and_understeer_gradient() {
    let params = PlantParameters {
        steering: ActuatorSettings::IDEAL,
        ..PlantParameters::default()
    };
    let v = params.vehicle;
    let (l, k_us) = (v.wheelbase(), v.understeer_gradient());
    // The closed forms are those of the paper's small-angle eq. (1-4); the plant rotates the
    // front forces and slip by δ, which changes them by O(δ²) = 10⁻⁶ here: 10⁻⁵ tolerances.
    let delta = 0.001;
    for speed in [5.0, 10.0, 15.0, 20.0, 25.0] {
        let p = steady_turn(params, speed, delta);
        let s = p.state();
        // Closed form of eq. (1-4): ψ̇/δ = v / (L + K_us v²).
        let gain = s.vx / (l + k_us * s.vx * s.vx);
        assert_relative_eq!(s.yaw_rate / delta, gain, max_relative = 1e-5);
        // δ = L/R + K_us a_y with R = v/ψ̇ and a_y = v ψ̇.
        let k = (delta - l * s.yaw_rate / s.vx) / (s.vx * s.yaw_rate);
        assert_relative_eq!(k, k_us, max_relative = 1e-4);
        // Steady-state lateral velocity of the linear model: v_y = r (b − a m v² / (C_αr L)).
        let vy = s.yaw_rate * (v.b - v.a * v.m * s.vx * s.vx / (v.c_ar * l));
        assert_relative_eq!(s.vy, vy, max_relative = 1e-5);
        // The reported forces are the linear tyre's and balance the centripetal force.
        let f = p.forces();
        assert_relative_eq!(
            f.front.fy,
            -v.c_af * f.front.slip_angle,
            max_relative = 1e-12
        );
        assert_relative_eq!(
            f.front.fy + f.rear.fy,
            v.m * s.vx * s.yaw_rate,
            max_relative = 1e-5
        );
    }
}

/// Speed, distance and time of a straight stop under a constant torque command.
fn straight_stop(params: PlantParameters, speed: f64, torque: f64, dt: f64) -> (Plant, usize) {
    let mut p = plant(params, speed);
    let input = PlantInput {
        steering_angle: 0.0,
        wheel_torque: torque,
    };
    let mut steps = 0;
    while !p.is_stopped() {
        p.step(dt, &input).unwrap();
        steps += 1;
        assert!(steps < 100_000);
    }
    (p, steps)
}

#[test]
fn braking_distance_is_v_squared_over_2a() {
    for (eta, torque, tire) in [
        (1.0, -3000.0, TireModel::Linear),
        (0.85, -3000.0, TireModel::Linear),
        (0.85, -5000.0, TireModel::Fiala),
    ] {
        let params = PlantParameters {
            tire,
            ..PlantParameters::default()
        }
        .with_brake_efficiency(eta);
        let v = params.vehicle;
        let speed = 15.0;
        let (p, _) = straight_stop(params, speed, torque, DT);
        let a = eta * -torque / (v.wheel_radius * v.m);
        let s = p.state();
        assert_relative_eq!(s.position.x, speed * speed / (2.0 * a), max_relative = 1e-9);
        assert_relative_eq!(p.stop_time().unwrap(), speed / a, max_relative = 1e-9);
        assert_eq!((s.vx, s.vy, s.yaw_rate, s.position.y), (0.0, 0.0, 0.0, 0.0));
    }
}

#[test]
fn friction_limited_braking_decelerates_at_mu_g() {
    // Both axles locked: Σ μ F_z = μ m g whatever the load transfer.
    let mu = 0.3;
    let params = PlantParameters {
        mu,
        tire: TireModel::Fiala,
        ..PlantParameters::default()
    };
    let (p, _) = straight_stop(params, 15.0, -10_000.0, DT);
    let a = mu * GRAVITY;
    assert_relative_eq!(p.state().position.x, 225.0 / (2.0 * a), max_relative = 1e-9);
    // The linear tyre transmits the whole demand.
    let linear = PlantParameters {
        mu,
        ..PlantParameters::default()
    };
    let (q, _) = straight_stop(linear, 15.0, -10_000.0, DT);
    assert!(q.state().position.x < 0.5 * p.state().position.x);
}

#[test]
fn braking_distance_with_a_lagging_brake() {
    // a(t) = a (1 − e^(−t/T)): v(t) = v0 − a (t − T (1 − e^(−t/T))); stop where v = 0.
    let t_c = 0.15;
    let params = PlantParameters {
        torque: ActuatorSettings {
            time_constant: t_c,
            ..ActuatorSettings::IDEAL
        },
        ..PlantParameters::default()
    };
    let v = params.vehicle;
    let (speed, torque) = (15.0, -3000.0);
    let mut p = Plant::new(params, &PlantState::moving(Point::zeros(), 0.0, speed)).unwrap();
    let input = PlantInput {
        steering_angle: 0.0,
        wheel_torque: torque,
    };
    while !p.is_stopped() {
        p.step(DT, &input).unwrap();
    }
    let a = v.deceleration_from(-torque);
    let lag = |t: f64| t - t_c * (1.0 - (-t / t_c).exp());
    let mut t = speed / a + t_c;
    for _ in 0..50 {
        // Newton on a·lag(t) = v0; lag'(t) = 1 − e^(−t/T).
        t -= (a * lag(t) - speed) / (a * (1.0 - (-t / t_c).exp()));
    }
    let distance = speed * t - a * (t * t / 2.0 - t_c * t + t_c * t_c * (1.0 - (-t / t_c).exp()));
    assert_relative_eq!(p.stop_time().unwrap(), t, max_relative = 1e-9);
    assert_relative_eq!(p.state().position.x, distance, max_relative = 1e-9);
}

#[test]
fn one_locked_axle_is_solved_exactly() {
    // Rear-biased brakes on a slippery road: the rear locks, the front does not. The rear force
    // is −μ F_zr with F_zr = F_zr0 + (h/L)(F_xf + F_xr), solved in closed form.
    let mu = 0.3;
    let params = PlantParameters {
        mu,
        tire: TireModel::Fiala,
        vehicle: Vehicle {
            front_brake_share: 0.2,
            ..Vehicle::mkz()
        },
        ..PlantParameters::default()
    };
    let v = params.vehicle;
    let mut p = plant(params, 20.0);
    let torque = -2000.0;
    p.step(
        DT,
        &PlantInput {
            steering_angle: 0.0,
            wheel_torque: torque,
        },
    )
    .unwrap();
    let f = p.forces();
    let t = v.cg_height / v.wheelbase();
    let (fzf0, fzr0) = v.static_axle_loads();
    let eta = v.brake_efficiency;
    let demand_f = 0.2 * eta * torque / v.wheel_radius;
    let fxr = -mu * (fzr0 + t * demand_f) / (1.0 + mu * t);
    assert_relative_eq!(f.front.fx, demand_f, max_relative = 1e-12);
    assert_relative_eq!(f.rear.fx, fxr, max_relative = 1e-12);
    assert_relative_eq!(f.rear.fz, fzr0 + t * (demand_f + fxr), max_relative = 1e-12);
    assert_relative_eq!(
        f.front.fz,
        fzf0 - t * (demand_f + fxr),
        max_relative = 1e-12
    );
    assert_relative_eq!(f.rear.utilization, 1.0, max_relative = 1e-12);
    assert!(f.front.utilization < 1.0);
    // And the front alone: front-biased brakes.
    let params = PlantParameters {
        vehicle: Vehicle {
            front_brake_share: 0.95,
            ..Vehicle::mkz()
        },
        ..params
    };
    let mut p = plant(params, 20.0);
    p.step(
        DT,
        &PlantInput {
            steering_angle: 0.0,
            wheel_torque: -3000.0,
        },
    )
    .unwrap();
    let f = p.forces();
    let demand_r = 0.05 * eta * -3000.0 / v.wheel_radius;
    let fxf = -mu * (fzf0 - t * demand_r) / (1.0 - mu * t);
    assert_relative_eq!(f.front.fx, fxf, max_relative = 1e-12);
    assert_relative_eq!(f.rear.fx, demand_r, max_relative = 1e-12);
    assert_relative_eq!(f.front.utilization, 1.0, max_relative = 1e-12);
}

#[test]
fn load_transfer_under_braking() {
    let params = PlantParameters::default();
    let v = params.vehicle;
    let mut p = plant(params, 20.0);
    let torque = -4000.0;
    p.step(
        DT,
        &PlantInput {
            steering_angle: 0.0,
            wheel_torque: torque,
        },
    )
    .unwrap();
    let f = p.forces();
    let ax = -v.deceleration_from(-torque);
    let eta = v.brake_efficiency;
    let (fzf, fzr) = v.static_axle_loads();
    let moved = v.m * v.cg_height * ax / v.wheelbase();
    assert_relative_eq!(f.front.fz, fzf - moved, max_relative = 1e-12);
    assert_relative_eq!(f.rear.fz, fzr + moved, max_relative = 1e-12);
    assert_relative_eq!(
        f.front.fx,
        v.front_brake_share * eta * torque / v.wheel_radius,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        f.rear.fx,
        (1.0 - v.front_brake_share) * eta * torque / v.wheel_radius,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        f.front.utilization,
        f.front.fx.abs() / f.front.fz,
        max_relative = 1e-12
    );
}

#[test]
fn a_stopped_vehicle_stays_put_until_driven() {
    let params = PlantParameters::default();
    let (mut p, _) = straight_stop(params, 10.0, -3000.0, DT);
    let at_rest = *p.state();
    for torque in [-3000.0, 0.0, -1e5] {
        for _ in 0..100 {
            p.step(
                DT,
                &PlantInput {
                    steering_angle: 0.3,
                    wheel_torque: torque,
                },
            )
            .unwrap();
        }
        let s = p.state();
        assert!(s.stopped);
        assert_eq!(
            (s.position, s.heading, s.vx),
            (at_rest.position, at_rest.heading, 0.0)
        );
        assert_eq!(p.forces().front.fx, 0.0);
    }
    // A driving torque moves it off, forwards.
    for _ in 0..500 {
        p.step(
            DT,
            &PlantInput {
                steering_angle: 0.0,
                wheel_torque: 500.0,
            },
        )
        .unwrap();
    }
    assert!(!p.is_stopped() && p.state().vx > 0.0 && p.stop_time().is_none());
    assert!(p.state().position.x > at_rest.position.x);
}

#[test]
fn energy_never_grows_under_braking_and_the_vehicle_never_reverses() {
    // With δ = 0 the tyres and brakes only dissipate: dE/dt = v_x F_x − Σ C α² v_x ≤ 0.
    let params = PlantParameters::default();
    let v = params.vehicle;
    let initial = PlantState {
        vy: 0.4,
        yaw_rate: -0.2,
        ..PlantState::moving(Point::zeros(), 0.3, 12.0)
    };
    let mut p = Plant::new(params, &initial).unwrap();
    let mut energy = p.state().kinetic_energy(v.m, v.iz);
    let input = PlantInput {
        steering_angle: 0.0,
        wheel_torque: -2500.0,
    };
    while !p.is_stopped() {
        let s = *p.step(DT, &input).unwrap();
        let e = s.kinetic_energy(v.m, v.iz);
        assert!(e <= energy * (1.0 + 1e-12), "energy grew at t = {}", s.time);
        assert!(s.vx >= 0.0);
        energy = e;
    }
    assert_eq!(energy, 0.0);
}

#[test]
fn kinematic_regime_follows_the_steering_geometry() {
    // At 0.3 m/s the no-slip single track turns at ψ̇ = v tan δ / L with v_y = b ψ̇.
    let params = PlantParameters::default();
    let v = params.vehicle;
    let delta = 0.2;
    let mut p = plant(params, 0.3);
    for _ in 0..1000 {
        p.step(
            DT,
            &PlantInput {
                steering_angle: delta,
                wheel_torque: 0.0,
            },
        )
        .unwrap();
    }
    let s = p.state();
    let r = s.vx * delta.tan() / v.wheelbase();
    assert_relative_eq!(s.yaw_rate, r, max_relative = 1e-3);
    assert_relative_eq!(s.vy, v.b * r, max_relative = 1e-3);
    let f = p.forces();
    assert_eq!(f.front.slip_angle, 0.0);
    assert!(f.front.fy > 0.0 && f.rear.fy > 0.0, "{f:?}");
}

/// A lane-change-like steering and braking manoeuvre to a stop.
fn manoeuvre(params: PlantParameters, dt: f64) -> Vec<PlantState> {
    let mut p = plant(params, 15.0);
    let mut out = Vec::new();
    while !p.is_stopped() && p.state().time < 20.0 {
        let t = p.state().time;
        let input = PlantInput {
            steering_angle: 0.03 * (1.2 * t).sin() * (-0.2 * t).exp(),
            wheel_torque: -2500.0,
        };
        out.push(*p.step(dt, &input).unwrap());
    }
    out
}

#[test]
fn integration_converges_with_the_sub_step() {
    // One RK4 sub-step per 2 ms against twenty, for both tyres and both actuator settings.
    let vehicle = Vehicle::mkz();
    for (tire, steering) in [
        (TireModel::Linear, ActuatorSettings::IDEAL),
        (TireModel::Fiala, ActuatorSettings::IDEAL),
        (
            TireModel::Linear,
            ActuatorSettings::dbw_steering(vehicle.max_steering_rate),
        ),
    ] {
        let coarse = PlantParameters {
            tire,
            steering,
            ..PlantParameters::default()
        };
        let fine = PlantParameters {
            integration: Integration {
                max_substep: 1e-4,
                ..Integration::default()
            },
            ..coarse
        };
        let a = manoeuvre(coarse, DT);
        let b = manoeuvre(fine, DT);
        assert_eq!(a.len(), b.len());
        let (mut dp, mut dh) = (0.0f64, 0.0f64);
        for (x, y) in a.iter().zip(&b) {
            dp = dp.max((x.position - y.position).norm());
            dh = dh.max((x.heading - y.heading).abs());
        }
        // Measured: ≈ 2·10⁻¹⁰ m and 1.5·10⁻¹⁰ rad.
        assert!(
            dp < 1e-8 && dh < 1e-8,
            "{tire:?} {steering:?}: {dp} m, {dh} rad"
        );
        let (last_a, last_b) = (a.last().unwrap(), b.last().unwrap());
        assert!(last_a.stopped && last_b.stopped);
    }
}

#[test]
fn one_sub_step_per_500_hz_period_for_the_nominal_mkz() {
    for speed in [0.0, 0.3, 0.5, 1.0, 1.5, 2.0, 5.0, 15.0, 40.0] {
        let p = plant(PlantParameters::default(), speed);
        assert_eq!(p.substeps(DT), 1, "at {speed} m/s");
    }
    // Long steps are split by max_substep (0.1 s / 2 ms) or, if that is lifted, by the
    // stiffness: h·λ ≤ 0.5 with λ = 317.35/1.5 + 20 = 231.6 1/s at 2 m/s gives ⌈46.3⌉.
    let p = plant(PlantParameters::default(), 2.0);
    assert_eq!(p.substeps(0.1), 50);
    let loose = PlantParameters {
        integration: Integration {
            max_substep: 1.0,
            ..Integration::default()
        },
        ..PlantParameters::default()
    };
    assert_eq!(plant(loose, 2.0).substeps(0.1), 47);
}

#[test]
fn steering_delay_and_lag_are_applied() {
    let params = PlantParameters {
        steering: ActuatorSettings {
            time_constant: 0.05,
            rate_limit: f64::INFINITY,
            delay: 0.02,
        },
        ..PlantParameters::default()
    };
    let mut p = plant(params, 10.0);
    let mut angles = Vec::new();
    for _ in 0..60 {
        let s = p
            .step(
                DT,
                &PlantInput {
                    steering_angle: 0.05,
                    wheel_torque: 0.0,
                },
            )
            .unwrap();
        angles.push(s.steering_angle);
    }
    // Nothing for 0.02 s, then 1 − e^(−(t − τ_d)/T).
    assert!(angles[..10].iter().all(|&a| a == 0.0));
    let t: f64 = 0.12 - 0.02;
    assert_relative_eq!(
        angles[59],
        0.05 * (1.0 - (-t / 0.05).exp()),
        max_relative = 1e-9
    );
}

#[test]
fn bad_inputs_are_named() {
    let mut p = plant(PlantParameters::default(), 10.0);
    let ok = PlantInput::default();
    for dt in [0.0, -1.0, f64::NAN, f64::INFINITY, 2.0] {
        assert_eq!(p.step(dt, &ok).unwrap_err().argument(), Some("dt"));
    }
    let e = p
        .step(
            DT,
            &PlantInput {
                steering_angle: f64::NAN,
                wheel_torque: 0.0,
            },
        )
        .unwrap_err();
    assert_eq!(
        (e.argument(), e.domain()),
        (Some("steering_angle"), Domain::Simulation)
    );
    let e = p
        .step(
            DT,
            &PlantInput {
                steering_angle: 0.0,
                wheel_torque: f64::INFINITY,
            },
        )
        .unwrap_err();
    assert_eq!(e.argument(), Some("wheel_torque"));
    assert_eq!(p.state().time, 0.0, "a rejected step changes nothing");
    let e = Plant::new(
        PlantParameters::default(),
        &PlantState::moving(Point::zeros(), 0.0, -1.0),
    )
    .unwrap_err();
    assert_eq!(e.argument(), Some("speed"));
    let e = Plant::new(
        PlantParameters {
            mu: f64::NAN,
            ..PlantParameters::default()
        },
        &PlantState::default(),
    )
    .unwrap_err();
    assert_eq!(e.argument(), Some("mu"));
    // A delay too long for the step fills the line: an error naming dt, the plant unchanged.
    let params = PlantParameters {
        steering: ActuatorSettings {
            delay: 0.5,
            ..ActuatorSettings::IDEAL
        },
        ..PlantParameters::default()
    };
    let mut p = plant(params, 10.0);
    let mut result = Ok(());
    for _ in 0..2000 {
        result = p.step(1e-4, &ok).map(|_| ());
        if result.is_err() {
            break;
        }
    }
    assert_eq!(result.unwrap_err().argument(), Some("dt"));
}

#[test]
fn command_converts_to_input() {
    let c = Command {
        steering_angle: 0.1,
        wheel_torque: -200.0,
        ..Command::default()
    };
    assert_eq!(
        PlantInput::from(&c),
        PlantInput {
            steering_angle: 0.1,
            wheel_torque: -200.0
        }
    );
}

fn arb_tire() -> impl Strategy<Value = TireModel> {
    prop_oneof![Just(TireModel::Linear), Just(TireModel::Fiala)]
}

proptest! {
    #![proptest_config(estop_test_support::config(64))]

    /// Bounded inputs (any steering within lock, torque from full braking to moderate drive,
    /// Table 3 vehicles, any μ, actuator and step) never give a NaN or an infinity, never
    /// reverse, and a braking plant always comes to rest.
    #[test]
    fn bounded_inputs_stay_finite_to_standstill(
        seed in 0u64..1000,
        speed in 0.0f64..40.0,
        mu in 0.2f64..1.5,
        tire in arb_tire(),
        dt in 0.0005f64..0.02,
        t_c in 0.0f64..0.2,
        delay in 0.0f64..0.05,
        steer in proptest::collection::vec(-1.0f64..1.0, 8),
        brake in 500.0f64..12_000.0,
        drive in 0.0f64..2000.0,
    ) {
        let nominal = PlantParameters {
            mu,
            tire,
            steering: ActuatorSettings { time_constant: t_c, rate_limit: 0.59, delay },
            ..PlantParameters::default()
        };
        let params = Table3::default()
            .sample(&nominal, &mut trial_rng(seed, 0, Stream::Parameters))
            .unwrap();
        let mut p = Plant::new(params, &PlantState::moving(Point::zeros(), 0.0, speed)).unwrap();
        let lock = Vehicle::mkz().max_steering_angle;
        let mut k = 0usize;
        // Drive and steer for a second, then brake (still steering) until stopped.
        while !p.is_stopped() && p.state().time < 120.0 {
            let t = p.state().time;
            let phase = ((t * 2.0) as usize) % steer.len();
            let torque = if t < 1.0 { drive } else { -brake };
            let s = p.step(dt, &PlantInput {
                steering_angle: steer[phase] * lock,
                wheel_torque: torque,
            }).unwrap();
            prop_assert!(s.vx >= 0.0);
            let f = p.forces();
            for a in [f.front, f.rear] {
                prop_assert!(a.fx.is_finite() && a.fy.is_finite() && a.fz.is_finite());
                prop_assert!(a.slip_angle.is_finite() && a.fz >= 0.0);
                // Infinite only for an axle lifted off the road by extreme braking.
                prop_assert!(a.utilization.is_finite() || a.fz == 0.0);
                if tire == TireModel::Fiala {
                    prop_assert!(a.utilization <= 1.0 + 1e-9 || p.state().vx < 1.5);
                }
            }
            k += 1;
        }
        prop_assert!(p.is_stopped(), "not stopped after {} steps: {:?}", k, p.state());
    }
}

#[test]
fn full_lock_at_low_speed_still_brakes_to_a_stop() {
    // With eq. (1) taken literally at δ = 0.5 a rolling front wheel would report a slip of
    // tan δ − δ and its rotated force would push the car along; in the wheel frame it does not.
    let params = PlantParameters::default();
    let v = params.vehicle;
    let mut p = plant(params, 2.0);
    let input = PlantInput {
        steering_angle: 0.5,
        wheel_torque: -500.0,
    };
    while !p.is_stopped() {
        p.step(DT, &input).unwrap();
        assert!(p.state().time < 10.0, "{:?}", p.state());
    }
    // Braking alone would take v/a = 2.5 s; cornering drag only shortens it.
    let a = v.deceleration_from(500.0);
    assert!(p.stop_time().unwrap() <= 2.0 / a + 1e-9);
}
