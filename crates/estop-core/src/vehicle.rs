//! Vehicle parameters: the paper's Table 3 design values for the Lincoln MKZ and the documented
//! defaults for what the paper does not give.

use crate::error::{Domain, Result, positive};

/// Physical parameters of the vehicle (single-track model, eq. 1-4, plus what the controller and
/// the simulator need).
///
/// The six bicycle-model values default to the paper's Table 3 design values. The rest are not in
/// the paper; each default is documented with its source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Distance from the centre of gravity to the front axle, m (Table 3: 1.257).
    pub a: f64,
    /// Distance from the centre of gravity to the rear axle, m (Table 3: 1.593).
    pub b: f64,
    /// Mass, kg (Table 3: 1857).
    pub m: f64,
    /// Yaw moment of inertia, kg·m² (Table 3: 4292).
    pub iz: f64,
    /// Front axle cornering stiffness, N/rad (Table 3: 120 000).
    pub c_af: f64,
    /// Rear axle cornering stiffness, N/rad (Table 3: 184 600).
    pub c_ar: f64,
    /// Effective tyre rolling radius, m. Default 0.334 m: the MKZ's 235/45 R18 tyre
    /// (0.2286 m rim radius + 0.1058 m sidewall).
    pub wheel_radius: f64,
    /// Steering-wheel angle per road-wheel angle. Default 14.8 (Dataspeed DBW, MKZ).
    pub steering_ratio: f64,
    /// Height of the centre of gravity, m. Default 0.55 m, a typical mid-size sedan value
    /// (used only for longitudinal load transfer in the simulator).
    pub cg_height: f64,
    /// Largest road-wheel angle, rad. Default 470° steering-wheel angle (the DBW's SCMD range)
    /// divided by the steering ratio: 0.554 rad.
    pub max_steering_angle: f64,
    /// Largest road-wheel angle rate, rad/s. Default 500°/s at the steering wheel divided by the
    /// steering ratio: 0.590 rad/s.
    pub max_steering_rate: f64,
    /// Share of the braking force carried by the front axle. Default 0.7, the usual proportioning
    /// of a front-engine, front-wheel-drive sedan. It must exceed the static front load share
    /// (b/L = 0.559 for the MKZ) because braking moves load forward: the share that loads both
    /// axles equally is (b + h |a_x|/g)/L, 0.68 at 6 m/s² and 0.73 at 8.5 m/s². With a lower
    /// share the rear axle, unloaded by the transfer, saturates first, and a locked rear axle
    /// is unstable.
    pub front_brake_share: f64,
    /// Largest total brake torque the brake actuator can be commanded, N·m. Default 3250 N·m,
    /// the range of the Dataspeed BrakeCmd torque mode. Taken as the total wheel torque it caps
    /// the deceleration at η · max_brake_torque / (R_w m) (4.45 m/s² for the MKZ at η = 0.85),
    /// and plans never ask for more ([`Vehicle::max_deceleration`]); verify the mapping on the
    /// vehicle.
    pub max_brake_torque: f64,
    /// Brake efficiency η in (0, 1]: the fraction of a commanded brake torque that reaches the
    /// road as braking force. Default 0.85, Table 3's simulation value: planning and control
    /// assume the brakes deliver 15 % less than commanded, so a plan never asks for more than
    /// the degraded brakes give and the feed-forward commands enough torque
    /// ([`Vehicle::brake_torque_for`], [`Vehicle::deceleration_from`]). The paper's design value
    /// is 1.0 ([`Vehicle::paper`]). In the simulator the true vehicle's η scales the torque the
    /// plant receives; the controller's vehicle carries the η it assumes.
    pub brake_efficiency: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Self::mkz()
    }
}

impl Vehicle {
    /// The 2017 Lincoln MKZ: the paper's Table 3 design values for the single-track model, the
    /// documented defaults for everything else, and Table 3's simulated brake efficiency 0.85.
    pub const fn mkz() -> Self {
        let steering_ratio = 14.8;
        Vehicle {
            a: 1.257,
            b: 1.593,
            m: 1857.0,
            iz: 4292.0,
            c_af: 120_000.0,
            c_ar: 184_600.0,
            wheel_radius: 0.334,
            steering_ratio,
            cg_height: 0.55,
            max_steering_angle: 470.0_f64.to_radians() / steering_ratio,
            max_steering_rate: 500.0_f64.to_radians() / steering_ratio,
            front_brake_share: 0.7,
            max_brake_torque: 3250.0,
            brake_efficiency: 0.85,
        }
    }

    /// The paper's design vehicle: [`Vehicle::mkz`] with Table 3's design brake efficiency 1.0,
    /// the value the paper's controller assumes. Used where estop reproduces the paper's
    /// figures.
    pub const fn paper() -> Self {
        Vehicle {
            brake_efficiency: 1.0,
            ..Self::mkz()
        }
    }

    /// Checks every parameter: all must be finite and positive, the brake share must lie in
    /// [0, 1] and the brake efficiency in (0, 1]. The error names the first offending field.
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Vehicle;
        positive(d, "a", self.a)?;
        positive(d, "b", self.b)?;
        positive(d, "m", self.m)?;
        positive(d, "iz", self.iz)?;
        positive(d, "c_af", self.c_af)?;
        positive(d, "c_ar", self.c_ar)?;
        positive(d, "wheel_radius", self.wheel_radius)?;
        positive(d, "steering_ratio", self.steering_ratio)?;
        positive(d, "cg_height", self.cg_height)?;
        positive(d, "max_steering_angle", self.max_steering_angle)?;
        positive(d, "max_steering_rate", self.max_steering_rate)?;
        positive(d, "max_brake_torque", self.max_brake_torque)?;
        positive(d, "brake_efficiency", self.brake_efficiency)?;
        if self.brake_efficiency > 1.0 {
            return Err(crate::Error::invalid(
                d,
                "brake_efficiency",
                format!("must lie in (0, 1], got {}", self.brake_efficiency),
            ));
        }
        if !(0.0..=1.0).contains(&self.front_brake_share) {
            return Err(crate::Error::invalid(
                d,
                "front_brake_share",
                format!("must lie in [0, 1], got {}", self.front_brake_share),
            ));
        }
        Ok(())
    }

    /// Returns `self` if every parameter is valid (see [`Vehicle::validate`]).
    pub fn validated(self) -> Result<Self> {
        self.validate().map(|()| self)
    }

    /// Wheelbase L = a + b, m.
    pub fn wheelbase(&self) -> f64 {
        self.a + self.b
    }

    /// Static normal loads (front, rear) in N: F_z,f = m g b / L and F_z,r = m g a / L.
    pub fn static_axle_loads(&self) -> (f64, f64) {
        let weight = self.m * crate::GRAVITY;
        let l = self.wheelbase();
        (weight * self.b / l, weight * self.a / l)
    }

    /// Longitudinal load transfer m h a_x / L in N: the normal load the rear axle gains and
    /// the front axle loses at longitudinal acceleration `longitudinal` (m/s²; braking,
    /// a_x < 0, loads the front axle). Linear in a_x: its value at 1 m/s² is the transfer per
    /// unit acceleration.
    pub fn load_transfer(&self, longitudinal: f64) -> f64 {
        self.m * self.cg_height * longitudinal / self.wheelbase()
    }

    /// Every parameter with its name (the field's: the Python keywords of `estop.Vehicle` and
    /// the keys of the gateway's `[vehicle]` table), in the order of the fields.
    pub fn parameters(&self) -> [(&'static str, f64); 14] {
        [
            ("a", self.a),
            ("b", self.b),
            ("m", self.m),
            ("iz", self.iz),
            ("c_af", self.c_af),
            ("c_ar", self.c_ar),
            ("wheel_radius", self.wheel_radius),
            ("steering_ratio", self.steering_ratio),
            ("cg_height", self.cg_height),
            ("max_steering_angle", self.max_steering_angle),
            ("max_steering_rate", self.max_steering_rate),
            ("front_brake_share", self.front_brake_share),
            ("max_brake_torque", self.max_brake_torque),
            ("brake_efficiency", self.brake_efficiency),
        ]
    }

    /// Largest deceleration the brakes can be commanded to give, m/s²:
    /// η · `max_brake_torque` / (R_w m) ([`Vehicle::deceleration_from`] at the torque limit).
    pub fn max_deceleration(&self) -> f64 {
        self.deceleration_from(self.max_brake_torque)
    }

    /// Total brake torque that gives `deceleration` (m/s², positive when slowing), N·m:
    /// τ = R_w m a / η, the feed-forward of eq. (12) with the brake efficiency. The one
    /// deceleration-to-torque map of estop: the controller's feed-forward, the straight stop and
    /// the hand-over between them all use it (not clamped to `max_brake_torque`).
    pub fn brake_torque_for(&self, deceleration: f64) -> f64 {
        self.wheel_radius * self.m * deceleration / self.brake_efficiency
    }

    /// Deceleration a total brake torque `brake_torque` (N·m) gives, m/s²: a = η τ / (R_w m),
    /// the inverse of [`Vehicle::brake_torque_for`].
    pub fn deceleration_from(&self, brake_torque: f64) -> f64 {
        self.brake_efficiency * brake_torque / (self.wheel_radius * self.m)
    }

    /// Understeer gradient K_us = (m / L)·(b / C_αf − a / C_αr), rad·s²/m: the steady-state
    /// steering angle is δ = L κ + K_us a_y.
    pub fn understeer_gradient(&self) -> f64 {
        self.m / self.wheelbase() * (self.b / self.c_af - self.a / self.c_ar)
    }

    /// The single-track model's lateral coefficients at longitudinal speed `speed` (m/s, > 0;
    /// eq. (5)-(6) with linear tyres), shared by the path-error model of Table 2 and the
    /// lateral-velocity Kalman filter.
    pub fn single_track(&self, speed: f64) -> SingleTrack {
        let Vehicle {
            a,
            b,
            m,
            iz,
            c_af,
            c_ar,
            ..
        } = *self;
        let v = speed;
        SingleTrack {
            lateral_stiffness: (c_af + c_ar) / m,
            yaw_coupling: (a * c_af - b * c_ar) / iz,
            vy_vy: -(c_af + c_ar) / (m * v),
            vy_yaw_rate: -(a * c_af - b * c_ar) / (m * v),
            yaw_vy: -(a * c_af - b * c_ar) / (iz * v),
            yaw_yaw_rate: -(a * a * c_af + b * b * c_ar) / (iz * v),
            vy_steering: c_af / m,
            yaw_steering: a * c_af / iz,
        }
    }
}

/// Coefficients of the single-track lateral dynamics at one speed v (linear tyres):
///
/// ```text
///     v̇_y = vy_vy v_y + (vy_yaw_rate − v) ψ̇ + vy_steering δ
///     ψ̈   = yaw_vy v_y + yaw_yaw_rate ψ̇ + yaw_steering δ
/// ```
///
/// and, for the path-error form of Table 2, the speed-independent heading-error terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingleTrack {
    /// (C_αf + C_αr) / m, 1/s² per m/s of speed (Table 2's a₂₃).
    pub lateral_stiffness: f64,
    /// (a C_αf − b C_αr) / I_z, 1/s² (Table 2's a₄₃).
    pub yaw_coupling: f64,
    /// −(C_αf + C_αr) / (m v), 1/s.
    pub vy_vy: f64,
    /// −(a C_αf − b C_αr) / (m v), m/s (the −v of the moving frame not included).
    pub vy_yaw_rate: f64,
    /// −(a C_αf − b C_αr) / (I_z v), 1/(m s).
    pub yaw_vy: f64,
    /// −(a² C_αf + b² C_αr) / (I_z v), 1/s.
    pub yaw_yaw_rate: f64,
    /// C_αf / m, m/s² per rad.
    pub vy_steering: f64,
    /// a C_αf / I_z, 1/s² per rad.
    pub yaw_steering: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mkz_matches_table_3() {
        let v = Vehicle::mkz();
        assert_eq!((v.a, v.b, v.m, v.iz), (1.257, 1.593, 1857.0, 4292.0));
        assert_eq!((v.c_af, v.c_ar), (120_000.0, 184_600.0));
        assert!(v.validate().is_ok());
        assert!((v.wheelbase() - 2.85).abs() < 1e-12);
        let (f, r) = v.static_axle_loads();
        assert!((f + r - v.m * crate::GRAVITY).abs() < 1e-9);
        assert!(v.understeer_gradient() > 0.0, "the MKZ understeers");
    }

    #[test]
    fn braking_moves_load_to_the_front_axle_and_keeps_the_weight() {
        // The moment balance about the rear contact patch: F_z,f L = m g b − m h a_x.
        let v = Vehicle::mkz();
        let (front, rear) = v.static_axle_loads();
        let braking = -4.0;
        let transfer = v.load_transfer(braking);
        assert!(transfer < 0.0, "braking unloads the rear axle");
        let l = v.wheelbase();
        let front_loaded = front - transfer;
        assert!(
            (front_loaded * l - v.m * (crate::GRAVITY * v.b - v.cg_height * braking)).abs() < 1e-6
        );
        assert!((front_loaded + rear + transfer - v.m * crate::GRAVITY).abs() < 1e-9);
        assert!(
            (v.load_transfer(1.0) * braking - transfer).abs() < 1e-9,
            "linear in a_x"
        );
    }

    #[test]
    fn single_track_steady_state_is_the_understeer_closed_form() {
        // Steady cornering: A [v_y, ψ̇] = −B δ gives ψ̇/δ = v / (L + K_us v²).
        let v = Vehicle::paper();
        for speed in [2.0, 8.0, 13.4, 20.0, 35.0] {
            let st = v.single_track(speed);
            let (a11, a12) = (st.vy_vy, st.vy_yaw_rate - speed);
            let (a21, a22) = (st.yaw_vy, st.yaw_yaw_rate);
            let det = a11 * a22 - a12 * a21;
            let yaw_rate = -(a11 * st.yaw_steering - a21 * st.vy_steering) / det;
            let closed_form = speed / (v.wheelbase() + v.understeer_gradient() * speed * speed);
            assert!(
                (yaw_rate - closed_form).abs() <= 1e-12 * closed_form,
                "{speed} m/s: {yaw_rate} vs {closed_form}"
            );
            assert!((st.lateral_stiffness + st.vy_vy * speed).abs() < 1e-9);
            assert!((st.yaw_coupling + st.yaw_vy * speed).abs() < 1e-9);
        }
    }

    #[test]
    fn rejects_bad_values_naming_the_field() {
        for (field, value) in [
            ("m", -1.0),
            ("iz", f64::NAN),
            ("c_ar", 0.0),
            ("a", f64::INFINITY),
        ] {
            let mut v = Vehicle::mkz();
            match field {
                "m" => v.m = value,
                "iz" => v.iz = value,
                "c_ar" => v.c_ar = value,
                _ => v.a = value,
            }
            let err = v.validate().unwrap_err();
            assert_eq!(err.argument(), Some(field));
        }
        let v = Vehicle {
            front_brake_share: 1.5,
            ..Vehicle::mkz()
        };
        assert_eq!(
            v.validate().unwrap_err().argument(),
            Some("front_brake_share")
        );
        for eta in [0.0, -0.1, 1.01, f64::NAN] {
            let v = Vehicle {
                brake_efficiency: eta,
                ..Vehicle::mkz()
            };
            assert_eq!(
                v.validate().unwrap_err().argument(),
                Some("brake_efficiency")
            );
        }
    }

    #[test]
    fn one_brake_model_round_trips() {
        let v = Vehicle::mkz();
        // Closed form: 3250 N·m × 0.85 / (0.334 m × 1857 kg) = 4.454 m/s².
        let expected = 3250.0 * 0.85 / (0.334 * 1857.0);
        assert!((v.max_deceleration() - expected).abs() < 1e-12);
        assert!((Vehicle::paper().max_deceleration() - expected / 0.85).abs() < 1e-12);
        for a in [0.0, 0.5, 2.5, 4.0, 7.0] {
            let torque = v.brake_torque_for(a);
            assert!((torque - 0.334 * 1857.0 * a / 0.85).abs() < 1e-9);
            assert!((v.deceleration_from(torque) - a).abs() < 1e-12);
        }
    }
}
