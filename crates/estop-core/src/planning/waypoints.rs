//! A validated chain of waypoints: the safe path the vehicle must follow to its stop.

use crate::error::{Domain, Error, Result};

/// A point (or vector) in the world frame, m.
pub type Point = nalgebra::Vector2<f64>;

/// A chain of at least two finite waypoints with no two consecutive ones closer than
/// [`Waypoints::MIN_SPACING`], together with the cumulative chord distance to each.
///
/// Consecutive duplicates are **rejected**, not dropped: a repeated waypoint is a sign of a fault
/// upstream and silently changing the path would hide it. Callers that want to drop them can use
/// [`Waypoints::new_dropping_duplicates`], which says how many it removed.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<Point>,
    cumulative: Vec<f64>,
}

impl Waypoints {
    /// Smallest accepted distance between consecutive waypoints, m.
    pub const MIN_SPACING: f64 = 1e-3;
    /// Largest accepted number of waypoints. A stop is at most a few hundred metres; this bound
    /// keeps memory and solve time bounded whatever arrives.
    pub const MAX_POINTS: usize = 100_000;
    /// Largest accepted coordinate magnitude, m. Paths are in a local frame; anything larger is
    /// a frame or units error and would lose precision.
    pub const MAX_COORDINATE: f64 = 1e7;

    /// Validates `points` (argument name `waypoints`).
    pub fn new(points: Vec<Point>) -> Result<Self> {
        Self::check_shape(&points)?;
        let mut cumulative = Vec::with_capacity(points.len());
        let mut total = 0.0;
        cumulative.push(0.0);
        for (i, pair) in points.windows(2).enumerate() {
            if let [p, q] = pair {
                let d = (q - p).norm();
                if d < Self::MIN_SPACING {
                    return Err(Error::invalid(
                        Domain::Planning,
                        "waypoints",
                        format!(
                            "waypoints {i} and {} are {d:.3e} m apart; consecutive waypoints must be \
                             at least {} m apart (duplicates are rejected)",
                            i + 1,
                            Self::MIN_SPACING
                        ),
                    ));
                }
                total += d;
                cumulative.push(total);
            }
        }
        Ok(Waypoints { points, cumulative })
    }

    /// Like [`Waypoints::new`], but drops every waypoint closer than [`Waypoints::MIN_SPACING`]
    /// to the last one kept. Returns the chain and the number of points dropped.
    pub fn new_dropping_duplicates(points: Vec<Point>) -> Result<(Self, usize)> {
        Self::check_shape(&points)?;
        let before = points.len();
        let mut kept: Vec<Point> = Vec::with_capacity(before);
        for p in points {
            match kept.last() {
                Some(last) if (p - last).norm() < Self::MIN_SPACING => {}
                _ => kept.push(p),
            }
        }
        let dropped = before - kept.len();
        Ok((Self::new(kept)?, dropped))
    }

    /// Builds from `[x, y]` pairs.
    pub fn from_xy(xy: &[[f64; 2]]) -> Result<Self> {
        Self::new(xy.iter().map(|&[x, y]| Point::new(x, y)).collect())
    }

    fn check_shape(points: &[Point]) -> Result<()> {
        let invalid = |reason: String| Err(Error::invalid(Domain::Planning, "waypoints", reason));
        if points.len() < 2 {
            return invalid(format!("need at least 2 waypoints, got {}", points.len()));
        }
        if points.len() > Self::MAX_POINTS {
            return invalid(format!(
                "at most {} waypoints are accepted, got {}",
                Self::MAX_POINTS,
                points.len()
            ));
        }
        if let Some((i, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite()))
        {
            return invalid(format!("waypoint {i} is not finite: ({}, {})", p.x, p.y));
        }
        if let Some((i, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| p.x.abs().max(p.y.abs()) > Self::MAX_COORDINATE)
        {
            return invalid(format!(
                "waypoint {i} = ({}, {}) is beyond ±{} m",
                p.x,
                p.y,
                Self::MAX_COORDINATE
            ));
        }
        Ok(())
    }

    /// The waypoints.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Number of waypoints (at least 2).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a chain has at least two points.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Cumulative chord distance d_k from the first waypoint to waypoint k (d_0 = 0), m.
    pub fn cumulative_distance(&self) -> &[f64] {
        &self.cumulative
    }

    /// Total chord length Δx of eq. (11), m.
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The first waypoint.
    pub fn first(&self) -> Point {
        self.points.first().copied().unwrap_or_else(Point::zeros)
    }

    /// The last waypoint.
    pub fn last(&self) -> Point {
        self.points.last().copied().unwrap_or_else(Point::zeros)
    }

    /// Heading of the first segment, rad (counter-clockwise from +x).
    pub fn initial_heading(&self) -> f64 {
        match self.points.as_slice() {
            [p, q, ..] => (q.y - p.y).atan2(q.x - p.x),
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_distance_is_the_chord_sum() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]]).unwrap();
        assert_eq!(w.cumulative_distance(), &[0.0, 5.0, 11.0]);
        assert_eq!(w.length(), 11.0);
        assert!((w.initial_heading() - (4.0f64).atan2(3.0)).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_chains() {
        for bad in [
            vec![[0.0, 0.0]],
            vec![[0.0, 0.0], [f64::NAN, 1.0]],
            vec![[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]],
            vec![[0.0, 0.0], [1e12, 0.0]],
        ] {
            let e = Waypoints::from_xy(&bad).unwrap_err();
            assert_eq!(e.argument(), Some("waypoints"), "{e}");
        }
    }

    #[test]
    fn dropping_duplicates_says_how_many() {
        let pts = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1e-5], [2.0, 0.0]]
            .iter()
            .map(|&[x, y]| Point::new(x, y))
            .collect();
        let (w, dropped) = Waypoints::new_dropping_duplicates(pts).unwrap();
        assert_eq!((w.len(), dropped), (3, 2));
    }
}
