//! An online estimate of the road's friction coefficient μ during a stop, as an interval.
//!
//! # What is measured
//!
//! Each control instant gives a [`FrictionReading`]: the speed v_x, the yaw rate r, the
//! measured road-wheel angle δ, the accelerometer's longitudinal and lateral specific force
//! a_x, a_y (the DBW Accel report 0x06B: ΣF/m in body axes) and the wheel torque the brakes
//! apply (BrakeInfo 0x074). The lateral velocity is carried by
//! the kinematics v̇_y = a_y − v_x r, which hold whatever the tyres do (no tyre model), from the
//! v_y given at the start (straight driving: 0).
//!
//! # From forces to bounds
//!
//! The single-track balances of eq. (3)-(4) give each axle's forces from what was measured
//! (F_yf, F_yr from m a_y and I_z ṙ; the longitudinal force split by the brake share; the
//! loads with the longitudinal load transfer of the plant), and eq. (1)-(2) their slip angles.
//! Two facts about a tyre then bound μ:
//!
//! * **Lower bound, always.** An axle cannot transmit more than μ F_z (eq. 20), so
//!   μ ≥ |F_y|/F_z for each axle (its lateral force, which the balances give without the brake
//!   share), and μ ≥ √(a_x² + a_y²)/g for the whole vehicle (no parameter needed). A road that has delivered a force has at least that friction.
//! * **Upper bound, only near the limit.** Fiala's brush tyre (see [`crate::sim::tire`]) gives
//!   at slip α a force F_y = F_max (1 − (1 − u/3)³) with u = C_α|α|/F_max, i.e. the ratio
//!   ρ = |F_y|/(C_α|α|) = 1 − u/3 + u²/27 falls from 1 (linear) to 1/3 (sliding). A measured
//!   ρ < 1 therefore fixes u = 9/2 − (3√3/2)√(4ρ − 1), F_max = C_α|α|/u, and
//!   μ = √(F_max² + F_x²)/F_z. Far from saturation ρ ≈ 1 and the force says nothing about μ:
//!   the estimator then reports no upper bound (`upper = None`) instead of a guess.
//! * **Upper bound, when braking reaches the limit.** The measured wheel torque T asks each
//!   axle for d_i = η s_i T / R_w; an axle transmits min(|d_i|, μ F_z,i). A measured
//!   longitudinal force clearly below the demands' sum (beyond `ratio_uncertainty`, at the
//!   lowest η of its box) means an axle has reached μ F_z, and solving
//!   Σ min(|d_i|, μ F_z,i) = |m a_x| gives μ.
//!
//! # What is not known
//!
//! The estimator knows only the nominal vehicle, while the real one differs (Table 3: σ = 0.2
//! m on a and b, 10 % on each cornering stiffness). Every bound is therefore taken over a box
//! of parameters ([`FrictionEstimatorConfig::cg_uncertainty`],
//! [`FrictionEstimatorConfig::stiffness_uncertainty`]): the lower bound is the smallest over the
//! box, the upper the largest (the stiffness at the bottom of its range: a softer tyre explains
//! more of a force deficit without saturation; likewise the brake efficiency,
//! [`FrictionEstimatorConfig::brake_efficiency_uncertainty`]). Mass and yaw inertia are taken as nominal
//! in the lateral bounds (their ratios to the loads cancel to first order); the braking bound
//! takes the heaviest car of [`FrictionEstimatorConfig::mass_uncertainty`]. An instant's bounds must hold for
//! [`FrictionEstimatorConfig::evidence_window`] before they count (the window's weakest bound),
//! and then accumulate over the stop (μ is taken constant during one stop): the interval only
//! narrows. A point estimate (the interval's midpoint) is given only once the interval is
//! narrower than [`FrictionEstimatorConfig::estimate_width`].
//!
//! Assumptions beyond the box: a flat road, a bias-free accelerometer over the few seconds of
//! a stop, the plant's brake share (an axle whose brakes lock transmits μ F_z, not its share) and
//! Fiala's curve. The accuracy on the realistic plant is measured in RELIABILITY.md.

use crate::GRAVITY;
use crate::error::{Domain, Error, Result, non_negative, positive};
use crate::planning::MAX_SPEED;
use crate::planning::friction::MAX_MU;
use crate::sim::tire::{rear_slip_angle, wheel_slip_angle};
use crate::vehicle::Vehicle;

const D: Domain = Domain::Estimation;

/// Readings beyond these are not a car's (a sensor fault or a unit error), and refused.
/// Yaw rate, rad/s.
pub const MAX_YAW_RATE: f64 = 10.0;
/// Road-wheel angle, rad.
pub const MAX_STEERING_ANGLE: f64 = 1.5;
/// Each specific force, m/s² (10 g).
pub const MAX_ACCELERATION: f64 = 100.0;
/// Wheel torque, N·m.
pub const MAX_WHEEL_TORQUE: f64 = 1.0e5;

/// Most instants an evidence window holds: a longer window (or a faster rate) keeps the last
/// `EVIDENCE_CAPACITY` instants.
pub const EVIDENCE_CAPACITY: usize = 256;

/// Settings of the [`FrictionEstimator`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionEstimatorConfig {
    /// Half-width of the box on the CG position (a and b each), m. Default 0.4: Table 3's 2σ.
    pub cg_uncertainty: f64,
    /// Relative half-width of the box on each cornering stiffness. Default 0.2: Table 3's 2σ.
    pub stiffness_uncertainty: f64,
    /// Time constant of the first-order low-pass applied to every reading, s. Default 0.05.
    pub filter_time_constant: f64,
    /// How long an instant's bounds must hold before they count, s. Default 0.1.
    pub evidence_window: f64,
    /// Below this speed no evidence is taken (eq. 1-2 divide by v_x), m/s. Default 5.
    pub min_speed: f64,
    /// A point estimate is given once the interval is at most this wide. Default 0.2 (±0.1).
    pub estimate_width: f64,
    /// An axle's slip counts only once its lateral force is at least this fraction of its load
    /// (|F_y|/F_z): below, the force-to-slip ratio is within the model's own error of linear
    /// (a braking axle with little lateral force says nothing about the circle). Default 0.2.
    pub min_lateral_utilization: f64,
    /// Relative error allowed on the measured force-to-slip ratio ρ (force and slip angle from
    /// measured signals and nominal geometry): the upper bound is taken at ρ (1 + this), so a
    /// deficit smaller than it is no evidence. Near ρ = 1 an error in ρ grows about tenfold in
    /// F_max, which is why the bound needs it. Default 0.03.
    pub ratio_uncertainty: f64,
    /// Half-width of the box on the brake efficiency η (absolute). Default 0.1: twice the
    /// realistic plant's spread.
    pub brake_efficiency_uncertainty: f64,
    /// Half-width of the box on the mass, kg. Default 300: Table 3's 3σ. The lateral bounds
    /// hardly depend on it (forces and loads scale alike); the braking bound does (a heavier
    /// car decelerates less for the same torque, which would look like a road's limit).
    pub mass_uncertainty: f64,
}

impl Default for FrictionEstimatorConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl FrictionEstimatorConfig {
    /// The defaults (each field's documentation gives its reason).
    pub const DEFAULT: Self = FrictionEstimatorConfig {
        cg_uncertainty: 0.6,
        stiffness_uncertainty: 0.3,
        filter_time_constant: 0.05,
        evidence_window: 0.1,
        min_speed: 5.0,
        estimate_width: 0.2,
        min_lateral_utilization: 0.2,
        ratio_uncertainty: 0.03,
        brake_efficiency_uncertainty: 0.1,
        mass_uncertainty: 300.0,
    };

    /// Checks every field for `vehicle`, naming it.
    pub fn validate(&self, vehicle: &Vehicle) -> Result<()> {
        non_negative(D, "cg_uncertainty", self.cg_uncertainty)?;
        if self.cg_uncertainty >= vehicle.a.min(vehicle.b) {
            return Err(Error::invalid(
                D,
                "cg_uncertainty",
                format!(
                    "must be below the shorter axle distance {} m, got {}",
                    vehicle.a.min(vehicle.b),
                    self.cg_uncertainty
                ),
            ));
        }
        non_negative(D, "stiffness_uncertainty", self.stiffness_uncertainty)?;
        if self.stiffness_uncertainty >= 1.0 {
            return Err(Error::invalid(
                D,
                "stiffness_uncertainty",
                format!("must be below 1, got {}", self.stiffness_uncertainty),
            ));
        }
        positive(D, "filter_time_constant", self.filter_time_constant)?;
        non_negative(D, "evidence_window", self.evidence_window)?;
        positive(D, "min_speed", self.min_speed)?;
        positive(D, "estimate_width", self.estimate_width)?;
        non_negative(D, "min_lateral_utilization", self.min_lateral_utilization)?;
        non_negative(D, "ratio_uncertainty", self.ratio_uncertainty)?;
        non_negative(
            D,
            "brake_efficiency_uncertainty",
            self.brake_efficiency_uncertainty,
        )?;
        non_negative(D, "mass_uncertainty", self.mass_uncertainty)?;
        if self.brake_efficiency_uncertainty >= vehicle.brake_efficiency {
            return Err(Error::invalid(
                D,
                "brake_efficiency_uncertainty",
                format!(
                    "must be below the vehicle's brake efficiency {}, got {}",
                    vehicle.brake_efficiency, self.brake_efficiency_uncertainty
                ),
            ));
        }
        Ok(())
    }
}

/// What the estimator reads at one instant (SI units, body axes, positive left).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrictionReading {
    /// Time, s (strictly increasing).
    pub time: f64,
    /// Longitudinal speed v_x, m/s.
    pub speed: f64,
    /// Yaw rate r, rad/s.
    pub yaw_rate: f64,
    /// Measured road-wheel angle δ, rad.
    pub steering_angle: f64,
    /// Longitudinal specific force a_x (negative braking), m/s².
    pub longitudinal_acceleration: f64,
    /// Lateral specific force a_y, m/s².
    pub lateral_acceleration: f64,
    /// The wheel torque actually applied (BrakeInfo 0x074's brake_torque_actual, negative
    /// braking), N·m.
    pub wheel_torque: f64,
}

/// The friction interval the evidence so far supports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionEstimate {
    /// μ is at least this (0 before any evidence).
    pub lower: f64,
    /// μ is at most this; `None` while the tyres have been too far from their limit to tell.
    pub upper: Option<f64>,
    /// The interval's midpoint, once it is at most `estimate_width` wide.
    pub estimate: Option<f64>,
}

impl Default for FrictionEstimate {
    fn default() -> Self {
        FrictionEstimate::UNKNOWN
    }
}

impl FrictionEstimate {
    /// No evidence: μ ≥ 0, no upper bound, no estimate.
    pub const UNKNOWN: Self = FrictionEstimate {
        lower: 0.0,
        upper: None,
        estimate: None,
    };

    /// True if the evidence bounds μ from above.
    pub fn is_bounded(&self) -> bool {
        self.upper.is_some()
    }
}

/// The online friction estimator (see the module documentation). Fixed size, no allocation.
#[derive(Debug, Clone)]
pub struct FrictionEstimator {
    vehicle: Vehicle,
    config: FrictionEstimatorConfig,
    /// Low-passed reading and ṙ; `None` before the first reading.
    filtered: Option<Filtered>,
    /// Lateral velocity carried by v̇_y = a_y − v_x r, m/s.
    lateral_velocity: f64,
    /// The last evidence instants: (time, lower, upper).
    window: [(f64, f64, f64); EVIDENCE_CAPACITY],
    next: usize,
    held: usize,
    lower: f64,
    upper: f64,
}

#[derive(Debug, Clone, Copy)]
struct Filtered {
    reading: FrictionReading,
    lateral_velocity: f64,
    yaw_acceleration: f64,
    /// The last raw reading: ṙ is differenced raw and filtered once, v_y integrated raw.
    raw: FrictionReading,
}

impl FrictionEstimator {
    /// An estimator for the nominal `vehicle`, starting from straight driving (v_y = 0).
    pub fn new(vehicle: Vehicle, config: FrictionEstimatorConfig) -> Result<Self> {
        vehicle.validate()?;
        config.validate(&vehicle)?;
        Ok(FrictionEstimator {
            vehicle,
            config,
            filtered: None,
            lateral_velocity: 0.0,
            window: [(f64::NEG_INFINITY, 0.0, f64::INFINITY); EVIDENCE_CAPACITY],
            next: 0,
            held: 0,
            lower: 0.0,
            upper: f64::INFINITY,
        })
    }

    /// Starts the kinematic lateral velocity at `vy` (e.g. the Kalman filter's estimate at the
    /// trigger) instead of 0.
    pub fn with_lateral_velocity(mut self, vy: f64) -> Result<Self> {
        self.lateral_velocity = crate::error::finite(D, "lateral_velocity", vy)?;
        Ok(self)
    }

    /// The settings.
    pub fn config(&self) -> &FrictionEstimatorConfig {
        &self.config
    }

    /// Takes one reading. A value that is not finite or beyond what a car reads (negative or
    /// above [`MAX_SPEED`] speed, the `MAX_*` limits here), or a time that does not advance, is
    /// an error naming it, and leaves the estimator unchanged.
    pub fn update(&mut self, reading: &FrictionReading) -> Result<FrictionEstimate> {
        let r = reading;
        crate::error::finite(D, "time", r.time)?;
        if !(0.0..=MAX_SPEED).contains(&r.speed) {
            return Err(Error::invalid(
                D,
                "speed",
                format!("must lie in [0, {MAX_SPEED}] m/s, got {}", r.speed),
            ));
        }
        for (name, value, limit, unit) in [
            ("yaw_rate", r.yaw_rate, MAX_YAW_RATE, "rad/s"),
            (
                "steering_angle",
                r.steering_angle,
                MAX_STEERING_ANGLE,
                "rad",
            ),
            (
                "longitudinal_acceleration",
                r.longitudinal_acceleration,
                MAX_ACCELERATION,
                "m/s²",
            ),
            (
                "lateral_acceleration",
                r.lateral_acceleration,
                MAX_ACCELERATION,
                "m/s²",
            ),
            ("wheel_torque", r.wheel_torque, MAX_WHEEL_TORQUE, "N·m"),
        ] {
            if value.is_nan() || value.abs() > limit {
                return Err(Error::invalid(
                    D,
                    name,
                    format!("must be finite and within ±{limit} {unit}, got {value}"),
                ));
            }
        }
        let Some(previous) = self.filtered else {
            self.filtered = Some(Filtered {
                reading: *r,
                lateral_velocity: self.lateral_velocity,
                yaw_acceleration: 0.0,
                raw: *r,
            });
            return Ok(self.estimate());
        };
        let dt = r.time - previous.reading.time;
        if dt <= 0.0 {
            return Err(Error::invalid(
                D,
                "time",
                format!("must increase: {} after {}", r.time, previous.reading.time),
            ));
        }
        // The kinematics hold for the raw signals; the low-pass then treats every signal alike
        // so that the balances combine values of the same instant.
        let q = previous.raw;
        // Trapezoidal: the mean of the two instants' v̇_y.
        self.lateral_velocity += 0.5
            * dt
            * (r.lateral_acceleration - r.speed * r.yaw_rate + q.lateral_acceleration
                - q.speed * q.yaw_rate);
        let k = dt / (self.config.filter_time_constant + dt);
        let blend = |old: f64, new: f64| old + k * (new - old);
        let p = previous.reading;
        let raw_yaw_acceleration = (r.yaw_rate - q.yaw_rate) / dt;
        let filtered = Filtered {
            reading: FrictionReading {
                time: r.time,
                speed: blend(p.speed, r.speed),
                yaw_rate: blend(p.yaw_rate, r.yaw_rate),
                steering_angle: blend(p.steering_angle, r.steering_angle),
                longitudinal_acceleration: blend(
                    p.longitudinal_acceleration,
                    r.longitudinal_acceleration,
                ),
                lateral_acceleration: blend(p.lateral_acceleration, r.lateral_acceleration),
                wheel_torque: blend(p.wheel_torque, r.wheel_torque),
            },
            lateral_velocity: blend(previous.lateral_velocity, self.lateral_velocity),
            yaw_acceleration: blend(previous.yaw_acceleration, raw_yaw_acceleration),
            raw: *r,
        };
        self.filtered = Some(filtered);
        let (lower, upper) = self.instant_bounds(&filtered);
        self.remember(r.time, lower, upper);
        Ok(self.estimate())
    }

    /// The interval the evidence so far supports.
    pub fn estimate(&self) -> FrictionEstimate {
        let lower = self.lower.min(MAX_MU);
        let upper = (self.upper <= MAX_MU).then(|| self.upper.max(lower));
        let estimate = upper
            .filter(|u| u - lower <= self.config.estimate_width)
            .map(|u| 0.5 * (u + lower));
        FrictionEstimate {
            lower,
            upper,
            estimate,
        }
    }

    /// The bounds one filtered instant gives over the parameter box: (lower, upper), the
    /// upper infinite when the tyres say nothing.
    fn instant_bounds(&self, f: &Filtered) -> (f64, f64) {
        let r = &f.reading;
        let (ax, ay) = (r.longitudinal_acceleration, r.lateral_acceleration);
        let whole_vehicle = ax.hypot(ay) / GRAVITY;
        if r.speed < self.config.min_speed {
            // Near standstill nothing counts: the single-track balances and slip angles do
            // not hold there, and a model's (or an accelerometer's) forces need not be the
            // road's.
            return (0.0, f64::INFINITY);
        }
        let v = &self.vehicle;
        let c = &self.config;
        let (mut lower, mut upper) = (f64::INFINITY, f64::NEG_INFINITY);
        for a in [v.a - c.cg_uncertainty, v.a + c.cg_uncertainty] {
            for b in [v.b - c.cg_uncertainty, v.b + c.cg_uncertainty] {
                let axles = self.axles(f, a, b);
                let soft = 1.0 - c.stiffness_uncertainty;
                let [front, rear] = axles;
                let corner_lower = front.utilization().max(rear.utilization());
                let corner_upper = front
                    .friction_bound(soft * v.c_af, c)
                    .min(rear.friction_bound(soft * v.c_ar, c))
                    .min(self.braking_bound(f, a, b));
                lower = lower.min(corner_lower);
                upper = upper.max(corner_upper);
            }
        }
        (lower.max(whole_vehicle), upper)
    }

    /// Both axles' forces, loads and slip angles at one instant for CG distances `a`, `b`.
    fn axles(&self, f: &Filtered, a: f64, b: f64) -> [Axle; 2] {
        let v = &self.vehicle;
        let r = &f.reading;
        let l = a + b;
        let (sd, cd) = r.steering_angle.sin_cos();
        // Eq. (3)-(4): m a_y = F_yf,body + F_yr, I_z ṙ = a F_yf,body − b F_yr.
        let front_y = (b * v.m * r.lateral_acceleration + v.iz * f.yaw_acceleration) / l;
        let rear_y = (a * v.m * r.lateral_acceleration - v.iz * f.yaw_acceleration) / l;
        // The wheel-frame longitudinal forces X split s : 1 − s (braking; driving is the front
        // axle's), and the front wheel-frame lateral force F_yf:
        // front_y = s X sin δ + F_yf cos δ, m a_x = X (s cos δ + 1 − s) − F_yf sin δ.
        let total_x = v.m * r.longitudinal_acceleration;
        let split = |s: f64| {
            let x = (total_x * cd + front_y * sd) / (s + (1.0 - s) * cd);
            (x, (front_y - s * x * sd) / cd)
        };
        let (mut x, mut fyf) = split(v.front_brake_share);
        let mut s = v.front_brake_share;
        if x > 0.0 {
            (x, fyf) = split(1.0);
            s = 1.0;
        }
        // The plant's load transfer: h / L per newton of longitudinal force.
        let moved = v.cg_height / l * x;
        let fzf = (v.m * GRAVITY * b / l - moved).max(0.0);
        let fzr = (v.m * GRAVITY * a / l + moved).max(0.0);
        let vy = f.lateral_velocity;
        let front_slip = wheel_slip_angle(r.speed, vy, r.yaw_rate, a, sd, cd);
        let rear_slip = rear_slip_angle(r.speed, vy, r.yaw_rate, b);
        [
            Axle {
                fx: s * x,
                fy: fyf,
                fz: fzf,
                slip: front_slip,
            },
            Axle {
                fx: (1.0 - s) * x,
                fy: rear_y,
                fz: fzr,
                slip: rear_slip,
            },
        ]
    }

    /// The μ at which the axles, braked by the measured wheel torque, transmit the measured
    /// longitudinal force; infinite without a clear deficit.
    ///
    /// Each axle transmits min(|d_i|, μ F_zi) of its demand d_i = η s_i T / R_w (the plant's
    /// friction circle, eq. 20), so the total g(μ) = Σ min(|d_i|, μ F_zi) grows with μ. A
    /// measured |X| below the demands' sum means an axle has reached its limit, and g(μ) = |X|
    /// has one solution: front saturated, rear saturated or both. The largest η of the box
    /// asks the most and gives the smallest μ, the smallest η the largest, and the heaviest
    /// car the largest force: the bound is taken there.
    fn braking_bound(&self, f: &Filtered, a: f64, b: f64) -> f64 {
        let v = &self.vehicle;
        let r = &f.reading;
        if r.wheel_torque >= 0.0 {
            return f64::INFINITY;
        }
        let eta = v.brake_efficiency - self.config.brake_efficiency_uncertainty;
        let demand = eta * r.wheel_torque.abs() / v.wheel_radius;
        let (df, dr) = (
            v.front_brake_share * demand,
            (1.0 - v.front_brake_share) * demand,
        );
        // The heaviest car of the box: the most force for the deceleration measured.
        let m = v.m + self.config.mass_uncertainty;
        let x = (m * r.longitudinal_acceleration).abs();
        if x >= (1.0 - self.config.ratio_uncertainty) * demand {
            return f64::INFINITY;
        }
        let l = a + b;
        // Braking moves h/L of the force onto the front axle.
        let moved = v.cg_height / l * x;
        let fzf = m * GRAVITY * b / l + moved;
        let fzr = (m * GRAVITY * a / l - moved).max(0.0);
        let front = (x - dr) / fzf;
        if front > 0.0 && front * fzf <= df && front * fzr >= dr {
            return front;
        }
        if fzr > 0.0 {
            let rear = (x - df) / fzr;
            if rear > 0.0 && rear * fzr <= dr && rear * fzf >= df {
                return rear;
            }
        }
        x / (fzf + fzr)
    }

    /// Adds an instant's bounds and folds the window's weakest into the accumulated interval.
    fn remember(&mut self, time: f64, lower: f64, upper: f64) {
        if let Some(slot) = self.window.get_mut(self.next) {
            *slot = (time, lower, upper);
        }
        self.next = (self.next + 1) % EVIDENCE_CAPACITY;
        self.held = (self.held + 1).min(EVIDENCE_CAPACITY);
        // 1 ns of slack: instants a whole number of periods apart differ by rounding.
        let start = time - self.config.evidence_window - 1e-9;
        // Newest first (the ring is in time order), up to the window's start.
        let (newer, older) = self.window.split_at(self.next);
        let recent = newer
            .iter()
            .rev()
            .chain(older.iter().rev())
            .take(self.held)
            .take_while(|(t, _, _)| *t >= start);
        let (mut weakest_lower, mut weakest_upper, mut span) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for (t, lo, hi) in recent {
            weakest_lower = weakest_lower.min(*lo);
            weakest_upper = weakest_upper.max(*hi);
            span = span.min(*t);
        }
        // Only a full window counts: the oldest instant held must reach back to its start, or
        // (a window longer than the capacity) the capacity must be full.
        let full =
            time - span >= self.config.evidence_window - 2e-9 || self.held == EVIDENCE_CAPACITY;
        if full {
            self.lower = self.lower.max(weakest_lower);
            self.upper = self.upper.min(weakest_upper);
        }
    }
}

/// One axle's measured forces, load and slip at an instant.
#[derive(Debug, Clone, Copy)]
struct Axle {
    fx: f64,
    fy: f64,
    fz: f64,
    slip: f64,
}

impl Axle {
    /// |F_y| / F_z: the friction this axle's lateral force shows the road has (eq. 20). The
    /// longitudinal force is left out: its split between the axles is the brake share's only
    /// while neither axle locks, and a locked one transmits μ F_z whatever its share (the whole
    /// vehicle's |a|/g covers braking).
    fn utilization(&self) -> f64 {
        if self.fz <= 0.0 {
            return 0.0;
        }
        self.fy.abs() / self.fz
    }

    /// The μ at which Fiala's tyre of stiffness `c_alpha` gives this force at this slip
    /// (see the module documentation); infinite when the force shows no deficit against the
    /// linear tyre (beyond `ratio_uncertainty`), is too small (`min_lateral_utilization`) or
    /// points against the slip.
    fn friction_bound(&self, c_alpha: f64, config: &FrictionEstimatorConfig) -> f64 {
        let linear = c_alpha * self.slip.abs();
        // A small force, one opposite to the slip (F_y = −C_α α) or one near or above the
        // linear tyre's is no evidence of saturation.
        if self.fy.abs() < config.min_lateral_utilization * self.fz
            || linear <= 0.0
            || self.fy * self.slip > 0.0
        {
            return f64::INFINITY;
        }
        let rho = self.fy.abs() / linear * (1.0 + config.ratio_uncertainty);
        if rho >= 1.0 {
            return f64::INFINITY;
        }
        let peak = fiala_peak_force(
            self.fy.abs(),
            linear / (1.0 + config.ratio_uncertainty),
            rho,
        );
        peak.hypot(self.fx) / self.fz
    }
}

/// Fiala's peak lateral force F_max from a force `force` = ρ · `linear` (the linear tyre's
/// C_α|α|), ρ < 1: u = 9/2 − (3√3/2)√(4ρ − 1) for ρ > 1/3, F_max = C_α|α|/u; at or below 1/3
/// the whole patch slides and F_max is the force itself.
pub fn fiala_peak_force(force: f64, linear: f64, rho: f64) -> f64 {
    if rho <= 1.0 / 3.0 {
        return force;
    }
    let u = 4.5 - 1.5 * 3f64.sqrt() * (4.0 * rho - 1.0).sqrt();
    if u <= 0.0 {
        return f64::INFINITY;
    }
    linear / u
}

#[cfg(test)]
mod tests;
