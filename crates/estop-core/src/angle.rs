//! Angles: the one wrapping convention every module shares.

use std::f64::consts::{PI, TAU};

/// `angle` wrapped to (−π, π] (so −π maps to π). Non-finite angles stay non-finite.
pub fn wrap_angle(angle: f64) -> f64 {
    let r = angle.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lands_in_the_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.1 + 8.0 * PI) - 0.1).abs() < 1e-12);
        assert!((wrap_angle(-0.1 - 6.0 * PI) + 0.1).abs() < 1e-12);
        assert!(wrap_angle(f64::NAN).is_nan());
        for k in -50..50 {
            let w = wrap_angle(0.37 * k as f64);
            assert!(w > -PI && w <= PI);
        }
    }
}
