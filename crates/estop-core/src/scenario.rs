//! The specification paper's canonical scenario (section 4), the one behind Python's
//! `estop.scenarios.lane_change()`: a 4 m single lane change starting at (0, 0) heading +x,
//! y(x) = D (s − sin(2πs)/(2π)) with s = clip((x − 15)/25, 0, 1) and D = 4 m, stopping at
//! x = 70 m, a straight path for comparison, and winding paths with pseudo-random turns (the
//! optimal profile's benchmark).

use crate::error::{Domain, Error, Result};
use crate::planning::{Point, Waypoints};

/// Length of the lane change, m.
pub const LANE_CHANGE_LENGTH: f64 = 70.0;

/// Waypoints of the paper's lane change: every 5 m from x = 0 to 70 m.
pub const LANE_CHANGE_WAYPOINTS: usize = 15;

/// Largest |coordinate| or length of a generated scenario, m.
pub const MAX_EXTENT: f64 = 1e6;

/// Most waypoints a generated scenario has.
pub const MAX_POINTS: usize = 100_000;

/// A single lane change of `offset` metres starting at x = `start` over `length` metres, with
/// waypoints every `spacing` metres from x = 0 to x = `end`:
///
/// y(x) = D (s − sin(2πs)/(2π)),   s = clip((x − x₀)/ℓ, 0, 1).
///
/// `Default` is the paper's: D = 4 m, x₀ = 15 m, ℓ = 25 m, end 70 m, every 5 m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChange {
    /// Lateral offset D, m (finite, within ±[`MAX_EXTENT`]).
    pub offset: f64,
    /// Where the manoeuvre starts, x₀, m (finite, within ±[`MAX_EXTENT`]).
    pub start: f64,
    /// Its length ℓ, m (> 0).
    pub length: f64,
    /// The last waypoint's x, m (> 0).
    pub end: f64,
    /// Distance between waypoints along x, m (> 0).
    pub spacing: f64,
}

impl Default for LaneChange {
    fn default() -> Self {
        LaneChange {
            offset: 4.0,
            start: 15.0,
            length: 25.0,
            end: LANE_CHANGE_LENGTH,
            spacing: 5.0,
        }
    }
}

/// A length argument: finite within ±[`MAX_EXTENT`] (and > 0 if `positive`).
fn length(argument: &'static str, value: f64, positive: bool) -> Result<f64> {
    let ok = value.is_finite() && value.abs() <= MAX_EXTENT && (!positive || value > 0.0);
    if ok {
        Ok(value)
    } else {
        let bound = if positive {
            format!("in (0, {MAX_EXTENT:e}]")
        } else {
            format!("finite and within ±{MAX_EXTENT:e}")
        };
        Err(Error::invalid(
            Domain::Planning,
            argument,
            format!("must be {bound} m, got {value}"),
        ))
    }
}

/// The abscissae 0, h, 2h, … up to `end` (the last within h/2 of it), checked against
/// [`MAX_POINTS`].
fn abscissae(end: f64, spacing: f64) -> Result<Vec<f64>> {
    if end / spacing > MAX_POINTS as f64 {
        return Err(Error::invalid(
            Domain::Planning,
            "spacing",
            format!("{spacing} m over {end} m gives more than {MAX_POINTS} waypoints"),
        ));
    }
    // As numpy.arange(0, end + h/2, h): k h for k < ⌈end/h + 1/2⌉.
    let count = ((end + 0.5 * spacing) / spacing).ceil() as usize;
    Ok((0..count).map(|k| k as f64 * spacing).collect())
}

impl LaneChange {
    /// Checks every field, naming it.
    pub fn validate(&self) -> Result<()> {
        length("offset", self.offset, false)?;
        length("start", self.start, false)?;
        length("length", self.length, true)?;
        length("end", self.end, true)?;
        length("spacing", self.spacing, true)?;
        Ok(())
    }

    /// The lateral offset at `x`, m.
    pub fn offset_at(&self, x: f64) -> f64 {
        let s = ((x - self.start) / self.length).clamp(0.0, 1.0);
        let tau = std::f64::consts::TAU;
        self.offset * (s - (tau * s).sin() / tau)
    }

    /// The points (x every `spacing` from 0 to `end`), not yet checked as waypoints.
    pub fn points(&self) -> Result<Vec<Point>> {
        self.validate()?;
        Ok(abscissae(self.end, self.spacing)?
            .into_iter()
            .map(|x| Point::new(x, self.offset_at(x)))
            .collect())
    }

    /// The waypoints (x every `spacing` from 0 to `end`).
    pub fn waypoints(&self) -> Result<Waypoints> {
        Waypoints::new(self.points()?)
    }
}

/// The lateral offset of the paper's lane change at `x`, m.
pub fn lane_change_offset(x: f64) -> f64 {
    LaneChange::default().offset_at(x)
}

/// The paper's lane change sampled at `count` evenly spaced waypoints over its 70 m (at least
/// 2); [`LANE_CHANGE_WAYPOINTS`] gives the paper's path.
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

/// The points of a straight path along +x of `length` metres, every `spacing` metres (not yet
/// checked as waypoints).
pub fn straight_points(length_m: f64, spacing: f64) -> Result<Vec<Point>> {
    let end = length("length", length_m, true)?;
    let spacing = length("spacing", spacing, true)?;
    Ok(abscissae(end, spacing)?
        .into_iter()
        .map(|x| Point::new(x, 0.0))
        .collect())
}

/// A straight path along +x of `length` metres, waypoints every `spacing` metres.
pub fn straight(length_m: f64, spacing: f64) -> Result<Waypoints> {
    Waypoints::new(straight_points(length_m, spacing)?)
}

/// A winding path for benchmarks: `count` waypoints `spacing` metres apart from (0, 0) heading
/// +x, the heading turning by a uniform pseudo-random angle in ±`max_turn` rad after each
/// (xorshift64* from `seed`: the same seed gives the same path on every machine).
pub fn winding(count: usize, spacing: f64, max_turn: f64, seed: u64) -> Result<Waypoints> {
    if !(2..=MAX_POINTS).contains(&count) {
        return Err(Error::invalid(
            Domain::Planning,
            "count",
            format!("need 2 to {MAX_POINTS} waypoints, got {count}"),
        ));
    }
    let spacing = length("spacing", spacing, true)?;
    if !(max_turn.is_finite() && (0.0..=std::f64::consts::PI).contains(&max_turn)) {
        return Err(Error::invalid(
            Domain::Planning,
            "max_turn",
            format!("must lie in [0, π], got {max_turn}"),
        ));
    }
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    let mut points = Vec::with_capacity(count);
    points.push(Point::new(0.0, 0.0));
    for _ in 1..count {
        x += spacing * heading.cos();
        y += spacing * heading.sin();
        points.push(Point::new(x, y));
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        let u = (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        heading += 2.0 * max_turn * (u - 0.5);
    }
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
        // The default lane change by spacing is the same path.
        assert_eq!(LaneChange::default().waypoints().unwrap(), w);
    }

    #[test]
    fn spacing_gives_numpy_arange_abscissae_and_bad_fields_are_named() {
        let w = LaneChange {
            end: 71.0,
            spacing: 2.0,
            ..LaneChange::default()
        }
        .waypoints()
        .unwrap();
        // arange(0, 72, 2): 0, 2, …, 70.
        assert_eq!(w.len(), 36);
        assert_eq!(w.last().x, 70.0);
        let s = straight(70.0, 5.0).unwrap();
        assert_eq!(s.len(), 15);
        assert!(s.points().iter().all(|p| p.y == 0.0));
        for (bad, name) in [
            (
                LaneChange {
                    offset: f64::NAN,
                    ..LaneChange::default()
                },
                "offset",
            ),
            (
                LaneChange {
                    length: 0.0,
                    ..LaneChange::default()
                },
                "length",
            ),
            (
                LaneChange {
                    spacing: 1e-9,
                    ..LaneChange::default()
                },
                "spacing",
            ),
            (
                LaneChange {
                    end: 2e6,
                    ..LaneChange::default()
                },
                "end",
            ),
        ] {
            assert_eq!(bad.waypoints().unwrap_err().argument(), Some(name));
        }
        assert_eq!(straight(-1.0, 5.0).unwrap_err().argument(), Some("length"));
    }

    #[test]
    fn a_winding_path_is_repeatable_and_checks_its_arguments() {
        let w = winding(30, 4.0, 0.05, 3).unwrap();
        assert_eq!(w.len(), 30);
        assert_eq!(w.points(), winding(30, 4.0, 0.05, 3).unwrap().points());
        assert_ne!(w.points(), winding(30, 4.0, 0.05, 4).unwrap().points());
        let p = w.points();
        for pair in p.windows(2) {
            assert!(((pair[1] - pair[0]).norm() - 4.0).abs() < 1e-9);
        }
        // Turns within ±0.05 rad between consecutive chords.
        for t in p.windows(3) {
            let (d0, d1) = (t[1] - t[0], t[2] - t[1]);
            let turn = (d0.x * d1.y - d0.y * d1.x).atan2(d0.x * d1.x + d0.y * d1.y);
            assert!(turn.abs() <= 0.05 + 1e-12, "{turn}");
        }
        assert_eq!(
            winding(1, 4.0, 0.05, 3).unwrap_err().argument(),
            Some("count")
        );
        assert_eq!(
            winding(30, -4.0, 0.05, 3).unwrap_err().argument(),
            Some("spacing")
        );
        assert_eq!(
            winding(30, 4.0, f64::NAN, 3).unwrap_err().argument(),
            Some("max_turn")
        );
    }
}
