//! The specification paper's canonical scenario (section 4), the same as Python's
//! `estop.scenarios.lane_change()`: a 4 m single lane change starting at (0, 0) heading +x,
//! y(x) = D (s − sin(2πs)/(2π)) with s = clip((x − 15)/25, 0, 1) and D = 4 m, stopping at
//! x = 70 m.

use crate::error::{Domain, Error, Result};
use crate::planning::{Point, Waypoints};

/// Length of the lane change, m.
pub const LANE_CHANGE_LENGTH: f64 = 70.0;

/// Waypoints of the paper's lane change: every 5 m from x = 0 to 70 m.
pub const LANE_CHANGE_WAYPOINTS: usize = 15;

/// The lateral offset of the lane change at `x`, m.
pub fn lane_change_offset(x: f64) -> f64 {
    let s = ((x - 15.0) / 25.0).clamp(0.0, 1.0);
    let tau = std::f64::consts::TAU;
    4.0 * (s - (tau * s).sin() / tau)
}

/// The lane change sampled at `count` evenly spaced waypoints over its 70 m (at least 2);
/// [`LANE_CHANGE_WAYPOINTS`] gives the paper's path.
pub fn lane_change(count: usize) -> Result<Waypoints> {
    if count < 2 {
        return Err(Error::invalid(
            Domain::Planning,
            "count",
            format!("a path needs at least 2 waypoints, got {count}"),
        ));
    }
    let last = (count - 1) as f64;
    let points = (0..count)
        .map(|i| {
            let x = LANE_CHANGE_LENGTH * i as f64 / last;
            Point::new(x, lane_change_offset(x))
        })
        .collect();
    Waypoints::new(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_path_is_every_5_m_with_a_4_m_offset() {
        let w = lane_change(LANE_CHANGE_WAYPOINTS).unwrap();
        assert_eq!(w.len(), 15);
        for (i, p) in w.points().iter().enumerate() {
            assert_eq!(p.x, 5.0 * i as f64);
        }
        assert_eq!(lane_change_offset(10.0), 0.0);
        assert_eq!(lane_change_offset(27.5), 2.0);
        assert_eq!(lane_change_offset(50.0), 4.0);
        assert!(lane_change(1).is_err());
    }
}
