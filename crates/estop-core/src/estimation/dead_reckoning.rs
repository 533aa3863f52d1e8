//! Dead reckoning: a pose carried forward along a constant-turn-rate arc.
//!
//! A pose sampled at 50-100 Hz is used by a controller running at 500 Hz: at 13 m/s the car
//! moves 13-27 cm between two samples, and a pose held that long adds its age to the loop's
//! delay. Carried forward over Δt at the measured speed v and yaw rate r, holding both
//! constant (a circular arc):
//!
//! ```text
//! ψ(t + Δt) = wrap(ψ + r Δt)
//! p(t + Δt) = p + v Δt [cos(ψ + r Δt/2), sin(ψ + r Δt/2)]
//! ```
//!
//! The position moves by the arc's length v Δt along the direction of the arc's chord (the
//! mid-arc heading); the chord itself is shorter by v Δt (r Δt)² / 24, which is the error
//! (second order in the heading change r Δt: 0.4 µm for 20 ms at 13.4 m/s and 0.3 rad/s). With
//! r = 0 it is the straight line exactly.

use crate::angle::wrap_angle;
use crate::planning::Point;

/// A planar pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Heading ψ, rad, counter-clockwise from +x, in (−π, π].
    pub heading: f64,
}

impl Pose {
    /// This pose carried forward `dt` seconds at constant `speed` (m/s, along the heading) and
    /// `yaw_rate` (rad/s), along the direction of the arc's chord (see the module
    /// documentation). Non-finite
    /// inputs give a non-finite pose, never a plausible one.
    pub fn carried_forward(&self, speed: f64, yaw_rate: f64, dt: f64) -> Pose {
        let (s, c) = (self.heading + 0.5 * yaw_rate * dt).sin_cos();
        Pose {
            position: self.position + speed * dt * Point::new(c, s),
            heading: wrap_angle(self.heading + yaw_rate * dt),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Against the exact arc (x = R sin ψ, y = R (1 − cos ψ) from the origin heading +x, R =
    /// v / r), within the chord's second-order error.
    #[test]
    fn follows_the_arc_to_second_order() {
        let start = Pose {
            position: Point::zeros(),
            heading: 0.0,
        };
        let (v, r) = (13.4, 0.3);
        for dt_ms in [0u32, 5, 20, 100, 200] {
            let dt = f64::from(dt_ms) * 1e-3;
            let p = start.carried_forward(v, r, dt);
            let psi = r * dt;
            let exact = Point::new(v / r * psi.sin(), v / r * (1.0 - psi.cos()));
            // Chord of the arc vs the arc: error ≈ v dt (r dt)² / 24.
            let tolerance = v * dt * psi * psi / 12.0 + 1e-12;
            assert!(
                (p.position - exact).norm() <= tolerance,
                "{dt_ms} ms: {p:?}"
            );
            assert!((p.heading - psi).abs() < 1e-12);
        }
        let straight = start.carried_forward(v, 0.0, 0.02);
        assert_eq!(straight.position, Point::new(v * 0.02, 0.0));
        assert!(
            start
                .carried_forward(f64::NAN, 0.0, 0.02)
                .position
                .x
                .is_nan()
        );
        assert!(start.carried_forward(v, f64::NAN, 0.02).heading.is_nan());
    }

    proptest! {
        /// The step is v Δt long; the heading turns by r Δt (wrapped); carrying forward twice
        /// over Δt/2 lands within the arc error of once over Δt (the arc is one curve).
        #[test]
        fn properties(
            x in -1e3f64..1e3,
            y in -1e3f64..1e3,
            heading in -3.1f64..3.1,
            v in -40.0f64..40.0,
            r in -1.0f64..1.0,
            dt in 0.0f64..0.2,
        ) {
            let p = Pose { position: Point::new(x, y), heading };
            let q = p.carried_forward(v, r, dt);
            prop_assert!(((q.position - p.position).norm() - (v * dt).abs()).abs() < 1e-9);
            prop_assert!(q.heading > -std::f64::consts::PI && q.heading <= std::f64::consts::PI);
            prop_assert!(wrap_angle(q.heading - heading - r * dt).abs() < 1e-12);
            let half = p.carried_forward(v, r, dt / 2.0).carried_forward(v, r, dt / 2.0);
            let psi = r * dt;
            let bound = (v * dt).abs() * psi * psi / 6.0 + 1e-9;
            prop_assert!((half.position - q.position).norm() <= bound);
        }
    }
}
